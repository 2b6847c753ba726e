"""The schemes side by side on the four tasks: how faithful each plan is to the dynamics.

For each task: midpoint N = 100, midpoint refined to 1 mrad, and every other registered
scheme at N = 100 (PS+D, augmented, minimal, Pinocchio backend): variables, iterations, Ipopt
time (median of --repeats), cost, the largest and 90th-percentile re-integration error of an
interval (CVODES, ocp.fidelity) and success. Writes its section of BENCHMARKS.md.

    python benchmarks/schemes.py [--repeats 3] [--N 100] [--tol 1e-3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from datetime import date

import robot
from ocp import fidelity
from ocp.humanoid import TASK_NAMES, humanoid_task
from ocp.problem import Problem
from ocp.strategies.refine import refine
from ocp.transcriptions import TRANSCRIPTIONS

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402


def row(label, result, seconds, variables) -> str:
    f = result.validation["fidelity"]
    return (f"| {result.task} | {label} | {result.definition.N} | {variables} | {result.iterations} | {seconds:.2f} | "
            f"{result.total_cost:.1f} | {1000 * f['max_angle_error']:.2f} | {1000 * f['p90_angle_error']:.2f} | "
            f"{result.success} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--N", type=int, default=100)
    parser.add_argument("--tol", type=float, default=1e-3)
    parser.add_argument("--schemes", nargs="*", default=[s for s in TRANSCRIPTIONS if s != "multiple_shooting"],
                        choices=list(TRANSCRIPTIONS),
                        help="multiple shooting takes minutes per solve: benchmarks/shooting.py measures it")
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    tasks = {name: humanoid_task(name).with_options(N=args.N) for name in TASK_NAMES}
    lines = []
    for name in TASK_NAMES:
        for scheme in args.schemes:
            problem = Problem(tasks[name], model, transcription=scheme)
            times = []
            for _ in range(args.repeats):
                result = problem.solve()
                result.validation["fidelity"] = fidelity.check(result, model)
                times.append(result.solve_time)
            lines.append(row(scheme, result, statistics.median(times), problem.layout().n_variables))
            print(lines[-1], flush=True)
        problem = Problem(tasks[name], model)
        t0 = time.perf_counter()
        refined = refine(problem, args.tol)
        wall = time.perf_counter() - t0
        rounds = refined.validation["refinement"]["rounds"]
        lines.append(row(f"midpoint refined to {1000 * args.tol:g} mrad ({len(rounds) - 1} rounds, {wall:.1f} s "
                         "in all)", refined, refined.solve_time, Problem(refined.definition, model).layout().n_variables))
        print(lines[-1], flush=True)
    text = "\n".join([
        "## Schemes and fidelity: do the plans follow the dynamics?",
        "",
        f"`python benchmarks/schemes.py --repeats {args.repeats} --N {args.N} --tol {args.tol:g} --schemes "
        f"{' '.join(args.schemes)}` on {date.today()}; "
        f"{machine()}.",
        "Pinocchio backend, PS+D, augmented contacts, minimal. Error: each interval re-integrated from its start "
        "state with its torque, the same model and contact law, by CVODES (rtol 1e-8); the largest joint-angle gap "
        "at the interval's end. Time: Ipopt, median of the repeats (refined: the last round's solve). Multiple "
        "shooting with ERK4 at N = 100: the section below (`benchmarks/shooting.py`).",
        "",
        "| task | scheme | intervals | variables | iterations | time (s) | cost | max error (mrad) | p90 error (mrad) "
        "| success |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *lines,
    ])
    print(text)
    write_section("schemes", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
