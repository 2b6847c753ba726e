"""One Problem built once and solved with 20 weight settings (the parametric-problem issue).

The first solve pays the build (symbolic derivatives, compiled C from the disk cache, Ipopt
instances); the other 19 only pack parameters, run Ipopt and read the result out. Each is
checked against a fresh build of the same task with those weights as its own (the in-process
cache cleared), which must give the same iterations and trajectory. Writes its section of
BENCHMARKS.md.

    python benchmarks/parametric.py [--task supine_to_standing] [--settings 20] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from datetime import date

import numpy as np

import robot
from ocp import problem as problem_module
from ocp.humanoid import TASK_NAMES, humanoid_task
from ocp.inputs import Values
from ocp.problem import Problem

sys.path.insert(0, __import__("os").path.dirname(__file__))
from sections import machine, write_section  # noqa: E402


def settings(task, count: int, rng: np.random.Generator) -> list[dict]:
    """Each weight scaled by 10^U(-0.5, 0.5), the first setting the task's own."""
    out = [dict(task.weights)]
    for _ in range(count - 1):
        out.append({name: tuple(x * 10 ** rng.uniform(-0.5, 0.5) for x in w) if isinstance(w, tuple)
                    else w * 10 ** rng.uniform(-0.5, 0.5) for name, w in task.weights.items()})
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="supine_to_standing", choices=TASK_NAMES)
    parser.add_argument("--settings", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--N", type=int, default=100)
    args = parser.parse_args()

    model = robot.humanoid("pinocchio")
    task = humanoid_task(args.task).with_options(N=args.N)
    weights = settings(task, args.settings, np.random.default_rng(args.seed))
    problem_module.clear_cache()
    problem = Problem(task, model)
    rows = []
    for k, w in enumerate(weights):
        t0 = time.perf_counter()
        result = problem.solve(Values(weights=w))  # the re-integration is timed on its own below
        total = time.perf_counter() - t0
        ipopt = sum(p.wall_time for p in result.phases)
        rows.append((k, result, total, ipopt))
        print(f"[{k + 1}/{len(weights)}] {result.iterations} it, {1000 * (total - ipopt):.1f} ms outside Ipopt, "
              f"{ipopt:.2f} s in Ipopt ({'ok' if result.success else 'FAILED'})", flush=True)

    same = []
    for k, result, _, _ in rows:  # fresh builds, each from its own task
        problem_module.clear_cache()
        fresh = Problem(task.with_options(weights=weights[k]), model).solve()
        same.append(fresh.iterations == result.iterations and np.allclose(fresh.q, result.q, atol=1e-9))
        print(f"fresh build {k + 1}: {'equal' if same[-1] else 'DIFFERENT'}", flush=True)

    from ocp import fidelity

    checks = []
    for _, result, _, _ in rows[:5]:
        t0 = time.perf_counter()
        fidelity.check(result, model)
        checks.append(time.perf_counter() - t0)
    outside = [1000 * (total - ipopt) for _, _, total, ipopt in rows[1:]]
    first = rows[0]
    lines = [
        "## A Problem solved with new weights, rebuilding nothing",
        "",
        f"`python benchmarks/parametric.py --task {args.task} --settings {args.settings} --seed {args.seed} "
        f"--N {args.N}` on {date.today()}; {machine()}.",
        "Pinocchio backend, PS+D, augmented, minimal; weights scaled by 10^U(-0.5, 0.5), seeded.",
        "",
        "| | first solve | other solves (median) | other solves (max) |",
        "| --- | --- | --- | --- |",
        f"| time outside Ipopt (ms) | {1000 * (first[2] - first[3]):.0f} | {statistics.median(outside):.1f} | "
        f"{max(outside):.1f} |",
        f"| time in Ipopt (s) | {first[3]:.2f} | {statistics.median(r[3] for r in rows[1:]):.2f} | "
        f"{max(r[3] for r in rows[1:]):.2f} |",
        "",
        f"Converged: {sum(r[1].success for r in rows)} of {len(rows)}. Equal to a fresh build (same iterations, "
        f"q within 1e-9 rad): {sum(same)} of {len(same)}. The first solve's time outside Ipopt is building both "
        "phases' NLPs (symbolic derivatives, compiled derivatives loaded from the disk cache, two Ipopt instances).",
        f"These solves ran without the fidelity check (`Problem.solve`); the check (every interval re-integrated with CVODES, "
        f"and the open-loop run) takes {1000 * statistics.median(checks):.0f} ms more (median of {len(checks)}).",
    ]
    text = "\n".join(lines)
    print(text)
    write_section("parametric", text)
    return 0 if all(same) else 1


if __name__ == "__main__":
    sys.exit(main())
