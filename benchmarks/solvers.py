"""Ipopt against FATROP (a Riccati-based interior point on the stage-wise form, ocp.fatrop).

For each task at N = 100 (Pinocchio, augmented, minimal, midpoint):

- the dynamic phase D from the pseudo-static solution (Ipopt's, the default path's start), solved
  by both: status, iterations, median wall time of --repeats, ms per iteration, FATROP's search
  direction's ms per iteration, the cost and its difference from Ipopt's;
- the pseudo-static phase PS from the straight line, by FATROP: status and iterations.

Each FATROP run is a fresh process stopped after --timeout s: FATROP has no time limit of its own,
and a linear solve of its restoration phase may not return (measured: more than 15 minutes on
prone_to_standing), which no guard inside the process can end.

With --sizes N1 N2 ..., instead: supine_to_standing's dynamic phase at each N, from the straight
line, 30 iterations of each solver (a second solve, so that the solver's construction is not in
it), and the time casadi takes to construct FATROP's nlpsol: how each grows with N.

With --convexify M, FATROP gets every stage's Hessian block with its eigenvalues clipped at M
(``fatrop={"convexify_margin": M}``, ocp.fatrop.StageConvexified), in a section of its own.

    python benchmarks/solvers.py [--repeats 3] [--timeout 120] [--convexify M] [--out BENCHMARKS.md]
    python benchmarks/solvers.py --sizes 100 200 400 800 1600
    python benchmarks/solvers.py --one TASK --solver ipopt|fatrop --phase d|ps [--repeats 3] [--convexify M] [--verbose]   # JSON
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

from sections import BENCHMARKS, machine, write_section  # noqa: E402

TASKS = ("supine_to_standing", "prone_to_standing", "standing_to_supine", "standing_to_prone")


def one(task_name: str, solver: str, phase: str, repeats: int, verbose: bool = False,
        convexify: float | None = None) -> dict:
    """Solve one phase ``repeats`` times in this process; D starts from Ipopt's PS solution;
    ``verbose`` prints the solver's iterations; ``convexify``: FATROP's stage blocks' margin."""
    import numpy as np

    import robot
    from ocp.humanoid import humanoid_task
    from ocp.inputs import Guess
    from ocp.problem import Problem, _solver_options

    model, task = robot.humanoid("pinocchio"), humanoid_task(task_name)
    guess = None
    if phase == "d":  # the pseudo-static phase's solution, as the default path solves it
        ps = Problem(task, model)
        nlp = ps.nlp(True)
        sol = nlp.solver(_solver_options(False, {}), "ps")(x0=ps.initial_point(pseudo_static=True),
                                                          **ps.numbers(pseudo_static=True))
        guess = Guess(blocks=nlp.layout.unpack(np.array(sol["x"]).ravel()))
    fatrop = {"convexify_margin": convexify} if convexify and solver == "fatrop" else None
    problem = Problem(task, model, solver=solver, verbose=verbose, fatrop=fatrop)
    runs = []
    for _ in range(repeats):
        result = problem.solve(guess=guess, pseudo_static=phase == "ps")
        runs.append(result)
    ph = runs[-1].phases[0]
    record = {"task": task_name, "solver": solver, "phase": phase, "status": ph.status, "success": ph.success,
              "iterations": ph.iterations, "wall": statistics.median(r.phases[0].wall_time for r in runs),
              "cost": runs[-1].total_cost, "valid": runs[-1].validation["ok"]}
    if solver == "fatrop":
        stats = problem.nlp(phase == "ps").solvers
        fatrop = next(v for k, v in stats.items() if k != "stagewise").stats()["fatrop"]
        record["search"] = fatrop["compute_sd_time"]
        record["flag"] = fatrop["return_flag"]
    return record


ITERATIONS = 30  # per solve in the --sizes study


def per_size(N: int) -> dict:
    """supine_to_standing's D phase at N: FATROP's nlpsol construction, and ms per iteration of
    each solver over ITERATIONS iterations from the straight line (the second of two solves)."""
    import robot
    from ocp.humanoid import humanoid_task
    from ocp.problem import Problem

    model, task = robot.humanoid("pinocchio"), humanoid_task("supine_to_standing").with_options(N=N)
    row = {"N": N}
    for solver in ("ipopt", "fatrop"):
        problem = Problem(task, model, solver=solver, **{solver: {"max_iter": ITERATIONS}})
        nlp = problem.nlp(pseudo_static=False)
        if solver == "fatrop":
            t0 = time.perf_counter()
            nlp.fatrop(problem.fatrop, "supine_to_standing_dynamic", False)  # what the first solve builds
            row["construction"] = time.perf_counter() - t0
        for _ in range(2):
            phase = problem.solve(pseudo_static=False).phases[0]
        row[solver] = 1000 * phase.wall_time / phase.iterations
        print(f"N = {N} {solver}: {phase.iterations} it, {row[solver]:.1f} ms per iteration", flush=True)
    return row


def size_table(rows: list[dict]) -> str:
    base = rows[0]
    lines = ["## Ipopt against FATROP as N grows", "",
             f"Measured {date.today()} on {machine()}; `python benchmarks/solvers.py --sizes "
             f"{' '.join(str(r['N']) for r in rows)}`. supine → standing's dynamic phase, Pinocchio, augmented, "
             f"minimal, midpoint rule, from the straight line; {ITERATIONS} iterations of each solver, the second of "
             "two solves (the first builds the solver). Per 100 intervals: ms per iteration × 100 / N, and its ratio "
             f"to N = {base['N']}'s (linear in N: 1). Construction: casadi building FATROP's nlpsol "
             "(`FatropInterface::init`), once per NLP.",
             "",
             "| N | Ipopt ms/it | per 100 intervals | ratio | FATROP ms/it | per 100 intervals | ratio | "
             "FATROP construction (s) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        per = {s: 100 * r[s] / r["N"] for s in ("ipopt", "fatrop")}
        ratio = {s: per[s] / (100 * base[s] / base["N"]) for s in per}
        lines.append(f"| {r['N']} | {r['ipopt']:.1f} | {per['ipopt']:.1f} | {ratio['ipopt']:.2f} | {r['fatrop']:.1f} | "
                     f"{per['fatrop']:.1f} | {ratio['fatrop']:.2f} | {r['construction']:.2f} |")
    return "\n".join(lines)


def process(task_name: str, solver: str, phase: str, repeats: int, timeout: float,
            convexify: float | None = None) -> dict:
    cmd = [sys.executable, __file__, "--one", task_name, "--solver", solver, "--phase", phase,
           "--repeats", str(repeats)] + (["--convexify", repr(convexify)] if convexify else [])
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"task": task_name, "solver": solver, "phase": phase, "status": f"no return in {timeout:g} s",
                "success": False, "iterations": None, "wall": time.perf_counter() - t0, "cost": None}
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(rows: list[dict], repeats: int, timeout: float, convexify: float | None = None) -> str:
    def number(value, fmt):
        return "–" if value is None else format(value, fmt)

    flag, title, what = "", "## Ipopt against FATROP", ""
    if convexify:
        flag, title = f" --convexify {convexify:g}", "## Ipopt against FATROP on stage-wise convexified Hessians"
        what = (f" FATROP's Hessian: every stage's block with its eigenvalues clipped at {convexify:g} "
                "(`fatrop={\"convexify_margin\": ...}`), so that curvature asks for no inertia correction.")
    lines = [title, "",
             f"Measured {date.today()} on {machine()}; `python benchmarks/solvers.py --repeats {repeats} "
             f"--timeout {timeout:g}{flag}`. N = 100, Pinocchio, augmented, minimal, midpoint rule; wall times are "
             f"medians of {repeats} solves in one process (a FATROP run that did not return is stopped).{what}",
             "",
             "The dynamic phase from the pseudo-static solution:",
             "",
             "| task | Ipopt | it | s | ms/it | FATROP | it | s | ms/it | search ms/it | cost Ipopt | FATROP − Ipopt |",
             "|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|"]
    by = {(r["task"], r["solver"], r["phase"]): r for r in rows}
    for task in TASKS:
        i, f = by[(task, "ipopt", "d")], by[(task, "fatrop", "d")]
        per = lambda r: 1000 * r["wall"] / r["iterations"] if r["iterations"] else None  # noqa: E731
        diff = None if f["cost"] is None or i["cost"] is None else f["cost"] - i["cost"]
        search = 1000 * f["search"] / f["iterations"] if f.get("search") is not None and f["iterations"] else None
        lines.append(f"| {task} | {i['status']} | {i['iterations']} | {i['wall']:.2f} | {number(per(i), '.1f')} | "
                     f"{f['status']} | {number(f['iterations'], 'd')} | {f['wall']:.2f} | {number(per(f), '.1f')} | "
                     f"{number(search, '.1f')} | {number(i['cost'], '.3f')} | {number(diff, '.2e')} |")
    lines += ["", "The pseudo-static phase from the straight line:", "",
              "| task | Ipopt | it | s | FATROP | it | s |", "|---|---|---:|---:|---|---:|---:|"]
    for task in TASKS:
        i, f = by[(task, "ipopt", "ps")], by[(task, "fatrop", "ps")]
        lines.append(f"| {task} | {i['status']} | {i['iterations']} | {i['wall']:.2f} | {f['status']} | "
                     f"{number(f['iterations'], 'd')} | {f['wall']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--timeout", type=float, default=120.0, help="s a FATROP process may run")
    parser.add_argument("--out", type=Path, default=BENCHMARKS)
    parser.add_argument("--one", metavar="TASK")
    parser.add_argument("--solver", choices=("ipopt", "fatrop"))
    parser.add_argument("--phase", choices=("d", "ps"))
    parser.add_argument("--convexify", type=float, default=None, metavar="M",
                        help="FATROP on each stage's Hessian block with its eigenvalues clipped at M")
    parser.add_argument("--sizes", type=int, nargs="+", default=None, metavar="N",
                        help="instead: time per iteration and FATROP's construction against N")
    parser.add_argument("--verbose", action="store_true", help="with --one: print the solver's iterations")
    args = parser.parse_args()
    if args.sizes:
        if min(args.sizes) < 2:
            parser.error(f"--sizes must be at least 2 intervals, got {args.sizes}")
        text = size_table([per_size(N) for N in args.sizes])
        print(text)
        print(f"wrote the section 'solvers-n' of {write_section('solvers-n', text, args.out)}")
        return
    if args.convexify is not None and not args.convexify > 0:
        parser.error(f"--convexify must be positive, got {args.convexify}")
    if args.one:
        print(json.dumps(one(args.one, args.solver, args.phase, args.repeats, args.verbose, args.convexify)))
        return
    rows = []
    for task in TASKS:
        for phase in ("d", "ps"):
            for solver in ("ipopt", "fatrop"):
                rows.append(process(task, solver, phase, args.repeats, args.timeout, args.convexify))
                r = rows[-1]
                print(f"{task} {phase} {solver}: {r['status']}, {r['iterations']} it, {r['wall']:.2f} s", flush=True)
    text = table(rows, args.repeats, args.timeout, args.convexify)
    print(text)
    section = "solvers-convexified" if args.convexify else "solvers"
    print(f"wrote the section '{section}' of {write_section(section, text, args.out)}")


if __name__ == "__main__":
    main()
