"""N = 2000 from a coarse start, on each backend: does the full dynamics converge, and from which start.

Per backend, supine to standing at N (default 2000), PS+D on N // 10 intervals first, then the
full dynamics on N started from it in one of two ways:

- ``law`` (the default path, ``ocp.solve(task)``: ``ocp.strategies.coarse_start``): the coarse
  motion and torques, the contact forces from the contact law along that motion
  (``ocp.strategies.coarse.FROM_COARSE``);
- ``interpolated``: every block of the coarse solution interpolated, its forces included (the
  start before; and what N <= 1000 still uses).

Ipopt stops after --max-iter iterations. The lagrange backend is refused on such grids
(``ocp.problem.LONG_GRID_REFUSED``); this script lifts the refusal to measure why. Prints and
writes its section of BENCHMARKS.md.

    python benchmarks/long_grid.py [--N 2000] [--backends pinocchio closed_form lagrange]
                                   [--starts law interpolated] [--max-iter 500]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from datetime import date

import robot
from ocp import problem as problem_module
from ocp.humanoid import humanoid_task
from ocp.inputs import Guess
from ocp.problem import Problem
from ocp.strategies.coarse import coarse_start
from ocp.strategies.refine import resampled

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402


def solve(backend: str, start: str, N: int, max_iter: int):
    """(the Result, its wall time in s) of one start on one backend."""
    task = humanoid_task("supine_to_standing").with_options(N=N)
    model = robot.humanoid(backend)
    problem = Problem(task, model, ipopt={"max_iter": max_iter})
    t0 = time.perf_counter()
    if start == "law":
        result = coarse_start(problem, N // 10)
    else:
        first = problem.for_task(task.with_options(N=N // 10)).solve()
        result = problem.solve(guess=Guess(resampled(first, task)), pseudo_static=False)
        result.phases[:0] = [replace(ph, name=f"coarse_{ph.name}") for ph in first.phases]
    return result, time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--N", type=int, default=2000)
    parser.add_argument("--backends", nargs="+", default=list(robot.BACKENDS), choices=robot.BACKENDS)
    parser.add_argument("--starts", nargs="+", default=["law", "interpolated"], choices=("law", "interpolated"))
    parser.add_argument("--max-iter", type=int, default=500)
    args = parser.parse_args()
    problem_module.LONG_GRID_REFUSED = {}  # measured here, refused elsewhere
    load = os.getloadavg()[0]
    rows = []
    for backend in args.backends:
        for start in args.starts:
            result, wall = solve(backend, start, args.N, args.max_iter)
            coarse = " + ".join(str(p.iterations) for p in result.phases if p.name.startswith("coarse_"))
            fine = result.phases[-1]
            rows.append((backend, start, coarse, fine, wall, result))
            print(f"{backend}, {start}: {result.summary()}", flush=True)
    lines = [
        "## N = 2000 from a coarse start, by backend",
        "",
        f"`python benchmarks/long_grid.py --N {args.N} --backends {' '.join(args.backends)} --starts "
        f"{' '.join(args.starts)} --max-iter {args.max_iter}` on {date.today().isoformat()}; {machine()}; load "
        f"average {load:.1f} when it started. supine → standing, PS+D on N / 10 intervals, then the full dynamics on "
        f"N = {args.N} from it: `law`, the coarse motion and torques with the contact law's forces along it (the "
        "default); `interpolated`, every block of the coarse solution, its forces included. Ipopt stops after "
        f"{args.max_iter} iterations.",
        "",
        "| backend | start | coarse iterations | fine iterations | fine status | fine Ipopt (s) | whole (s) | cost | largest equation residual |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for backend, start, coarse, fine, wall, result in rows:
        lines.append(f"| {backend} | {start} | {coarse} | {fine.iterations} | {fine.status} | {fine.wall_time:.0f} | "
                     f"{wall:.0f} | {result.total_cost:.0f} | {result.validation['max_defect']:.1e} |")
    text = "\n".join(lines)
    print(text)
    write_section("long_grid", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
