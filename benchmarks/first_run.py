"""What the first solve of each task costs, compiling its NLP derivatives, against a warm cache.

Each task is solved by `getup solve TASK --out DIR --no-figures --quiet` in a fresh process,
first with an empty derivative cache (``GETUP_CACHE`` pointed at a new folder: the process
generates and compiles the C of the task's pieces), then again with that cache warm. Reported:
the build time of the Result's phases (``Phase.build_time``: symbolic derivatives, code
generation and compilation, Ipopt's setup) and the whole process's wall time. Writes its section
of BENCHMARKS.md.

    python benchmarks/first_run.py [--tasks TASK ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from ocp.humanoid import TASK_NAMES

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402


def run(task: str, cache: Path, out: Path) -> tuple[float, float, float]:
    """(build time of the phases, Ipopt time, whole process) in s, of one `getup solve` process."""
    t0 = time.perf_counter()
    subprocess.run(["getup", "solve", task, "--out", str(out), "--no-figures", "--quiet"], check=True,
                   env={**os.environ, "GETUP_CACHE": str(cache)}, stdout=subprocess.DEVNULL)
    whole = time.perf_counter() - t0
    phases = json.loads((out / "result.json").read_text())["phases"]
    return sum(p["build_time"] for p in phases), sum(p["wall_time"] for p in phases), whole


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for task in args.tasks:
            cache = Path(scratch) / task / "cache"
            cold = run(task, cache, Path(scratch) / task / "cold")
            warm = run(task, cache, Path(scratch) / task / "warm")
            rows.append((task, cold, warm))
            print(f"{task}: cold build {cold[0]:.1f} s, process {cold[2]:.1f} s; warm build {warm[0]:.1f} s, "
                  f"process {warm[2]:.1f} s", flush=True)
    lines = [
        "## The first solve of a task: compiling its derivatives",
        "",
        f"`python benchmarks/first_run.py` on {date.today().isoformat()}; {machine()}; load average {load:.1f} "
        "when it started. Default backend, PS+D, N = 100, fidelity check included. Each cell one fresh "
        "`getup solve TASK --no-figures --quiet` process: cold, with an empty derivative cache (`GETUP_CACHE`); "
        "warm, the same again with that cache. Build: the phases' `build_time` (derivatives, C generation and "
        "compilation, Ipopt's setup).",
        "",
        "| task | cold: build (s) | cold: Ipopt (s) | cold: whole process (s) | warm: build (s) | warm: whole process (s) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for task, cold, warm in rows:
        lines.append(f"| {task} | {cold[0]:.1f} | {cold[1]:.2f} | {cold[2]:.1f} | {warm[0]:.2f} | {warm[2]:.1f} |")
    text = "\n".join(lines)
    print(text)
    write_section("first_run", text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
