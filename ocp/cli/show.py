"""``getup show DIR``: play a saved Result in a live meshcat viewer."""

from __future__ import annotations

import argparse

from ocp.cli.common import _folder, _positive_float


def add_parser(sub) -> None:
    show = sub.add_parser("show", help="play a saved Result in a live meshcat viewer")
    show.add_argument("result", type=_folder, help="folder written by `getup solve`")
    show.add_argument("--open", action="store_true", help="open the viewer in a browser")
    show.add_argument("--seconds", type=_positive_float, default=3600.0, help="how long to serve (default 3600)")
    show.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time

    from ocp.result import Result
    from viz.animation import show

    result = Result.load(args.result)
    show(result, open_browser=args.open)
    print(f"playing {result.task}; serving for {args.seconds:g} s (Ctrl-C to stop)")
    try:
        time.sleep(args.seconds)
    except KeyboardInterrupt:
        pass
    return 0
