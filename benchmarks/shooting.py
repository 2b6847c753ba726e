"""The thesis's claim (Section 2.3): collocation "approximately five times faster than multiple
shooting (with a comparable precision)", measured on the four tasks.

For each task (Pinocchio backend, PS+D, augmented, minimal, N = 100):

- the stiffness of the dynamics along the midpoint solution: the eigenvalue of largest modulus
  of d(v, a)/d(q, v) with the contact law's forces (at every node and midpoint), and the
  longest step 2.785 / |lambda| for which the explicit RK4 is stable on it;
- the midpoint rule at N = 100 (Ipopt time: median of --repeats) and refined until every
  interval re-integrates within --tol (all rounds' time, once);
- direct multiple shooting with ERK4 at N = 100 with the default sub-steps (steps of at most
  0.8 ms, ``MultipleShooting.max_step``), --ms-repeats runs (one by default: each takes minutes).

Writes its section of BENCHMARKS.md.

    python benchmarks/shooting.py [--repeats 3] [--ms-repeats 1] [--N 100] [--tol 1e-3] [--tasks ...] [--merge]

A shooting solve takes from minutes to an hour here: ``--merge`` keeps the rows of the tasks not
run this time from the section already in BENCHMARKS.md, so that tasks can be run one by one
(or side by side, one per core).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import time
from datetime import date

import casadi as ca
import numpy as np

import robot
from ocp import fidelity
from ocp.formulation import contact_points
from ocp.humanoid import TASK_NAMES, humanoid_task
from ocp.problem import Problem
from ocp.strategies.refine import refine

sys.path.insert(0, os.path.dirname(__file__))
from sections import BENCHMARKS, machine, write_section  # noqa: E402

#: The explicit RK4's stability interval on the negative real axis: h |lambda| < 2.785.
RK4_REAL_LIMIT = 2.785


def stiffest(model, result) -> float:
    """Largest |eigenvalue| (1/s) of the state Jacobian along ``result``, forces from the
    contact law on the task's active points."""
    task = result.definition
    nq = model.nq
    q, v, u = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("u", nq)
    positions, velocities = model.points(q), model.point_velocities(q, v)
    forces = ca.SX.zeros(2, model.n_points)
    for k in contact_points(model, task, "minimal").force_points:
        forces[:, k] = task.contact.forces(positions[1, k], velocities[0, k])
    a = model.forward_dynamics(q, v, u + model.contact_torques(q, forces))
    jac = ca.Function("state_jacobian", [q, v, u], [ca.jacobian(ca.vertcat(v, a), ca.vertcat(q, v))],
                      ["q", "v", "u"], ["jac"])
    t_mid = 0.5 * (result.t[:-1] + result.t[1:])
    largest = 0.0
    for t in np.concatenate([result.t, t_mid]):
        s = result.sample([t], names=("q", "v", "u"))
        eig = np.linalg.eigvals(np.array(jac(s["q"][0], s["v"][0], s["u"][0])))
        largest = max(largest, float(np.max(np.abs(eig))))
    return largest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ms-repeats", type=int, default=1)
    parser.add_argument("--N", type=int, default=100)
    parser.add_argument("--tol", type=float, default=1e-3)
    parser.add_argument("--tasks", nargs="*", default=list(TASK_NAMES), choices=list(TASK_NAMES))
    parser.add_argument("--merge", action="store_true", help="keep the section's rows of the other tasks")
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    lines = []
    for name in args.tasks:
        task = humanoid_task(name).with_options(N=args.N)
        midpoint = Problem(task, model)
        times = []
        for _ in range(args.repeats):
            reference = midpoint.solve()
            reference.validation["fidelity"] = fidelity.check(reference, model)
            times.append(reference.solve_time)
        t_mid = statistics.median(times)
        lam = stiffest(model, reference)
        h = task.T / task.N
        t0 = time.perf_counter()
        refined = refine(midpoint, args.tol)
        t_refined = time.perf_counter() - t0

        shooting = Problem(task, model, transcription="multiple_shooting")
        n = shooting.scheme.substeps
        times, builds = [], []
        for _ in range(args.ms_repeats):
            t0 = time.perf_counter()
            ms = shooting.solve()
            ms.validation["fidelity"] = fidelity.check(ms, model)
            builds.append(time.perf_counter() - t0 - ms.solve_time)
            times.append(ms.solve_time)
        t_ms = statistics.median(times)
        dynamic = ms.phases[-1]
        err = {k: 1000 * r.validation["fidelity"]["max_angle_error"] for k, r in
               (("mid", reference), ("ref", refined), ("ms", ms))}
        lines.append(
            f"| {name} | {lam:.0f} | {1000 * RK4_REAL_LIMIT / lam:.2f} | {int(np.ceil(h * lam / RK4_REAL_LIMIT))} | "
            f"{reference.iterations} / {t_mid:.2f} s / {err['mid']:.1f} | "
            f"{refined.definition.N} / {t_refined:.1f} s / {err['ref']:.2f} | "
            f"{n} | {ms.iterations} / {t_ms:.0f} s / {err['ms']:.2g} | "
            f"{1000 * dynamic.wall_time / max(dynamic.iterations, 1):.0f} | {sum(ms.costs.values()):.0f} vs "
            f"{sum(reference.costs.values()):.0f} | {ms.success} | {t_ms / t_mid:.0f}x / {t_ms / t_refined:.0f}x |")
        print(lines[-1], flush=True)
        print(f"  multiple shooting: {ms.summary()}; build {statistics.median(builds):.1f} s", flush=True)
        write(args, lines)  # after each task: a solve takes up to an hour
    return 0


def kept_rows(tasks) -> list[str]:
    """The rows of the shooting section in BENCHMARKS.md of the tasks not in ``tasks``."""
    text = BENCHMARKS.read_text() if BENCHMARKS.exists() else ""
    match = re.search(r"<!-- section shooting -->(.*?)<!-- end shooting -->", text, re.S)
    rows = [line for line in (match.group(1).splitlines() if match else []) if line.startswith("| ")]
    return [line for line in rows if line.split("|")[1].strip() in TASK_NAMES and line.split("|")[1].strip()
            not in tasks]


def write(args, lines: list[str]) -> None:
    """The section with this run's rows (and the kept ones with --merge), in the tasks' order."""
    rows = lines + (kept_rows(args.tasks) if args.merge else [])
    rows.sort(key=lambda line: TASK_NAMES.index(line.split("|")[1].strip()))
    tasks = " ".join(args.tasks)
    command = (f"`python benchmarks/shooting.py --repeats {args.repeats} --ms-repeats {args.ms_repeats} --N {args.N} "
               f"--tol {args.tol:g} --tasks {tasks}{' --merge' if args.merge else ''}`")
    text = "\n".join([
        "## The thesis's claim: collocation five times faster than multiple shooting",
        "",
        f"Rows from {command} (with --merge: one such run per task, the last) on {date.today()}; {machine()}.",
        "Pinocchio backend, PS+D, augmented contacts, minimal, N = 100 (the multiple shooting's pseudo-static "
        "phase is the midpoint rule's). |lambda|: the largest eigenvalue modulus of d(v, a)/d(q, v) with the "
        "contact law's forces along the midpoint solution; the explicit RK4 is stable for steps under "
        "2.785 / |lambda| (real negative eigenvalues: the friction law's damping mu F_n / xdot_ref on a hand). "
        "Each cell: iterations / Ipopt time / largest interval re-integration error (mrad, CVODES). "
        f"Midpoint time: median of {args.repeats}; refined: every round, once; shooting: median of "
        f"{args.ms_repeats}. Ratio: shooting time over midpoint and over refined midpoint.",
        "",
        "| task | \\|lambda\\| (1/s) | RK4 step limit (ms) | fewest stable sub-steps | midpoint N = 100 | "
        "midpoint refined (intervals / time / error) | sub-steps | multiple shooting ERK4 | ms per iteration | "
        "cost (shooting vs midpoint) | shooting converged | slower by |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *rows,
    ])
    print(text)
    write_section("shooting", text)


if __name__ == "__main__":
    sys.exit(main())
