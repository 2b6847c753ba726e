"""The roadmap planner against the straight line and multistart, between the named postures.

For every ordered pair of the humanoid's named postures (robot.postures.POSTURES: 42 motions
of the seven), each with every point of ocp.humanoid.GROUND_POINTS allowed to touch the ground
(ocp.humanoid.planning_task), at N = 100 (Pinocchio, midpoint, augmented, minimal):

- straight line: PS+D from the linear guess (today's path), between the ends as the planner
  projected them onto the postures held still (a named posture that can be held still with every
  contact is its own projection);
- multistart: the straight line's solve, then PS+D from perturbed guesses
  (ocp.explore.sweeps.perturbed_guess, scale 0.3 rad, seeded) until the planner's time for
  that pair is used;
- planner: ocp.plan over one roadmap built first for all queries (the seven named postures and
  --samples samples, each joined to its PRM* nearest; its time reported on its own), with
  --budget s per query.

Each row: validated (converged and passed validation), cost, time to the first validated motion
and time to the best. The roadmap and each query's Result stay in --work.

    python benchmarks/planner.py [--samples 48] [--budget 30] [--workers 2] [--pairs all|benchmarks]
                                 [--work /tmp/getup-planner] [--out BENCHMARKS.md] [--redraw]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

from sections import BENCHMARKS, machine, write_section  # noqa: E402

FIGURE = Path(__file__).resolve().parents[1] / "docs" / "planner.png"
BENCHMARK_PAIRS = (("supine", "standing"), ("prone", "standing"), ("standing", "supine"), ("standing", "prone"),
                   ("prone", "supine"))


def build_roadmap(folder: Path, samples: int, workers: int, seed: int) -> tuple:
    """The roadmap of the named postures and ``samples`` projected samples, every posture joined
    to its PRM* nearest both ways; returns (roadmap, seconds)."""
    import robot
    from ocp.explore.sweeps import dask_client
    from ocp.humanoid import planning_task, posture
    from ocp.planner.roadmap import DaskRunner, Roadmap
    from robot.postures import POSTURES

    model = robot.humanoid()
    task = planning_task("supine", "standing", model=model)
    t0 = time.perf_counter()
    roadmap = Roadmap(task, model)
    named, held = roadmap.statics.project([posture(name, model) for name in POSTURES])  # as ocp.plan projects them
    roadmap.add(named[held], label="named")
    q, ok = roadmap.statics.project(roadmap.statics.sample(samples, np.random.default_rng(seed)))
    roadmap.add(q[ok])
    jobs = roadmap.connections(range(len(roadmap)))
    print(f"roadmap: {len(roadmap)} postures ({ok.sum()} of {samples} samples kept), {len(jobs)} edges to solve",
          flush=True)
    with dask_client(workers=workers) as client:
        roadmap.connect(jobs, DaskRunner(client))
    roadmap.save(folder)
    return roadmap, time.perf_counter() - t0


def straight_and_multistart(task, model, spend: float, seed: int) -> dict:
    """The straight line's PS+D, then perturbed starts until ``spend`` s have passed."""
    from ocp.explore.sweeps import perturbed_guess
    from ocp.inputs import Guess
    from ocp.problem import Problem

    problem = Problem(task, model)
    t0 = time.perf_counter()
    line = problem.solve()
    t_line = time.perf_counter() - t0
    best = line if line.success else None
    first = t_line if line.success else None
    t_best, starts = first, 0
    while time.perf_counter() - t0 < spend:
        starts += 1
        result = problem.solve(guess=Guess(blocks=perturbed_guess(task, model, [seed, starts], 0.3)))
        if result.success:
            elapsed = time.perf_counter() - t0
            first = first if first is not None else elapsed
            if best is None or result.total_cost < best.total_cost:
                best, t_best = result, elapsed
    return {"line": line, "line_time": t_line, "multi": best, "multi_first": first, "multi_best": t_best,
            "starts": starts}


def query(folder: Path, start: str, goal: str, budget: float, workers: int, seed: int, work: Path):
    import robot
    import ocp
    from ocp.humanoid import planning_task

    model = robot.humanoid()
    task = planning_task(start, goal, model=model)
    t0 = time.perf_counter()
    result = ocp.plan(task, model=model, budget=budget, roadmap=folder, workers=workers, seed=seed, progress=False)
    wall = time.perf_counter() - t0
    result.save(work / f"{start}_to_{goal}")
    return result.definition, model, result, wall  # the ends as the planner projected them


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=48)
    parser.add_argument("--budget", type=float, default=30.0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pairs", choices=("all", "benchmarks"), default="all")
    parser.add_argument("--work", type=Path, default=Path("/tmp/getup-planner"))
    parser.add_argument("--out", type=Path, default=BENCHMARKS)
    parser.add_argument("--redraw", action="store_true", help="the table and figure again from --work's rows.json")
    args = parser.parse_args()
    from robot.postures import POSTURES

    if args.redraw:
        saved = json.loads((args.work / "rows.json").read_text())
        text = _table(saved["rows"], saved["roadmap"], saved["build"], args)
        print(text)
        print(f"wrote {figure(saved['rows'], FIGURE)} and the section 'planner' of "
              f"{write_section('planner', text, args.out)}")
        return

    args.work.mkdir(parents=True, exist_ok=True)
    folder = args.work / "roadmap"
    if (folder / "roadmap.json").is_file():
        raise SystemExit(f"{folder} exists: the benchmark builds its roadmap afresh; remove it or give another --work")
    roadmap, build = build_roadmap(folder, args.samples, args.workers, args.seed)
    print(f"built in {build:.0f} s: {len(roadmap)} postures, {len(roadmap.found)} of {len(roadmap.edges)} edges",
          flush=True)
    pairs = list(itertools.permutations(POSTURES, 2)) if args.pairs == "all" else list(BENCHMARK_PAIRS)
    rows = []
    for start, goal in pairs:
        task, model, planned, wall = query(folder, start, goal, args.budget, args.workers, args.seed, args.work)
        other = straight_and_multistart(task, model, wall, args.seed)
        info = planned.validation["planner"]
        curve = info["curve"]
        row = {"pair": f"{start} → {goal}", "line": other["line"], "line_time": other["line_time"],
               "multi": other["multi"], "multi_first": other["multi_first"], "multi_best": other["multi_best"],
               "starts": other["starts"], "plan": planned if planned.success else None,
               "plan_first": curve[0]["time"] if curve else None, "plan_best": curve[-1]["time"] if curve else None,
               "plan_source": curve[-1]["source"] if curve else "-", "wall": wall}
        rows.append(_plain(row))
        print(_line(rows[-1]), flush=True)
        (args.work / "rows.json").write_text(json.dumps({"rows": rows, "roadmap": _size(roadmap), "build": build}))
    text = _table(rows, _size(roadmap), build, args)
    print(text)
    print(f"wrote {figure(rows, FIGURE)} and the section 'planner' of {write_section('planner', text, args.out)}")


def _plain(row: dict) -> dict:
    """A row with each Result as its cost (None: not validated), for rows.json."""
    out = dict(row)
    for key in ("line", "multi", "plan"):
        result = row[key]
        out[key] = result.total_cost if result is not None and result.success else None
    return out


def _size(roadmap) -> dict:
    return {"postures": len(roadmap), "found": len(roadmap.found), "tried": len(roadmap.edges)}


def figure(rows: list[dict], path: Path) -> Path:
    """Each pair's multistart and planner cost over the straight line's (1: the same; a pair the
    straight line failed is drawn against the planner's cost and marked)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 4.5))
    x = np.arange(len(rows))
    for offset, key, label, color in ((-0.2, "multi", "multistart", "tab:orange"),
                                      (0.2, "plan", "planner", "tab:blue")):
        ratio = [(r[key] / (r["line"] or r["plan"] or math.nan)) if r[key] is not None else math.nan for r in rows]
        ax.bar(x + offset, ratio, 0.4, color=color, label=label)
    failed = [k for k, r in enumerate(rows) if r["line"] is None]
    ax.plot(failed, [1.0] * len(failed), "rx", ms=9, label="straight line failed")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xticks(x, [r["pair"] for r in rows], rotation=70, ha="right", fontsize=7)
    ax.set_yscale("log")
    ax.set_ylabel("cost / straight line's (log)")
    ax.set_title("validated motions between the named postures: cost relative to the straight line (lower is better)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _fmt(cost) -> str:
    return "—" if cost is None else f"{cost:.0f}"


def _t(value) -> str:
    return "—" if value is None else f"{value:.1f}"


def _line(row) -> str:
    return (f"| {row['pair']} | {_fmt(row['line'])} | {_t(row['line_time'] if row['line'] is not None else None)} | "
            f"{_fmt(row['multi'])} ({row['starts']}) | {_t(row['multi_first'])} | {_t(row['multi_best'])} | "
            f"{_fmt(row['plan'])} | {_t(row['plan_first'])} | {_t(row['plan_best'])} | {row['plan_source']} |")


def _table(rows, roadmap: dict, build, args) -> str:
    found = sum(r["plan"] is not None for r in rows)
    line_ok = sum(r["line"] is not None for r in rows)
    multi_ok = sum(r["multi"] is not None for r in rows)
    worse = [r["pair"] for r in rows if r["plan"] is not None and r["line"] is not None
             and r["plan"] > r["line"] * (1 + 1e-6)]
    better = [r for r in rows if r["plan"] is not None and (r["line"] is None or r["plan"] < r["line"] * (1 - 1e-3))]
    beats_multi = sum(r["plan"] is not None and (r["multi"] is None or r["plan"] < r["multi"] * (1 - 1e-3))
                      for r in rows)
    head = ("| motion | straight line: cost | time, s | multistart: cost (starts) | first, s | best, s | "
            "planner: cost | first, s | best, s | best from |\n|---|---|---|---|---|---|---|---|---|---|")
    return (
        f"## The roadmap planner (ocp.plan) against the straight line and multistart\n\n"
        f"Measured {date.today()} on {machine()}; `python benchmarks/planner.py --samples {args.samples} "
        f"--budget {args.budget:g} --workers {args.workers} --pairs {args.pairs}`. N = 100, Pinocchio, midpoint, "
        f"augmented, minimal; every point of the humanoid but its ankle may touch the ground; the weights of "
        f"supine → standing. The roadmap, built once for all queries: the seven named postures and "
        f"{args.samples} samples ({roadmap['postures']} postures held still), {roadmap['found']} of "
        f"{roadmap['tried']} edges found, in {build:.0f} s on {args.workers} Dask workers. Each query: "
        f"{args.budget:g} s of budget (it grows the roadmap too); multistart gets the planner's wall time of "
        f"the same pair. Times are from the start of each method's search; a cost is a validated motion's.\n\n"
        f"{head}\n" + "\n".join(_line(r) for r in rows) + "\n\n"
        f"Validated motions: planner {found} of {len(rows)}, straight line {line_ok}, multistart {multi_ok}. "
        f"The planner's motion is cheaper than the straight line's (by more than 0.1 %, or where the line "
        f"failed) on {len(better)} pairs; costlier on {len(worse)} ({', '.join(worse) or 'none'}): the "
        f"straight line is its first candidate, with half the budget, so it is never costlier where the line "
        f"converges in that time (the straight line's column has no limit). "
        f"Cheaper than multistart in the same time on {beats_multi}. Figure: "
        f"[docs/planner.png](docs/planner.png), each cost over the straight line's."
    )


if __name__ == "__main__":
    main()
