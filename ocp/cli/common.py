"""What the subcommands share: the exit codes, argument types, the one-call solve's defaults,
the output folder's write wrapper."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import math
import os
import sys
from pathlib import Path

from ocp.storage import OutputError

DID_NOT_CONVERGE, BAD_INPUT, CANNOT_WRITE, INTERRUPTED = 1, 2, 3, 130


def defaults_of(function) -> dict:
    """The keyword defaults of ``function`` (``ocp.solve``, ``ocp.mpc.closed_loop``): the command
    line's too, so that each has one."""
    return {name: p.default for name, p in inspect.signature(function).parameters.items()
            if p.default is not inspect.Parameter.empty}


def _integer(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _integer(text, 1, "a positive integer")


def _nonnegative_int(text: str) -> int:
    return _integer(text, 0, "a non-negative integer")


def _folder(text: str) -> Path:
    if not text.strip():  # Path("") is the current folder: never what was meant
        raise argparse.ArgumentTypeError("must name a folder, got ''")
    return Path(text)


def _coarse(text: str):
    """--coarse: a number of intervals, none, or auto (0 is the deprecated spelling of none)."""
    if text in ("auto", "none"):
        return None if text == "none" else text
    value = _nonnegative_int(text)
    if value == 0:
        print("getup: --coarse 0 is deprecated, write --coarse none", file=sys.stderr)
        return None
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


@contextlib.contextmanager
def _writing(stage: Path):
    """Any OSError while writing into the staging folder is an OutputError (exit 3); staged()
    then names the files under --out as the user gave it."""
    try:
        yield
    except OSError as err:
        raise OutputError.from_oserror(err.filename or stage, err) from None


def _identity(path) -> tuple[int, int] | None:
    """Which folder is at ``path`` now (None if none): tells whether an interrupted run replaced it."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


TASK_HELP = "a built-in task's name (see `getup tasks`) or a .toml task file"


def with_foot_margin(task, margin: float, given: bool):
    """``task`` planned ``--foot-margin`` m inside its feet's soles (:func:`ocp.humanoid.with_foot_margin`);
    a margin asked of a task without the humanoid's feet is an error, the default one is left out."""
    from ocp.humanoid import foot_of
    from ocp.humanoid import with_foot_margin as tightened

    if foot_of(task) is None:
        if given and margin:
            raise ValueError(f"--foot-margin: the task {task.name} has no feet (no foot constraint)")
        return task
    try:
        return tightened(task, margin)
    except ValueError as err:  # FootConstraint names what is wrong with the margin
        raise ValueError(f"--foot-margin: {err}") from None
