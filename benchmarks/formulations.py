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
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import robot
from ocp.humanoid import studies
from ocp.humanoid import TASK_NAMES, humanoid_task

sys.path.insert(0, os.path.dirname(__file__))
from sections import BENCHMARKS, machine, write_section  # noqa: E402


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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--N", type=int, default=100)
    parser.add_argument("--backend", default="pinocchio", choices=robot.BACKENDS)
    parser.add_argument("--out", type=Path, default=BENCHMARKS)
    args = parser.parse_args()

    model = robot.humanoid(args.backend)
    tasks = {name: humanoid_task(name).with_options(N=args.N) for name in TASK_NAMES}
    total = len(TASK_NAMES) * (4 + len(robot.BACKENDS) + 3) + 2 * 4
    done = 0

    def progress(label):
        nonlocal done
        done += 1
        print(f"[{done}/{total}] {label}", flush=True)


    rows_54 = {name: studies.formulations(tasks[name], model, "minimal", args.repeats, progress) for name in TASK_NAMES}
    rows_55 = {"minimal": rows_54["supine_to_standing"]}
    for inactive in ("all", "guard"):
        rows_55[inactive] = studies.formulations(tasks["supine_to_standing"], model, inactive, args.repeats, progress)

    target = []
    for backend in robot.BACKENDS:
        m = robot.humanoid(backend)
        for name in TASK_NAMES:
            result, medians = studies.timed(tasks[name], args.repeats, model=m)
            target.append((backend, name, result, sum(medians)))
            progress(f"{backend} {name}: {result.summary()}")
    # Two settings we chose, and the thesis's future-work item of warm-starting the multipliers.
    variants = {"default (monotone barrier)": {}, "adaptive barrier": {"ipopt": {"mu_strategy": "adaptive"}},
                "warm-started multipliers": {"warm_start": True}}
    option_rows = []
    for label, options in variants.items():
        for name in TASK_NAMES:
            result, medians = studies.timed(tasks[name], args.repeats, model=model, **options)
            option_rows.append((label, name, result, sum(medians)))
            progress(f"{label} {name}: {result.summary()}")
    cold = cold_start("supine_to_standing")

    lines = [
        "## Tables 5.4 and 5.5: formulations",
        "",
        f"Produced by `python benchmarks/formulations.py --repeats {args.repeats} --N {args.N}` on {date.today()}.",
        f"Machine: {machine()}.",
        f"Backend for Tables 5.4 and 5.5: `{args.backend}`. Times are the medians of {args.repeats} runs of the",
        "Ipopt call (wall clock, derivatives compiled and cached); iterations are Ipopt's. Thesis figures",
        "(Tables 5.4 and 5.5, ma57, its own machine) are shown beside ours.",
        "",
    ]
    lines.append(studies.markdown_table("Table 5.4: contact formulation and pseudo-static step (minimal contacts)",
                                        rows_54, studies.THESIS_54, "task"))
    lines.append(studies.markdown_table("Table 5.5: non-active contacts on supine -> standing (M1 minimal, M2 all, M3 guard)",
                                        rows_55, studies.THESIS_55, "policy"))
    lines += ["### The target configuration: PS+D, augmented, minimal", "",
              "| backend | task | iterations | solve time (s) | success |", "| --- | --- | --- | --- | --- |"]
    for backend, name, result, seconds in target:
        lines.append(f"| {backend} | {name} | {result.iterations} | {seconds:.2f} | {result.success} |")
    lines += ["", "### Ipopt settings (PS+D, augmented, minimal)", "",
              "| setting | task | iterations | solve time (s) | success |", "| --- | --- | --- | --- | --- |"]
    for label, name, result, seconds in option_rows:
        lines.append(f"| {label} | {name} | {result.iterations} | {seconds:.2f} | {result.success} |")
    lines += ["", f"First run in a fresh process with an empty derivative cache (`getup solve supine_to_standing"
              f" --backend pinocchio`, import, build, compile, both stages, saving): {cold:.1f} s.", ""]
    text = "\n".join(lines)
    print(text)
    write_section("formulations", text, args.out)
    print(f"wrote its section of {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
