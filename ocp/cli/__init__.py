"""The ``getup`` command line: list tasks, solve them, report on the dynamics backends.

A task is a built-in task's name or a .toml task file (any planar robot's URDF and task).

Exit codes (README, "Exit codes"): 0 success, 1 the solve did not converge (its Result is still
written, marked FAILED), 2 bad input, 3 the output could not be written, 130 interrupted, 141 the
reader of the output went away.
"""

from __future__ import annotations

import argparse
import os
import sys

from ocp.cli import check, execute, mpc, plan, plot, report, show, solve, sweep, tasks
from ocp.cli.common import BAD_INPUT, CANNOT_WRITE, DID_NOT_CONVERGE, INTERRUPTED, _identity
from ocp.storage import OutputError

BROKEN_PIPE = 141  # what a shell reports for a program its pipe's reader closed (128 + SIGPIPE)
#: The subcommands, in the order `getup --help` lists them; each module has add_parser(sub) and run(args).
SUBCOMMANDS = (report, tasks, solve, plot, check, show, sweep, mpc, execute, plan)


class _Parser(argparse.ArgumentParser):
    """Bad arguments get one line that names them (argparse would print the whole usage first)."""

    def error(self, message):
        self.exit(BAD_INPUT, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def parser() -> _Parser:
    main_parser = _Parser(prog="getup", description=__doc__)
    sub = main_parser.add_subparsers(dest="command", required=True)
    for command in SUBCOMMANDS:
        command.add_parser(sub)
    return main_parser


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)  # argument errors exit 2 here, naming the argument
    out = args.output_of(args) if hasattr(args, "output_of") else None  # the folder it writes, if any
    before = _identity(out) if out else None
    try:
        return args.run(args)
    except BrokenPipeError:  # the reader went away (`getup tasks | head`): nothing left to say to it
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that exiting flushes nowhere
        return BROKEN_PIPE
    except KeyboardInterrupt:
        where = ""
        if out:
            where = f"; {out} left as it was" if _identity(out) == before else f" after {out} was written"
        print(f"getup {args.command}: interrupted{where}", file=sys.stderr)
        return INTERRUPTED
    except OutputError as err:
        print(f"getup {args.command}: could not write output: {err}", file=sys.stderr)
        return CANNOT_WRITE
    except (ValueError, FileNotFoundError, ImportError, RuntimeError) as err:
        print(f"getup {args.command}: error: {err}", file=sys.stderr)
        return BAD_INPUT


__all__ = ["BAD_INPUT", "CANNOT_WRITE", "DID_NOT_CONVERGE", "INTERRUPTED", "main"]
