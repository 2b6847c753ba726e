"""``getup check DIR``: re-integrate a saved Result's intervals and say how far the dynamics drift."""

from __future__ import annotations

import argparse
import sys

from ocp.cli.common import DID_NOT_CONVERGE, _folder, _positive_float


def add_parser(sub) -> None:
    check = sub.add_parser("check", help="re-integrate a saved Result's intervals and print how far the dynamics drift")
    check.add_argument("result", type=_folder, help="folder written by `getup solve`")
    check.add_argument("--tol", type=_positive_float, default=None,
                       help="exit 1 if an interval's angle error is above TOL rad")
    check.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ocp import fidelity
    from ocp.result import Result

    result = Result.load(args.result)
    report = fidelity.check(result)  # on the robot the Result names (ocp.catalog.model_of)
    print(f"{result.task}: {fidelity.summary(report)}")
    if args.tol is not None and not report["max_angle_error"] <= args.tol:
        print(f"getup check: an interval's angle error is above {args.tol:g} rad", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
