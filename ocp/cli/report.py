"""``getup report``: the backend comparison, graph sizes and postures."""

from __future__ import annotations

import argparse

from ocp.cli.common import _nonnegative_int, _positive_int


def add_parser(sub) -> None:
    report = sub.add_parser("report", help="compare the two dynamics backends and print their casadi graph sizes")
    report.add_argument("--states", type=_positive_int, default=100, help="random states to compare (default 100)")
    report.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the random states (default 0)")
    report.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from robot.report import dynamics_report

    print(dynamics_report(states=args.states, seed=args.seed))
    return 0
