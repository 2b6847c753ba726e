"""Reproduce the thesis's Tables 5.4 and 5.5 and write them to BENCHMARKS.md.

Table 5.4: the four tasks x embedded/augmented contacts x direct (D) / pseudo-static first (PS+D),
minimal contacts. Table 5.5: the three ways of treating non-active contacts (M1 minimal, M2 all,
M3 guard) on supine -> standing. Each configuration is solved ``--repeats`` times; iterations are
deterministic, times are medians. A cold run (empty cache of compiled derivatives, in a fresh
process) measures the first-run cost.

    python benchmarks/formulations.py [--repeats 3] [--N 100] [--out BENCHMARKS.md]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import casadi as ca

import robot
from ocp.solve import solve
from ocp.tasks import TASK_NAMES, humanoid_task

# Table 5.4 of the thesis: (iterations, seconds) per task and column; PS+D as (PS, D) pairs.
THESIS_54 = {
    "prone_to_standing": {("embedded", "D"): (200, 311), ("embedded", "PS+D"): ((383, 37), (337, 49)),
                          ("augmented", "D"): (181, 707), ("augmented", "PS+D"): ((291, 32), (442, 113))},
    "standing_to_prone": {("embedded", "D"): (317, 648), ("embedded", "PS+D"): ((703, 20), (440, 27)),
                          ("augmented", "D"): (193, 827), ("augmented", "PS+D"): ((209, 16), (308, 51))},
    "supine_to_standing": {("embedded", "D"): (953, 1408), ("embedded", "PS+D"): ((1114, 19), (592, 26)),
                           ("augmented", "D"): (346, 1170), ("augmented", "PS+D"): ((265, 21), (311, 66))},
    "standing_to_supine": {("embedded", "D"): (86, 128), ("embedded", "PS+D"): ((258, 25), (174, 36)),
                           ("augmented", "D"): (91, 257), ("augmented", "PS+D"): ((250, 19), (240, 65))},
}
# Table 5.5 (supine -> standing).
THESIS_55 = {
    "minimal": {("embedded", "D"): (953, 1408), ("embedded", "PS+D"): ((1114, 19), (592, 26)),
                ("augmented", "D"): (346, 1170), ("augmented", "PS+D"): ((265, 21), (311, 66))},
    "all": {("embedded", "D"): (676, 1120), ("embedded", "PS+D"): ((1372, 19), (1315, 27)),
            ("augmented", "D"): (355, 2363), ("augmented", "PS+D"): ((247, 21), (357, 132))},
    "guard": {("embedded", "D"): (239, 283), ("embedded", "PS+D"): ((1214, 19), (468, 21)),
              ("augmented", "D"): (379, 775), ("augmented", "PS+D"): ((234, 21), (363, 35))},
}
COLUMNS = [("embedded", "D"), ("embedded", "PS+D"), ("augmented", "D"), ("augmented", "PS+D")]


def run(task, model, contacts, mode, inactive, repeats):
    """Solve ``repeats`` times; return the last Result and the median time of each phase."""
    times, result = [], None
    for _ in range(repeats):
        result = solve(task, model=model, contacts=contacts, inactive=inactive, pseudo_static=(mode == "PS+D"))
        times.append([p.wall_time for p in result.phases])
    medians = [statistics.median(t[k] for t in times) for k in range(len(times[0]))]
    return result, medians


def cell(result, medians) -> tuple[str, str]:
    """'iterations' and 'time' entries in the thesis's format, e.g. '286 (=265+21)'."""
    its = [p.iterations for p in result.phases]
    flag = "" if result.success else f" FAILED ({result.status})"
    if len(its) == 1:
        return f"{its[0]}{flag}", f"{medians[0]:.2f}"
    return f"{sum(its)} (={its[0]}+{its[1]}){flag}", f"{sum(medians):.2f} (={medians[0]:.2f}+{medians[1]:.2f})"


def thesis_cell(entry) -> tuple[str, str]:
    its, secs = entry
    if isinstance(its, tuple):
        return f"{sum(its)} (={its[0]}+{its[1]})", f"{sum(secs)} (={secs[0]}+{secs[1]})"
    return str(its), str(secs)


def table(title, rows, thesis, label) -> list[str]:
    lines = [f"### {title}", "",
             "| " + label + " | | " + " | ".join(f"{c} {m}" for c, m in COLUMNS) + " |",
             "| --- | --- |" + " --- |" * len(COLUMNS)]
    for name, cells in rows.items():
        ours = [cell(*cells[col]) for col in COLUMNS]
        theirs = [thesis_cell(thesis[name][col]) for col in COLUMNS]
        lines.append(f"| {name} | iterations | " + " | ".join(o[0] for o in ours) + " |")
        lines.append("| | thesis | " + " | ".join(t[0] for t in theirs) + " |")
        lines.append("| | time (s) | " + " | ".join(o[1] for o in ours) + " |")
        lines.append("| | thesis (s) | " + " | ".join(t[1] for t in theirs) + " |")
    return lines + [""]


def cold_start(task: str) -> float:
    """Wall time of a whole `getup solve` in a fresh process with an empty derivative cache."""
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, GETUP_CACHE=cache)
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", task, "--backend", "pinocchio",
                               "--quiet", "--out", out], env=env, capture_output=True, text=True)
        elapsed = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"cold run of {task} failed: {done.stderr}")
    return elapsed


def machine() -> str:
    cpu = "unknown CPU"
    try:
        cpu = next(l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, casadi {ca.__version__} (Ipopt with MUMPS)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--N", type=int, default=100)
    parser.add_argument("--backend", default="pinocchio", choices=robot.BACKENDS)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "BENCHMARKS.md")
    args = parser.parse_args()

    model = robot.humanoid(args.backend)
    tasks = {name: humanoid_task(name).with_options(N=args.N) for name in TASK_NAMES}
    total = len(TASK_NAMES) * 4 + 2 * 4 + len(robot.BACKENDS) * len(TASK_NAMES)
    done = 0

    def progress(label):
        nonlocal done
        done += 1
        print(f"[{done}/{total}] {label}", flush=True)

    rows_54 = {}
    for name in TASK_NAMES:
        rows_54[name] = {}
        for contacts, mode in COLUMNS:
            rows_54[name][(contacts, mode)] = run(tasks[name], model, contacts, mode, "minimal", args.repeats)
            progress(f"{name} {contacts} {mode}: {rows_54[name][(contacts, mode)][0].summary()}")
    rows_55 = {"minimal": rows_54["supine_to_standing"]}
    for inactive in ("all", "guard"):
        rows_55[inactive] = {}
        for contacts, mode in COLUMNS:
            rows_55[inactive][(contacts, mode)] = run(tasks["supine_to_standing"], model, contacts, mode, inactive, args.repeats)
            progress(f"supine_to_standing {inactive} {contacts} {mode}: {rows_55[inactive][(contacts, mode)][0].summary()}")

    target = []
    for backend in robot.BACKENDS:
        m = robot.humanoid(backend)
        for name in TASK_NAMES:
            result, medians = run(tasks[name], m, "augmented", "PS+D", "minimal", args.repeats)
            target.append((backend, name, result, sum(medians)))
            progress(f"{backend} {name}: {result.summary()}")
    cold = cold_start("supine_to_standing")

    lines = [
        "# Benchmarks",
        "",
        f"Produced by `python benchmarks/formulations.py --repeats {args.repeats} --N {args.N}` on {date.today()}.",
        f"Machine: {machine()}.",
        f"Backend for Tables 5.4 and 5.5: `{args.backend}`. Times are the medians of {args.repeats} runs of the",
        "Ipopt call (wall clock, derivatives compiled and cached); iterations are Ipopt's. Thesis figures",
        "(Tables 5.4 and 5.5, ma57, its own machine) are shown beside ours.",
        "",
    ]
    lines += table("Table 5.4: contact formulation and pseudo-static step (minimal contacts)", rows_54, THESIS_54, "task")
    lines += table("Table 5.5: non-active contacts on supine -> standing (M1 minimal, M2 all, M3 guard)", rows_55, THESIS_55,
                   "policy")
    lines += ["### The target configuration: PS+D, augmented, minimal", "",
              "| backend | task | iterations | solve time (s) | success |", "| --- | --- | --- | --- | --- |"]
    for backend, name, result, seconds in target:
        lines.append(f"| {backend} | {name} | {result.iterations} | {seconds:.2f} | {result.success} |")
    lines += ["", f"First run in a fresh process with an empty derivative cache (`getup solve supine_to_standing"
              f" --backend pinocchio`, import, build, compile, both stages, saving): {cold:.1f} s.", ""]
    text = "\n".join(lines)
    print(text)
    args.out.write_text(text)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
