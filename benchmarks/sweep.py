"""Sweep throughput on Dask: solves per minute with 1 and 2 local workers.

One sweep of supine -> standing (N = 100, PS+D, Pinocchio, augmented, minimal) over a grid of
kappa and L_yH, run ``--repeats`` times with each number of workers into a fresh folder, timed
from the call to its return: starting the cluster, each worker's first build (derivatives from
the disk cache), every solve with its CVODES re-integration, saving every Result and the table.
The 1-minute load average before each run says whether the machine was busy. Writes its
section of BENCHMARKS.md.

    python benchmarks/sweep.py [--repeats 3] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from ocp.explore.sweeps import sweep

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402

GRID = {"kappa": [3e4, 4e4, 5e4, 6e4], "L_yH": [250.0, 500.0, 1000.0, 2000.0]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--N", type=int, default=100)
    args = parser.parse_args()
    runs = len(GRID["kappa"]) * len(GRID["L_yH"])
    table = {}
    for workers in args.workers:
        times, loads, failed, solve = [], [], 0, []
        for k in range(args.repeats):
            loads.append(os.getloadavg()[0])
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                rows = sweep("supine_to_standing", GRID, out=Path(tmp) / "sweep", base={"N": args.N},
                             workers=workers, progress=False)
                times.append(time.perf_counter() - t0)
            failed += sum(not r["success"] for r in rows)
            solve.append(sum(r["time"] for r in rows))
            print(f"{workers} worker(s), run {k + 1}: {times[-1]:.1f} s for {runs} solves, load before {loads[-1]:.2f}",
                  flush=True)
        table[workers] = (statistics.median(times), failed, statistics.median(solve), max(loads))

    lines = [f"## Sweep throughput on Dask (`python benchmarks/sweep.py`, {date.today()})", "",
             f"Machine: {machine()}.", "",
             f"One sweep of {runs} runs (supine → standing, N = {args.N}, PS+D, Pinocchio, augmented, minimal; "
             f"κ ∈ {{3, 4, 5, 6}}·10⁴ N/m × W_H ∈ {{250, 500, 1000, 2000}}), timed from the `ocp.sweep` call to "
             "its return: starting the LocalCluster, each worker's first build (compiled derivatives from the disk "
             "cache), every solve with its CVODES re-integration, and writing every Result and the table. "
             f"Median of {args.repeats} runs each.", "",
             "| workers | wall time (s) | solves per minute | speed-up | worker time per run (s) | failed runs "
             "| highest 1-min load before a run |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    first = table[args.workers[0]][0]
    for workers, (wall, failed, solve, load) in table.items():
        lines.append(f"| {workers} | {wall:.1f} | {60 * runs / wall:.0f} | {first / wall:.2f} | {solve / runs:.2f} "
                     f"| {failed} | {load:.2f} |")
    busy = max(v[3] for v in table.values())
    lines += ["", ("The machine was otherwise idle (load below 0.5 before every run)." if busy < 0.5 else
                   f"The machine was loaded by other jobs (1-min load up to {busy:.2f} on {os.cpu_count()} cores "
                   "before a run): read the times as upper bounds and the speed-up as a lower bound.")]
    text = "\n".join(lines)
    print(text)
    write_section("sweep", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
