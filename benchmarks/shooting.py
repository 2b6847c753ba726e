"""The thesis's claim (Section 2.3): collocation "approximately five times faster than multiple
shooting (with a comparable precision)", measured on the four tasks.

For each task (Pinocchio backend, PS+D, augmented, minimal, N = 100), side by side in one run:

- the stiffness of the dynamics along the midpoint solution: the eigenvalue of largest modulus
  of d(v, a)/d(q, v) with the contact law's forces (at every node and midpoint), and the
  longest step 2.785 / |lambda| for which the explicit RK4 is stable on it;
- the midpoint rule at N = 100 (Ipopt time: median of --repeats; again on every core, which
  slows it: why only an implicit integrator's pieces run on threads by default) and refined until every
  interval re-integrates within --tol (all rounds' time, once);
- Hermite-Simpson at N = 100 (median of --repeats);
- direct multiple shooting at N = 100 with each of --integrators and its default sub-steps
  (RK4: steps of at most 0.8 ms, for stability; Radau IIA: of at most 50 ms, for accuracy),
  --ms-repeats runs each, its intervals on every core (the default); the Radau IIA with the
  intervals its steps take inaccurately from the midpoint solution halved first (the default,
  ``split_tol``), and again on the task's grid. An RK4 solve takes 15 to 60 minutes here: without
  rk4 in --integrators its cell is copied from the section already in the output file (marked).

Every cell: iterations / Ipopt time (both phases) / largest interval re-integration error
(mrad, CVODES: ``ocp.fidelity``). Prints the table and writes its section of --out.

    python benchmarks/shooting.py [--repeats 3] [--ms-repeats 1] [--N 100] [--tol 1e-3] [--tasks ...]
                                  [--integrators radau] [--out BENCHMARKS.md] [--merge]

``--merge`` keeps the rows of the tasks not run this time from the section already in --out,
so that tasks can be run one by one.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import time
from datetime import date
from pathlib import Path

import casadi as ca
import numpy as np

import robot
from ocp import fidelity
from ocp.assembly import threads
from ocp.formulation import contact_points
from ocp.humanoid import TASK_NAMES, humanoid_task
from ocp.problem import Problem
from ocp.strategies.coarse import scheme_start
from ocp.strategies.refine import refine
from ocp.transcriptions import MultipleShooting
from ocp.transcriptions.multiple_shooting import MAX_STEP

sys.path.insert(0, os.path.dirname(__file__))
from sections import BENCHMARKS, machine, write_section  # noqa: E402

#: The explicit RK4's stability interval on the negative real axis: h |lambda| < 2.785.
RK4_REAL_LIMIT = 2.785
SECTION = "shooting"
HEADER = ["task", "\\|lambda\\| (1/s)", "RK4 step limit (ms)", "midpoint N = 100", "midpoint refined (intervals)",
          "Hermite-Simpson N = 100", "multiple shooting RK4 (sub-steps)",
          "multiple shooting Radau IIA (steps, intervals)", "Radau, grid not halved", "Radau / midpoint",
          "Radau / refined", "cost: midpoint / HS / Radau / not halved", "midpoint on every core"]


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


def measured(problem, model, repeats: int):
    """The last Result of ``repeats`` solves as ``ocp.solve`` makes them (multiple shooting: its
    dynamic phase from the midpoint rule's, ``scheme_start``), with its fidelity check, and the
    median Ipopt time of all phases."""
    times = []
    for _ in range(repeats):
        result = scheme_start(problem) if getattr(problem.scheme, "dynamic_start_scheme", None) else problem.solve()
        times.append(result.solve_time)
    result.validation["fidelity"] = fidelity.check(result, model, open_loop=False)
    return result, statistics.median(times)


def cell(result, seconds: float, extra: str = "") -> str:
    error = 1000 * result.validation["fidelity"]["max_angle_error"]
    failed = "" if result.success else " FAILED"
    return f"{result.iterations} / {seconds:.1f} s / {error:.2g}{extra}{failed}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ms-repeats", type=int, default=1)
    parser.add_argument("--N", type=int, default=100)
    parser.add_argument("--tol", type=float, default=1e-3)
    parser.add_argument("--tasks", nargs="*", default=list(TASK_NAMES), choices=list(TASK_NAMES))
    parser.add_argument("--integrators", nargs="*", default=["radau"], choices=list(MAX_STEP))
    parser.add_argument("--out", type=Path, default=BENCHMARKS, help="the Markdown file whose section is written")
    parser.add_argument("--merge", action="store_true", help="keep the section's rows of the other tasks")
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    earlier = earlier_rk4(args.out)
    lines = []
    for name in args.tasks:
        task = humanoid_task(name).with_options(N=args.N)
        midpoint = Problem(task, model)
        reference, t_mid = measured(midpoint, model, args.repeats)
        threaded = Problem(task, model, parallel=threads())
        threaded.solve()  # built outside the timing
        t_threaded = measured(threaded, model, args.repeats)[1]
        lam = stiffest(model, reference)
        t0 = time.perf_counter()
        refined = refine(midpoint, args.tol)
        t_refined = time.perf_counter() - t0
        hs, t_hs = measured(Problem(task, model, transcription="hermite_simpson"), model, args.repeats)

        shooting = {}
        for integrator in args.integrators:
            problem = Problem(task, model, transcription=MultipleShooting(integrator=integrator))
            t0 = time.perf_counter()
            problem.nlp(False)  # build (and compile) outside the timing
            result, seconds = measured(problem, model, args.ms_repeats)
            shooting[integrator] = (result, seconds, problem.scheme.substeps)
            print(f"  {integrator}: {result.summary()}; build {time.perf_counter() - t0 - seconds:.1f} s",
                  flush=True)
        whole = None
        if "radau" in shooting:  # on the task's grid: what halving the inaccurate intervals changes
            problem = Problem(task, model, transcription=MultipleShooting(split_tol=None))
            problem.nlp(False)
            whole, t_whole = measured(problem, model, args.ms_repeats)
            print(f"  radau, grid not halved: {whole.summary()}", flush=True)
        rk4 = (cell(*shooting["rk4"][:2], f" ({shooting['rk4'][2]})") if "rk4" in shooting
               else earlier.get(name, "no earlier run") + " †")
        radau, t_radau, steps = shooting["radau"] if "radau" in shooting else (None, None, None)
        costs = [r.total_cost for r in (reference, hs, radau, whole) if r is not None]
        lines.append("| " + " | ".join([
            name, f"{lam:.0f}", f"{1000 * RK4_REAL_LIMIT / lam:.2f}", cell(reference, t_mid),
            cell(refined, t_refined, f" ({refined.definition.N})"), cell(hs, t_hs), rk4,
            cell(radau, t_radau, f" ({steps}, {radau.definition.N})") if radau else "not run",
            cell(whole, t_whole) if whole else "",
            f"{t_radau / t_mid:.0f}x" if radau else "", f"{t_radau / t_refined:.1f}x" if radau else "",
            " / ".join(f"{c:.0f}" for c in costs), f"{t_threaded:.2f} s"]) + " |")
        print(lines[-1], flush=True)
        write(args, lines)  # after each task: a task takes minutes
    return 0


def section_rows(path: Path) -> tuple[list[str], list[str]]:
    """The header cells and the task rows of the section in ``path`` (empty when there is none)."""
    text = path.read_text() if path.exists() else ""
    match = re.search(rf"<!-- section {SECTION} -->(.*?)<!-- end {SECTION} -->", text, re.S)
    lines = match.group(1).splitlines() if match else []
    header = next((line for line in lines if line.startswith("| task")), "")
    rows = [line for line in lines if line.startswith("| ") and line.split("|")[1].strip() in TASK_NAMES]
    return _cells(header), rows


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]


def earlier_rk4(path: Path) -> dict[str, str]:
    """Each task's RK4 cell in the section already in ``path`` (its column whose header names RK4)."""
    header, rows = section_rows(path)
    column = next((i for i, h in enumerate(header) if h.startswith("multiple shooting") and "RK4" in h), None)
    if column is None:
        return {}
    return {_cells(row)[0]: _cells(row)[column].removesuffix(" †") for row in rows}


def write(args, lines: list[str]) -> None:
    """The section with this run's rows (and the kept ones with --merge), in the tasks' order."""
    kept = [row for row in section_rows(args.out)[1] if row.split("|")[1].strip() not in args.tasks]
    rows = lines + (kept if args.merge else [])
    rows.sort(key=lambda line: TASK_NAMES.index(line.split("|")[1].strip()))
    command = (f"`python benchmarks/shooting.py --repeats {args.repeats} --ms-repeats {args.ms_repeats} --N {args.N} "
               f"--tol {args.tol:g} --tasks {' '.join(args.tasks)} --integrators {' '.join(args.integrators)}"
               f"{' --merge' if args.merge else ''}`")
    text = "\n".join([
        "## The thesis's claim: collocation five times faster than multiple shooting",
        "",
        f"Rows from {command} on {date.today()}; {machine()}.",
        "Pinocchio backend, PS+D, augmented contacts, minimal, N = 100 (multiple shooting as `ocp.solve` runs it: "
        "the midpoint rule's PS+D first, its dynamic phase started from that solution, the three phases' "
        "iterations and time counted). |lambda|: the largest eigenvalue modulus of d(v, a)/d(q, v) with the "
        "contact law's forces along the midpoint solution; the explicit RK4 is stable for steps under "
        "2.785 / |lambda|. Each cell: iterations / Ipopt time of both phases / largest interval re-integration "
        f"error (mrad, CVODES). Midpoint and Hermite-Simpson: median time of {args.repeats}; refined: every "
        f"round, once; multiple shooting: median of {args.ms_repeats}, with its sub-steps per interval in "
        "parentheses (RK4: steps of at most 0.8 ms for stability; Radau IIA, 3 stages: of at most 50 ms, "
        "chosen for accuracy) and, for Radau IIA, its intervals: each of the 100 whose steps, run from the "
        f"midpoint solution that starts it, miss CVODES by more than split_tol = {MultipleShooting().split_tol:g} "
        "rad is halved first (the default), and again on the task's 100 intervals (split_tol=None: grid not "
        f"halved); its intervals on {threads()} threads (the default: every core on an implicit integrator's "
        "pieces), the collocation schemes serial (their default: threads slow their cheap pieces: the last "
        f"column, the midpoint rule's Ipopt time with them, median of {args.repeats}). "
        "† RK4 not re-run: its cell is the earlier run's, from this file.",
        "",
        "| " + " | ".join(HEADER) + " |",
        "| " + " | ".join("---" for _ in HEADER) + " |",
        *rows,
    ])
    print(text)
    write_section(SECTION, text, args.out)


if __name__ == "__main__":
    sys.exit(main())
