"""``getup plot DIR``: the figures and offline animation of a saved Result."""

from __future__ import annotations

import argparse

from ocp.cli.common import _folder, _identity, _writing
from ocp.storage import FIGURE_FILES, RESULT_FILES, staged


def add_parser(sub) -> None:
    plot = sub.add_parser("plot", help="write the figures and the offline animation of a saved Result")
    plot.add_argument("result", type=_folder, help="folder written by `getup solve`")
    plot.add_argument("--out", type=_folder, default=None, help="output folder (default: the Result's)")
    plot.set_defaults(run=run, output_of=lambda args: args.out or args.result)


def run(args: argparse.Namespace) -> int:
    from ocp import catalog, fidelity
    from ocp.result import Result
    from viz import write_outputs

    out = args.out or args.result
    result = Result.load(args.result)  # a missing or corrupt Result is reported before anything is written
    # The fidelity figure of a Result without its report re-integrates it, on the robot it names.
    model = catalog.model_of(result) if result.validation.get("fidelity") is None else None
    into_own = _identity(out) == _identity(args.result)
    with staged(out, replaces=FIGURE_FILES) as stage:
        if into_own:
            result = Result.load(out)  # again, under the lock: the figures match the Result beside them
        elif any((out / name).exists() for name in RESULT_FILES):
            raise ValueError(f"{out} holds another saved Result, which these figures would not match; "
                             "plot into another folder or into the Result's own")
        if model is not None:
            result.validation["fidelity"] = fidelity.check(result, model)
        with _writing(stage):
            paths = write_outputs(result, stage)
    for path in paths:
        print(f"wrote {out / path.name}")
    return 0
