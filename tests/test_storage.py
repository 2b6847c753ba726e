"""ocp/storage.py: strict JSON, files written whole or not at all, folders replaced as a whole."""

from __future__ import annotations

import errno
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from ocp import storage
from ocp.storage import OutputError, dumps_json, staged, write_atomic, write_json

STORAGE = Path(storage.__file__)
# Child processes load storage.py on its own (it needs only numpy): quick to start, many times.
PRELUDE = textwrap.dedent(f"""
    import importlib.util, sys
    spec = importlib.util.spec_from_file_location("storage", {str(STORAGE)!r})
    storage = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(storage)
""")


def child(code: str, *args, prefix=(), **kwargs) -> subprocess.Popen:
    return subprocess.Popen([*prefix, sys.executable, "-c", PRELUDE + textwrap.dedent(code), *map(str, args)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


# A child that stages sys.argv[1] and prints the OutputError, if any (exit 3), or "written".
STAGE = textwrap.dedent("""
    try:
        with storage.staged(sys.argv[1]) as stage:
            with storage.staged(stage, replaces=storage.RESULT_FILES) as inner:  # as Result.save does
                storage.write_atomic(inner / "result.npz", b"x" * 100_000)
    except storage.OutputError as err:
        print(err)
        sys.exit(3)
    print("written")
""")


def strict_loads(text: str):
    def reject(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=reject)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# -- JSON ----------------------------------------------------------------------------------------

def test_strict_parse_rejects_what_json_dumps_writes_by_default():
    with pytest.raises(ValueError, match="Infinity"):
        strict_loads(json.dumps({"x": math.inf}))


def test_non_finite_floats_become_null_everywhere(tmp_path):
    obj = {"inf": math.inf, "nan": float("nan"), "array": np.array([1.5, np.nan, -np.inf]),
           "tuple": (np.float32(np.inf), np.int64(3), np.bool_(True)), "nested": {"x": np.float64(-np.inf)},
           "matrix": np.array([[1, 2], [3, 4]]), "path": Path("a/b")}
    expected = {"inf": None, "nan": None, "array": [1.5, None, None], "tuple": [None, 3, True],
                "nested": {"x": None}, "matrix": [[1, 2], [3, 4]], "path": "a/b"}
    assert strict_loads(dumps_json(obj)) == expected
    write_json(tmp_path / "r.json", obj)
    assert strict_loads((tmp_path / "r.json").read_text()) == expected


# -- one file ------------------------------------------------------------------------------------

def test_write_atomic_replaces_the_file(tmp_path):
    path = tmp_path / "f.txt"
    path.write_text("old")
    assert write_atomic(path, "new") == path
    assert path.read_text() == "new" and os.listdir(tmp_path) == ["f.txt"]


def test_file_size_limit_leaves_the_old_file_and_names_the_reason(tmp_path):
    path = tmp_path / "animation.html"
    path.write_text("old page")
    proc = child("""
        import resource, signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of being killed
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
        try:
            storage.write_atomic(sys.argv[1], b"x" * 100_000)
        except storage.OutputError as err:
            print(err)
            sys.exit(3)
    """, path)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert f"{path}: file-size limit" in out
    assert path.read_text() == "old page"
    assert os.listdir(tmp_path) == ["animation.html"]  # no temp file left


def test_disk_full_leaves_the_old_file_and_names_the_reason(tmp_path, monkeypatch):
    path = tmp_path / "result.json"
    path.write_text("old")

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(storage.os, "fsync", full)
    with pytest.raises(OutputError, match=r"result\.json: no space left on device") as caught:
        write_atomic(path, "new" * 1000)
    assert caught.value.errno == errno.ENOSPC
    assert path.read_text() == "old" and os.listdir(tmp_path) == ["result.json"]


# -- a whole folder ------------------------------------------------------------------------------

@pytest.fixture
def old(tmp_path) -> Path:
    """A folder holding an earlier output and a file of the user's."""
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "result.json").write_text("old result")
    (folder / "filmstrip.png").write_text("old figure")
    (folder / "notes.txt").write_text("mine")
    (folder / "mine").mkdir()
    (folder / "mine" / "data.csv").write_text("1,2")
    return folder


def test_new_folder_and_its_parents_are_made(tmp_path):
    target = tmp_path / "a" / "b" / "out"
    with staged(target) as stage:
        assert stage.parent == target.parent and stage.name.startswith(".")
        (stage / "result.json").write_text("new")
    assert snapshot(target) == {"result.json": b"new"}
    assert os.listdir(target.parent) == ["out"]  # no staging folder, no lock file left


def test_outputs_are_replaced_and_the_users_files_survive(old):
    mode = old.stat().st_mode
    with staged(old) as stage:
        (stage / "result.json").write_text("new result")
    # filmstrip.png is an output this run did not write: gone rather than left beside a new result.
    assert snapshot(old) == {"result.json": b"new result", "notes.txt": b"mine", "mine/data.csv": b"1,2"}
    assert old.stat().st_mode == mode
    assert sorted(os.listdir(old.parent)) == ["out"]


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_an_exception_leaves_the_old_folder_exactly_as_it_was(old, error):
    before = snapshot(old)
    with pytest.raises(error):
        with staged(old) as stage:
            (stage / "result.json").write_text("half")
            raise error()
    assert snapshot(old) == before
    assert sorted(os.listdir(old.parent)) == ["out"]


def test_nested_staging_as_result_save_will_do(old):
    with staged(old) as outer:
        with staged(outer, replaces=storage.RESULT_FILES) as inner:
            (inner / "result.json").write_text("new result")
            (inner / "result.npz").write_text("arrays")
        (outer / "filmstrip.png").write_text("new figure")
    assert snapshot(old) == {"result.json": b"new result", "result.npz": b"arrays", "filmstrip.png": b"new figure",
                             "notes.txt": b"mine", "mine/data.csv": b"1,2"}
    assert sorted(os.listdir(old.parent)) == ["out"]


def test_a_second_writer_is_refused_and_told_the_pid(old):
    (old.parent / ".out.lock").write_text("123456789\n")  # left by a killed holder with a longer pid
    holder = child("""
        import time
        with storage.staged(sys.argv[1]) as stage:
            print("locked", flush=True)
            time.sleep(60)
    """, old)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match=rf"{old} is being written by another process \(pid {holder.pid}\)"):
            with staged(old):
                pytest.fail("entered a folder another process is writing")
    finally:
        holder.kill()
        holder.wait()
    with staged(old) as stage:  # the kernel dropped the dead holder's lock
        (stage / "result.json").write_text("new")
    assert (old / "result.json").read_text() == "new"
    assert sorted(os.listdir(old.parent)) == ["out"]  # and its lock file went with this writer's


def test_the_same_process_cannot_stage_one_folder_twice(old):
    with staged(old):
        with pytest.raises(OutputError, match=rf"pid {os.getpid()}"):
            with staged(old):
                pass


def test_targets_that_cannot_be_written_are_refused_on_enter(tmp_path):
    file = tmp_path / "file"
    file.write_text("x")
    for target, message in [("", "empty path"), (file, f"{file} is a file, not a folder"),
                            (file / "sub", f"{file} is a file, not a folder")]:
        with pytest.raises(OutputError, match=message):
            with staged(target):
                pytest.fail("entered")
    assert file.read_text() == "x" and os.listdir(tmp_path) == ["file"]


def test_a_read_only_parent_is_refused_on_enter(tmp_path, unprivileged):
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        proc = child(STAGE, "ro/out", cwd=tmp_path, prefix=unprivileged)
        out, err = proc.communicate(timeout=60)
    finally:
        parent.chmod(0o755)
    assert proc.returncode == 3, err
    assert out == f"ro/out: permission denied (in its parent folder {os.path.realpath(parent)})\n"
    assert os.listdir(parent) == []


def test_a_read_only_target_is_refused_on_enter_naming_it_as_given(tmp_path, unprivileged):
    # Its files are writable, but the folder is not: neither the swap nor removing it would work.
    target = tmp_path / "out"
    target.mkdir()
    (target / "result.npz").write_text("old")
    target.chmod(0o555)
    try:
        proc = child(STAGE, "out", cwd=tmp_path, prefix=unprivileged)
        out, err = proc.communicate(timeout=60)
    finally:
        target.chmod(0o755)
    assert proc.returncode == 3, err
    assert out == "out: permission denied\n"  # not the staging folder, and before anything is written
    assert os.listdir(tmp_path) == ["out"] and snapshot(target) == {"result.npz": b"old"}


def test_a_read_only_target_that_can_be_written_keeps_its_mode(old, overrides_modes):
    old.chmod(0o555)
    with staged(old) as stage:
        assert stage.stat().st_mode & 0o200  # the stage is writable while it is written ...
        with staged(stage, replaces=storage.RESULT_FILES) as inner:
            assert inner.stat().st_mode & 0o200
            (inner / "result.json").write_text("new result")
    assert old.stat().st_mode & 0o7777 == 0o555  # ... and has the old folder's mode once swapped in
    old.chmod(0o755)
    assert snapshot(old) == {"result.json": b"new result", "notes.txt": b"mine", "mine/data.csv": b"1,2"}


def test_write_errors_name_the_folder_as_given_never_a_staging_folder(tmp_path):
    # Python ignores SIGXFSZ: a write past the limit fails with EFBIG.
    limit = "import resource; resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
    proc = child(limit + STAGE, "out", cwd=tmp_path)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert out == "out/result.npz: file-size limit\n"
    assert os.listdir(tmp_path) == []


def test_a_full_disk_is_refused_on_enter_and_leaves_nothing(small_disk, old):
    target = Path(shutil.copytree(old, small_disk.path / "out"))
    before = snapshot(target)
    small_disk.fill()
    with pytest.raises(OutputError, match=rf"^{target}: no space left on device$") as caught:
        with staged(target):  # the lock file's pid is the first thing written
            pytest.fail("entered")
    assert caught.value.errno == errno.ENOSPC
    small_disk.fill(pages_left=1)  # the lock's pid fits, the output does not
    with pytest.raises(OutputError, match=rf"^{target}/result\.json: no space left on device$"):
        with staged(target) as stage:
            write_atomic(stage / "result.json", "new result" * 1000)
    assert sorted(os.listdir(small_disk.path)) == ["filler", "out"]  # no lock file or staging folder
    assert snapshot(target) == before


def test_without_rename_exchange_two_renames_and_a_warning(old, monkeypatch):
    monkeypatch.setattr(storage, "_exchange", lambda a, b: False)
    with pytest.warns(RuntimeWarning, match="cannot swap folders atomically"):
        with staged(old) as stage:
            (stage / "result.json").write_text("new")
    assert snapshot(old) == {"result.json": b"new", "notes.txt": b"mine", "mine/data.csv": b"1,2"}
    assert sorted(os.listdir(old.parent)) == ["out"]


def test_leftovers_of_killed_runs_are_removed(old):
    parent = old.parent
    dead = parent / ".out.staging-0123456789abcdef"  # a killed run's staging folder ...
    (dead / "half").mkdir(parents=True)
    nested = parent / "..out.staging-0123456789abcdef.staging-fedcba9876543210"  # ... and a nested one's
    nested.mkdir()
    (parent / "..out.staging-0123456789abcdef.lock").write_text("1")
    (parent / ".out.staging-notes").write_text("not ours")  # not a staging name: kept
    with staged(old) as stage:
        (stage / "result.json").write_text("new")
    assert sorted(os.listdir(parent)) == [".out.staging-notes", "out"]


def test_sigkill_at_any_moment_leaves_a_matching_pair(tmp_path):
    """A process rewrites a folder over and over (a.bin and b.bin must hold the same bytes); it is
    killed at random moments. After each kill the folder holds one complete pair, never a mix."""
    target = tmp_path / "out"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    writer = """
        import random, time
        from pathlib import Path
        rng = random.Random(int(sys.argv[2]))
        i = 0
        while True:
            i += 1
            data = f"{sys.argv[2]}-{i}|".encode() * rng.randrange(1, 40_000)
            with storage.staged(sys.argv[1], replaces={"a.bin", "b.bin"}) as stage:
                storage.write_atomic(stage / "a.bin", data)
                time.sleep(rng.random() * 0.003)
                (stage / "b.bin").write_bytes(data)  # a plain write: the swap alone must protect it
            if i == 1:
                print("ready", flush=True)
    """
    rng = random.Random(20261214)
    kills = 0
    for run in range(30):
        proc = child(writer, target, run)
        try:
            assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
            time.sleep(rng.uniform(0.0, 0.05))
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        kills += proc.returncode == -signal.SIGKILL
        a, b = (target / "a.bin").read_bytes(), (target / "b.bin").read_bytes()
        assert a == b and a.startswith(f"{run}-".encode()), f"mixed or stale pair after kill {run}"
        assert (target / "keep.txt").read_text() == "mine"
    assert kills == 30
    with staged(target, replaces={"a.bin", "b.bin"}):  # the next clean run removes every leftover
        pass
    assert sorted(os.listdir(tmp_path)) == ["out"]
    assert sorted(os.listdir(target)) == ["keep.txt"]


def test_output_files_are_the_names_viz_writes():
    from viz import figures

    assert storage.FIGURE_FILES == {f"{name}.png" for name in figures.FIGURES} | {"animation.html"}
    assert storage.OUTPUT_FILES == storage.FIGURE_FILES | {"result.npz", "result.json"}
