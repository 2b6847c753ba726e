"""What is built once and kept on disk between processes: where (:func:`cache_root`) and how
(:func:`remembered`).

Three things are kept: the compiled NLP derivatives (:mod:`ocp.codegen`, its own self-checking
folders), the robot models the Pinocchio backend builds (:func:`remembered`), so that a new
process loads its model instead of importing Pinocchio, parsing the URDF three times and running
the compiled extension, and the postures :func:`robot.postures.nearest_feasible` searches
(``benchmarks/process.py`` measures what that saves).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
import warnings
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")
#: Bump when anything that shapes a remembered value but is not in its key changes.
SCHEMA = 1
_unwritable: set[str] = set()  # folders already warned about, once per process


def cache_root() -> Path:
    """Where built things are kept: $GETUP_CACHE or ~/.cache/getup."""
    if os.environ.get("GETUP_CACHE"):
        return Path(os.environ["GETUP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "getup"


def key(parts) -> str:
    """A hash of ``parts`` (str or bytes), length-prefixed so that no two different lists hash alike."""
    h = hashlib.sha256()
    for part in (str(SCHEMA), *parts):
        data = part if isinstance(part, bytes) else str(part).encode()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:20]


def remembered(kind: str, parts, build: Callable[[], T]) -> T:
    """``build()``'s value, kept as ``cache_root()/kind/<key(parts)>.pickle`` and read back from there
    by every later call with the same ``parts``.

    ``parts`` must name everything the value depends on (its inputs, the versions and sources of
    the code that builds it). A file that cannot be read back (cut, or from an incompatible
    version) is rebuilt with a one-line warning; a folder that cannot be written is warned about
    once and the value returned unkept. Files are written whole and then renamed, so a reader
    never sees half of one.
    """
    folder = cache_root() / kind
    path = folder / f"{key(parts)}.pickle"
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except (FileNotFoundError, NotADirectoryError):  # not built yet (or the folder is not one: said below)
        pass
    except Exception as err:  # noqa: BLE001 - any unreadable file is rebuilt, and said so
        warnings.warn(f"cached {kind} {path} cannot be read back ({type(err).__name__}: {err}); rebuilding",
                      stacklevel=2)
    value = build()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        handle, staging = tempfile.mkstemp(prefix=".staging-", dir=folder)
        try:
            with os.fdopen(handle, "wb") as f:
                pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(staging, path)
        finally:
            if os.path.exists(staging):
                os.unlink(staging)
    except OSError as err:
        if str(folder) not in _unwritable:
            _unwritable.add(str(folder))
            warnings.warn(f"cannot keep the {kind} in {folder} ({err.strerror or err}); each process builds "
                          "it again", stacklevel=2)
    return value


__all__ = ["SCHEMA", "cache_root", "key", "remembered"]
