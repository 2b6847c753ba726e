"""Writing outputs so that nothing is lost and nothing is left half-written.

- :func:`write_json` / :func:`dumps_json`: strict JSON (no ``Infinity``/``NaN``: they become null).
- :func:`write_atomic`: one file, replaced whole or not at all.
- :func:`staged`: a whole output folder, replaced whole or not at all, by one process at a time.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import math
import os
import re
import secrets
import shutil
import warnings
from pathlib import Path

import numpy as np
from filelock import FileLock, Timeout

RESULT_FILES = frozenset({"result.npz", "result.json"})
# The names viz writes (viz.figures.FIGURES and the page); listed here so that storage needs no
# matplotlib. tests/test_storage.py checks that the two lists agree.
FIGURE_FILES = frozenset({"filmstrip.png", "states_inputs.png", "heel.png", "hand_forces.png", "costs.png",
                          "fidelity.png", "animation.html"})
OUTPUT_FILES = RESULT_FILES | FIGURE_FILES

_REASONS = {errno.ENOSPC: "no space left on device", errno.EDQUOT: "disk quota exceeded",
            errno.EFBIG: "file-size limit", errno.EACCES: "permission denied", errno.EPERM: "permission denied",
            errno.EROFS: "read-only file system", errno.ENOTDIR: "a parent is a file, not a folder",
            errno.EEXIST: "a file is in the way"}


class OutputError(OSError):
    """An output could not be written; the message names the path and the reason."""

    @classmethod
    def from_oserror(cls, path, err: OSError) -> "OutputError":
        if isinstance(err, OutputError):
            return err
        return cls(err.errno, f"{path}: {_REASONS.get(err.errno, err.strerror or str(err))}")

    def __str__(self) -> str:  # just the message, without OSError's "[Errno 28]"
        return self.strerror or super().__str__()


# -- JSON ----------------------------------------------------------------------------------------

def plain(obj):
    """``obj`` with numpy types as Python ones, tuples as lists and non-finite floats as None: what
    strict JSON can hold."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def dumps_json(obj) -> str:
    """Strict JSON text of ``obj`` (non-finite floats as null; numpy scalars and arrays allowed)."""
    return json.dumps(plain(obj), indent=2, allow_nan=False) + "\n"


def write_json(path, obj) -> Path:
    return write_atomic(path, dumps_json(obj))


# -- one file ------------------------------------------------------------------------------------

_TEMP = re.compile(r"\..+\.[0-9a-f]{16}\.tmp")  # write_atomic's temp names, never a user's file


def write_atomic(path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` through a temp file in the same folder and os.replace: a reader,
    a crash or a full disk sees the old file or the new one, never a part."""
    path = Path(path)
    data = data.encode() if isinstance(data, str) else data
    temp = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp")
    try:
        fd = os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies, as for open()
        try:
            view = memoryview(data)
            while view:  # os.write may write less than asked
                view = view[os.write(fd, view):]
            os.fsync(fd)  # the data is on disk before the name points at it
        finally:
            os.close(fd)
        os.replace(temp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        if isinstance(err, OSError):
            raise OutputError.from_oserror(path, err) from err
        raise
    return path


# -- a whole folder ------------------------------------------------------------------------------

@contextlib.contextmanager
def staged(directory, replaces=OUTPUT_FILES):
    """Write the folder ``directory`` as a whole: yields an empty staging folder to write into.

    On enter the target is locked against other processes and checked by really writing into it
    and beside it (an OutputError if it cannot be written: call this before any expensive work).
    On normal exit the files of the old target whose names are not in ``replaces`` are carried
    over (a user's own files survive), the staging folder takes the target's mode and then its
    place in one atomic rename. On an exception the target is left exactly as it was. Nested use
    on the yielded folder works (it is another path). Every OutputError, also those raised in the
    body, names ``directory`` as the caller gave it, never the staging folder.
    """
    target = _check_target(directory)
    lock = _lock(target, directory)
    try:
        _check_writable(target, directory)
        _remove_leftovers(target.parent, target.name)
        stage = _make_stage(target, directory)  # the real try of the parent, which the swap writes
        try:
            try:
                yield stage
            except OutputError as err:  # the caller knows the folder it asked for, not the stage
                if err.strerror:
                    err.strerror = err.strerror.replace(str(stage), str(directory))
                raise
            _carry_over(target, stage, set(replaces), directory)
            _keep_mode(target, stage, directory)
            _swap(stage, target, directory)  # the one step that changes the target, atomic
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        shutil.rmtree(stage, ignore_errors=True)  # the old folder, now under the staging name
    finally:
        _unlock(lock)


def _check_target(directory) -> Path:
    if str(directory).strip() == "":
        raise OutputError(errno.EINVAL, "the output folder is an empty path")
    given = Path(directory)
    for path in (given, *given.parents):  # the nearest existing one must be a folder
        if path.exists():
            if not path.is_dir():
                raise OutputError(errno.ENOTDIR, f"{path} is a file, not a folder")
            break
    target = Path(os.path.realpath(given))  # a symlinked target: replace the folder it points to
    if target.parent == target:
        raise OutputError(errno.EINVAL, f"{directory} cannot be replaced (it is a root folder)")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError.from_oserror(directory, err) from err
    return target


def _in_parent(shown, target: Path, err: OSError) -> OutputError:
    """A write beside the target failed: the error names the target as given and the folder."""
    reason = _REASONS.get(err.errno, err.strerror or str(err))
    return OutputError(err.errno, f"{shown}: {reason} (in its parent folder {target.parent})")


def _check_writable(target: Path, shown) -> None:
    """Create and remove a file in an existing target: os.access answers for the real uid and its
    permission bits, not for this process's capabilities, so only a real write tells."""
    if not target.is_dir():
        return
    probe = target / f".getup-probe.{secrets.token_hex(8)}.tmp"  # a temp name: never carried over
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
        os.unlink(probe)
    except OSError as err:
        with contextlib.suppress(OSError):
            os.unlink(probe)
        raise OutputError.from_oserror(shown, err) from err


def _lock(target: Path, shown) -> FileLock:
    """An exclusive lock on ``.<name>.lock`` beside the target holding this process's pid, or an
    OutputError naming the holder's."""
    path = target.with_name(f".{target.name}.lock")

    def write_pid(fd: int) -> None:
        try:
            os.ftruncate(fd, 0)  # a killed holder's pid may still be there
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as err:  # a full disk: refused before any work, and no empty lock file left
            with contextlib.suppress(OSError):
                os.unlink(path)
            raise OutputError.from_oserror(shown, err) from err

    lock = FileLock(path, blocking=False, on_acquired=write_pid)
    try:
        lock.acquire()
    except OutputError:
        raise
    except Timeout:
        try:
            pid = path.read_text(errors="replace").strip() or "unknown"
        except OSError:  # released and removed since
            pid = "unknown"
        raise OutputError(errno.EBUSY, f"{shown} is being written by another process (pid {pid})") from None
    except OSError as err:  # the parent is not writable: found before any work is done
        raise _in_parent(shown, target, err) from err
    return lock


def _unlock(lock: FileLock) -> None:
    # Removed while still held: a process that opened it meanwhile finds it unlinked once it gets the
    # lock, and filelock then takes the new file (so no two holders, and no lock file left behind).
    with contextlib.suppress(OSError):
        os.unlink(lock.lock_file)
    lock.release()


def _stage_prefix(name: str) -> str:
    return f".{name}.staging-"


def _remove_leftovers(parent: Path, name: str) -> None:
    """Staging folders of ``name`` left by a killed process (we hold the lock: none is live), with
    the stagings and locks of nested writes into them."""
    pattern = re.compile(re.escape(_stage_prefix(name)) + r"[0-9a-f]{16}")
    for entry in os.listdir(parent):
        if pattern.fullmatch(entry):
            shutil.rmtree(parent / entry, ignore_errors=True)
            with contextlib.suppress(OSError):
                os.unlink(parent / f".{entry}.lock")
            _remove_leftovers(parent, entry)


def _make_stage(target: Path, shown) -> Path:
    stage = target.with_name(_stage_prefix(target.name) + secrets.token_hex(8))
    try:
        os.mkdir(stage, 0o777)  # umask applies, as for a folder made by mkdir; writable until the swap
    except OSError as err:
        raise _in_parent(shown, target, err) from err
    return stage


def _keep_mode(target: Path, stage: Path, shown) -> None:
    """Give the written stage the old target's permissions (a read-only folder stays read-only)."""
    try:
        if target.is_dir():
            os.chmod(stage, target.stat().st_mode & 0o7777)
    except OSError as err:
        raise OutputError.from_oserror(shown, err) from err


def _link_or_copy(src, dst) -> None:
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:  # another filesystem, or links not allowed
        shutil.copy2(src, dst, follow_symlinks=False)


def _carry_over(target: Path, stage: Path, replaces: set[str], shown) -> None:
    """Put into ``stage`` what the target has and the new output does not replace."""
    if not target.is_dir():
        return
    try:
        for entry in os.scandir(target):
            dst = stage / entry.name
            if entry.name in replaces or _TEMP.fullmatch(entry.name) or os.path.lexists(dst):
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.copytree(entry.path, dst, symlinks=True, copy_function=_link_or_copy)
            else:
                _link_or_copy(entry.path, dst)
    except OSError as err:
        raise OutputError.from_oserror(shown, err) from err


_RENAME_EXCHANGE = 2  # linux/fs.h


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False if this system or filesystem cannot."""
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _swap(stage: Path, target: Path, shown) -> None:
    """Put ``stage`` at ``target``; afterwards ``stage`` holds the old target (if there was one)."""
    try:
        if not os.path.lexists(target):
            os.rename(stage, target)
        elif not _exchange(stage, target):
            warnings.warn(f"this filesystem cannot swap folders atomically: {target} is replaced by two "
                          "renames, and a crash in between leaves it under a hidden name beside it",
                          RuntimeWarning, stacklevel=4)
            aside = target.with_name(f".{target.name}.old-{secrets.token_hex(8)}")  # never cleaned automatically
            os.rename(target, aside)
            try:
                os.rename(stage, target)
            except OSError:
                os.rename(aside, target)
                raise
            with contextlib.suppress(OSError):  # the new folder is in place: the old one may stay aside
                os.rename(aside, stage)
        _fsync_dir(target.parent)
    except OSError as err:
        raise OutputError.from_oserror(shown, err) from err


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


__all__ = ["FIGURE_FILES", "OUTPUT_FILES", "RESULT_FILES", "OutputError", "dumps_json", "plain", "staged",
           "write_atomic", "write_json"]
