"""``getup sweep TASK --grid NAME=V1,V2 --out DIR``: one task over a grid of settings, on Dask."""

from __future__ import annotations

import argparse
import sys

from ocp.cli.common import DID_NOT_CONVERGE, TASK_HELP, _folder, _positive_int
from ocp.formulation import pseudo_static_default


def add_parser(sub) -> None:
    from ocp.explore.sweeps import FOOT, GRID_NAMES, WEIGHTS

    others = [name for name in GRID_NAMES if name not in (*WEIGHTS, *FOOT)]
    sweep = sub.add_parser("sweep", help="solve a task over a grid of settings on Dask and write a table of runs")
    sweep.add_argument("task", help=TASK_HELP)
    sweep.add_argument("--grid", action="append", required=True, metavar="NAME=V1,V2,...",
                       help="values of one setting (repeat for more; one value fixes it): a weight of the task's cost "
                            f"terms ({', '.join(WEIGHTS)}; L_u a factor on W_u), the feet of a built-in task "
                            f"({', '.join(FOOT)}), {', '.join(others)} (mode PS+D or D)")
    sweep.add_argument("--out", type=_folder, required=True, help="the sweep's folder: runs.parquet and runs/<id>/")
    sweep.add_argument("--csv", action="store_true", help="also export the table as runs.csv")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://host:port); default: a local cluster")
    sweep.add_argument("--workers", type=_positive_int, default=None,
                       help="local cluster: single-threaded workers (default: one per core)")
    sweep.add_argument("--resume", action="store_true", help="continue the sweep in --out, skipping finished runs")
    sweep.set_defaults(run=run)


def check_fits(task, grid: dict) -> None:
    """A grid name the task has nothing for (a weight of a cost term it lacks, the feet of a
    robot without them) is named before the sweep starts, rather than failing every run."""
    from ocp.explore.sweeps import FOOT, WEIGHTS
    from ocp.humanoid import foot_of

    for name in grid:
        if name in WEIGHTS and name not in task.weights:
            raise ValueError(f"--grid {name}: task {task.name!r} has no cost term {name}; its costs are "
                             f"{', '.join(task.weights) or 'none'}")
        if name in FOOT and foot_of(task) is None:
            raise ValueError(f"--grid {name}: task {task.name!r} has no feet (a FootConstraint) to change")


def run(args: argparse.Namespace) -> int:
    from ocp import catalog
    from ocp.explore.sweeps import TABLE, export_csv, parse_grid, sweep

    grid = parse_grid(args.grid)  # an unknown name or a bad value is named before anything starts
    # A built-in name: a run that changes the contact searches its postures again. A task file is
    # checked here and read again by the sweep, whose runs' Results then remember it.
    own = {}
    if catalog.kind(args.task) == "file":
        definition, model = catalog.resolve(args.task)
        check_fits(definition, grid)
        if not pseudo_static_default(definition, model):
            own["base"] = {"mode": "D"}
    try:
        rows = sweep(args.task, grid, out=args.out, scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                     **own)
    except KeyboardInterrupt:
        print(f"getup sweep: the finished runs are kept in {args.out}; --resume continues the sweep", file=sys.stderr)
        raise
    failed = [r for r in rows if not r.get("success")]
    tables = [args.out / TABLE] + ([export_csv(args.out)] if args.csv else [])
    print(f"wrote {len(rows)} rows to {' and '.join(map(str, tables))} ({len(rows) - len(failed)} succeeded, "
          f"{len(failed)} failed) and their Results under {args.out / 'runs'}")
    if failed:
        print(f"getup sweep: {len(failed)} run(s) failed: " + "; ".join(
            f"{r['run']} {r.get('failure') or r.get('status')}" for r in failed[:5]), file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
