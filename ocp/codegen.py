"""Compiled stage derivatives, cached on disk and checked before they are loaded.

:func:`compile_functions` generates C for a set of casadi Functions, compiles it once into a
shared library and loads the Functions back from it. The cache folder is keyed by the
Functions' serialized form (or by what a stage's Functions are derived from: its fingerprint),
so a warm cache needs neither code generation nor a compiler; each
library is stored beside a checksum that also records its key, and is rebuilt (with a one-line
warning) when it is missing, corrupt, moved or does not load.
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import casadi as ca
from filelock import FileLock

from robot.cache import cache_root

# Bump when anything that shapes the library but is not hashed changes (codegen options, layout).
SCHEMA = 1
LIBRARY, CHECKSUM, LOCK = "stages.so", "stages.sha256", "lock"
_DISK_FULL = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT}

_fallbacks: dict[str, Path] = {}  # unusable cache root -> this process's temporary cache


def compile_functions(functions: dict[str, dict[str, ca.Function]], flags: tuple[str, ...] = ("-O1",),
                      log=None, fingerprints: dict[str, list[str]] | None = None) -> dict[str, dict[str, ca.Function]]:
    """The same Functions, generated as C, compiled once into a shared library and loaded.

    The library is cached under :func:`cache_root` by a hash of the serialized Functions, the
    compiler flags, casadi's version and the platform, so a task compiles the first time it is
    built and never again. ``fingerprints`` may stand in for a group's derivatives in that hash:
    how they are derived from its ``eval`` (:meth:`ocp.assembly.Stage.fingerprint`), hashed with
    the serialized ``eval``, far cheaper to serialize than the derivatives. ``eval`` stays an SX Function: it is cheap, and
    nlpsol differentiates it once to report multipliers. A group may be lazy
    (:class:`ocp.assembly.Functions`, built when read): with a fingerprint and a warm library, only
    its ``eval`` is ever built.
    """
    names = {stage: _names(group) for stage, group in functions.items()}
    wanted = [name for group in names.values() for kind, name in group.items() if kind != "eval"]
    if not wanted:
        return functions
    key = _key(functions, flags, fingerprints)
    root = cache_root()
    root = _fallbacks.get(str(root), root)
    loaded = _load(root / "ocp" / key / LIBRARY, key, wanted)
    if loaded is None:
        # Only now is every Function built (a lazy group, ocp.assembly.Functions, builds on reading).
        compiled = [functions[stage][kind] for stage, group in names.items() for kind in group if kind != "eval"]
        try:
            library = _build(root, key, compiled, flags, log)
        except _Unusable as e:
            library = _build(_fallback(root, e.reason), key, compiled, flags, log)
        loaded, error = _open(library, wanted)
        if loaded is None:
            raise RuntimeError(f"the freshly compiled NLP derivatives {library} do not load ({error})")
    return {stage: {kind: group[kind] if kind == "eval" else loaded[names[stage][kind]] for kind in names[stage]}
            for stage, group in functions.items()}


def _names(group) -> dict[str, str]:
    """Each Function's name by kind, read from a lazy group (:class:`ocp.assembly.Functions`) without building it."""
    return group.names() if hasattr(group, "names") else {kind: f.name() for kind, f in group.items()}


def _key(functions, flags, fingerprints=None) -> str:
    """A hash of everything the library depends on, computed without generating any C."""
    names = {stage: _names(group) for stage, group in functions.items()}
    h = hashlib.sha256()
    parts = [str(SCHEMA), ca.__version__, sys.platform, platform.machine(), *flags]
    for stage, group in functions.items():
        given = (fingerprints or {}).get(stage)
        if given is not None:  # eval and how the rest is derived from it (and the names the library has)
            parts += [stage, "fingerprint", *(f"{kind} {name}" for kind, name in names[stage].items()),
                      group["eval"].serialize(), *given]
            continue
        for kind in names[stage]:
            if kind != "eval":
                parts += [stage, kind, group[kind].serialize()]
    for part in parts:  # length-prefixed, so no two different lists hash alike
        data = part.encode()
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:16]


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _verify(library: Path, key: str) -> str | None:
    """Why ``library`` must not be loaded, or None if its checksum and key match."""
    try:
        recorded = dict(line.split(" ", 1) for line in (library.parent / CHECKSUM).read_text().splitlines())
        actual = _sha256(library)
    except FileNotFoundError as e:
        return "has no checksum file" if e.filename != str(library) else "vanished"
    except (OSError, ValueError, UnicodeDecodeError) as e:
        return f"or its checksum file cannot be read ({e})"
    if recorded.get("key") != key:
        return f"was recorded for key {recorded.get('key')}, not {key} (moved from another cache folder?)"
    if actual != recorded.get("sha256"):
        return "does not match its checksum (truncated or corrupt)"
    return None


def _load(library: Path, key: str, names) -> dict[str, ca.Function] | None:
    """The Functions of a verified library, or None (with a one-line warning if it is unfit)."""
    if not library.is_file():  # a cold cache (or a root that is a file: _build will say so)
        return None
    reason = _verify(library, key)
    if reason is None:  # dlopen only once the checksum matched: a truncated library would SIGBUS
        loaded, error = _open(library, names)
        if loaded is not None:
            return loaded
        reason = f"does not load ({error})"
    warnings.warn(f"compiled-derivative library {library} {reason}; recompiling", stacklevel=3)
    return None


def _open(library: Path, names) -> tuple[dict[str, ca.Function] | None, str | None]:
    """The Functions called ``names`` loaded from ``library``, or dlopen's reason for refusing it, in one line."""
    try:
        return {name: ca.external(name, str(library)) for name in names}, None
    except RuntimeError as e:  # casadi's message lists every directory it searched
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        mine = [ln.removeprefix("Error code: ") for ln in lines if ln.startswith(f"Error code: {library}:")]
        return None, (mine or lines or ["unknown error"])[0][:300]


class _Unusable(RuntimeError):
    """The cache folder cannot be created or written; caught to fall back to a temporary one."""

    def __init__(self, reason: str):
        super().__init__(f"compiled-derivative cache is unusable ({reason})")
        self.reason = reason


def _fallback(root: Path, reason: str) -> Path:
    """A per-process temporary cache, announced once, for a cache root that cannot be written."""
    try:
        tmp = Path(tempfile.mkdtemp(prefix="getup-cache-"))
    except OSError as e:
        raise RuntimeError(f"compiled-derivative cache {root} is unusable ({reason}), and no temporary cache "
                           f"could be made in {tempfile.gettempdir()} ({e.strerror})") from None
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    _fallbacks[str(root)] = tmp
    warnings.warn(f"compiled-derivative cache {root} is unusable ({reason}); using a temporary cache at {tmp}",
                  stacklevel=3)
    return tmp


def _build(root: Path, key: str, compiled, flags, log) -> Path:
    """Compile into a private staging folder of the cache, then publish by atomic renames."""
    folder = root / "ocp" / key
    library = folder / LIBRARY
    try:
        folder.mkdir(parents=True, exist_ok=True)
        lock = FileLock(folder / LOCK)
        lock.acquire()  # concurrent builds of one key wait here, then find the library the first one made
    except OSError as e:
        raise _Unusable(f"{e.strerror}: {e.filename}") from None
    try:
        names = [f.name() for f in compiled]
        if library.is_file() and _verify(library, key) is None and _open(library, names)[0] is not None:
            return library  # built by another process while we waited
        try:
            staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=folder))
        except OSError as e:
            raise _Unusable(f"{e.strerror}: {e.filename}") from None
        try:
            _compile(staging, compiled, flags, log)
            _write(staging / CHECKSUM, f"sha256 {_sha256(staging / LIBRARY)}\nkey {key}\n")
            # The library first, then its checksum: a reader never sees a checksum without its library.
            (staging / LIBRARY).replace(library)
            (staging / CHECKSUM).replace(folder / CHECKSUM)
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # partial C, objects and libraries
    finally:
        lock.release()
    return library


def _compile(staging: Path, compiled, flags, log) -> None:
    cg = ca.CodeGenerator("stages.c", {"with_header": False})
    for f in compiled:
        cg.add(f)
    source = cg.dump()  # written by us, not casadi, so a failed write raises instead of truncating
    _write(staging / "stages.c", source)
    command = [*_compiler(), *flags, "-fPIC", "-shared", "stages.c", "-o", LIBRARY, "-lm"]
    if log:
        log(f"compiling NLP derivatives ({len(source) / 1e6:.1f} MB of C) into {staging.parent}")
    t0 = time.perf_counter()
    try:  # relative names in the staging folder: the same source always gives the same bytes
        done = subprocess.run(command, cwd=staging, capture_output=True, text=True, errors="replace")
    except OSError as e:
        raise RuntimeError(f"compiling the NLP derivatives failed: cannot run {shlex.join(command[:1])} "
                           f"({e.strerror})") from None
    if done.returncode != 0 or not (staging / LIBRARY).is_file():
        status = (f"exited with code {done.returncode}" if done.returncode >= 0
                  else f"was killed by signal {-done.returncode}")
        if done.returncode == 0:
            status += " but wrote no library"
        output = (done.stderr.strip() or done.stdout.strip()).splitlines()[-15:]
        tail = ("; its last lines:\n" + "\n".join(output)) if output else "; it printed nothing"
        raise RuntimeError(f"compiling the NLP derivatives failed: `{shlex.join(command)}` "
                           f"{status}{tail}")
    if log:
        log(f"compiled in {time.perf_counter() - t0:.1f} s")


def _compiler() -> list[str]:
    """$CC (which may carry arguments, e.g. "ccache gcc"), else cc, else gcc."""
    cc = shlex.split(os.environ.get("CC", ""))
    for command in ([cc] if cc else []) + [["cc"], ["gcc"]]:
        path = shutil.which(command[0])
        if path:
            return [path, *command[1:]]
    raise RuntimeError(f"compiling the NLP derivatives needs a C compiler, but {'$CC=' + shlex.join(cc) + ', ' if cc else ''}"
                       "cc and gcc are not on PATH; install one, set $CC, or pass compiled=False to evaluate "
                       "the derivatives in casadi's virtual machine instead")


def _write(path: Path, text: str) -> None:
    try:
        with open(path, "w") as fh:
            fh.write(text)
    except OSError as e:
        what = "disk full or file-size limit" if e.errno in _DISK_FULL else "cannot write"
        raise RuntimeError(f"compiling the NLP derivatives: writing {path} failed: {what} ({e.strerror})") from None
