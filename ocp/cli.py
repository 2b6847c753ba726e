"""The ``getup`` command line."""

from __future__ import annotations

import argparse
import sys


def _report(args: argparse.Namespace) -> int:
    from robot.report import dynamics_report

    print(dynamics_report(states=args.states, seed=args.seed))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="getup", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    report = sub.add_parser(
        "report",
        help="compare the two dynamics backends and print their casadi graph sizes",
    )
    report.add_argument("--states", type=int, default=100, help="random states to compare (default 100)")
    report.add_argument("--seed", type=int, default=0, help="seed of the random states (default 0)")
    report.set_defaults(run=_report)
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, FileNotFoundError, ImportError) as err:
        print(f"getup {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
