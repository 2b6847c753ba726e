"""What a whole `getup solve TASK --no-figures` process spends outside the solver, against the floor.

The floor is a fresh ``python -c "import numpy, casadi"``: no process that solves with casadi
can start and end faster. Each task's process is run --repeats times, interleaved with the floor
(so that a busy spell of the machine hits both); its Ipopt time is read from the Result it wrote
(the phases' ``wall_time``), and outside = whole - Ipopt. A second run of each task under
cProfile splits the outside time into its parts (cProfile's own overhead inflates them: read the
shares). Writes its section of BENCHMARKS.md.

The processes run as a user's do: with Python's bytecode cache (a ``PYTHONDONTWRITEBYTECODE`` of
the calling shell is dropped for them, and the first, warming run writes the cache), so that no
run compiles the package's sources again.

    python benchmarks/process.py [--repeats 5] [--tasks TASK ...] [--before PATH]

``--before`` names another install's ``getup`` (a virtual environment with an earlier commit
installed): both are then run side by side, interleaved.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

from ocp.humanoid import TASK_NAMES

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402

#: The parts of a process, by the function that does each (cumulative time under cProfile).
PARTS = {
    "resolve the task and build the model": "catalog.py:resolve",
    "build both phases' NLPs": "problem.py:nlp",
    "solve (Ipopt)": "problem.py:_run",
    "fidelity check": "check.py:check",
    "save the Result": "result.py:save",
}
PROFILED = """
import cProfile, pstats, sys, time
t0 = time.perf_counter()
import ocp.cli
t1 = time.perf_counter()
profile = cProfile.Profile()
code = profile.runcall(ocp.cli.main, sys.argv[1:])
stats = pstats.Stats(profile).stats
parts = {f"{k[0].rsplit('/', 1)[-1]}:{k[2]}": v[3] for k, v in stats.items()}
print("PARTS", {"import ocp.cli": t1 - t0, **parts})
sys.exit(code)
"""


#: The children's environment: a user's, whose interpreter keeps compiled modules (without it every
#: process compiles the package's modules again).
USER_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def timed(command: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env=USER_ENV)
    return time.perf_counter() - t0


def ipopt_time(out: Path) -> float:
    return sum(p["wall_time"] for p in json.loads((out / "result.json").read_text())["phases"])


def measure(getup: str, task: str, out: Path, repeats: int, floors: list) -> dict:
    """Medians of ``repeats`` processes of ``getup solve task`` and one profiled run's parts."""
    python = str(Path(getup).with_name("python"))  # the interpreter of that install
    command = [getup, "solve", task, "--no-figures", "--quiet", "--out", str(out)]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, env=USER_ENV)  # its caches warm
    wholes, ipopts = [], []
    for _ in range(repeats):
        floors.append(timed([python, "-c", "import numpy, casadi"]))
        wholes.append(timed(command))
        ipopts.append(ipopt_time(out))
    # run from the output's folder: `python -c` puts the working directory first on sys.path
    done = subprocess.run([python, "-c", PROFILED, *command[1:]], check=True, capture_output=True, text=True,
                          cwd=out, env=USER_ENV)
    line = next(ln for ln in done.stdout.splitlines() if ln.startswith("PARTS "))
    profiled = eval(line[len("PARTS "):])  # a dict literal this script's child printed
    return {"whole": statistics.median(wholes), "ipopt": statistics.median(ipopts),
            "outside": statistics.median(w - i for w, i in zip(wholes, ipopts)),
            "parts": {"import ocp.cli": profiled["import ocp.cli"],
                      **{name: profiled.get(where, 0.0) for name, where in PARTS.items()}}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--before", help="another install's getup command, run side by side (an earlier commit)")
    parser.add_argument("--label", default="before", help="what --before is, for the table (a commit)")
    parser.add_argument("--write", action=argparse.BooleanOptionalAction, default=True,
                        help="write the section of BENCHMARKS.md (default yes)")
    args = parser.parse_args()
    installs = {"this commit": shutil.which("getup"), **({args.label: args.before} if args.before else {})}
    rows, floors = [], []
    with tempfile.TemporaryDirectory() as scratch:
        for task in args.tasks:
            for label, getup in installs.items():
                got = measure(getup, task, Path(scratch) / label.replace(" ", "_") / task, args.repeats, floors)
                rows.append((task, label, got))
                print(f"{task}, {label}: whole {got['whole']:.2f} s, Ipopt {got['ipopt']:.2f} s, outside "
                      f"{got['outside']:.2f} s; " + ", ".join(f"{k} {v:.3f}" for k, v in got["parts"].items()),
                      flush=True)
    floor = statistics.median(floors)
    print(f"floor (python -c 'import numpy, casadi'): {floor:.3f} s, median of {len(floors)}")
    names = list(rows[0][2]["parts"])
    lines = [
        "## A whole `getup solve` process, outside the solver",
        "",
        f"`python benchmarks/process.py --repeats {args.repeats}"
        + (f" --before BEFORE/bin/getup --label {args.label}" if args.before else "")
        + f"` on {date.today().isoformat()}; {machine()}. "
        f"Each task's `getup solve TASK --no-figures --quiet` (default path: Pinocchio, PS+D, N = 100, the "
        f"fidelity check included, the derivative and bytecode caches warm) run {args.repeats} times"
        + (f", this commit's and {args.label}'s (another virtual environment) in turn" if args.before else "")
        + ", interleaved with the floor, a fresh `python -c \"import numpy, casadi\"`: "
        f"{floor:.2f} s (median of {len(floors)}). Medians; Ipopt from the Result's phases; outside = whole - Ipopt.",
        "",
        "| task | install | whole process (s) | Ipopt (s) | outside the solver (s) | outside / floor |",
        "| --- | --- | --- | --- | --- | --- |",
        *[f"| {t} | {label} | {g['whole']:.2f} | {g['ipopt']:.2f} | {g['outside']:.2f} | {g['outside'] / floor:.1f} |"
          for t, label, g in rows],
        "",
        "Where the time goes, one more process of each under cProfile (s; its overhead inflates every part; "
        "the interpreter's start and exit are the rest):",
        "",
        "| task | install | " + " | ".join(names) + " |",
        "| --- | --- |" + " --- |" * len(names),
        *[f"| {t} | {label} | " + " | ".join(f"{v:.3f}" for v in g["parts"].values()) + " |" for t, label, g in rows],
    ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        print(f"wrote {write_section('process', text)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
