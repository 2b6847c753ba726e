"""The disk caches: the compiled derivatives (keyed without codegen, self-checking, and clear when
it fails) and the Pinocchio backend's models (read back without Pinocchio, rebuilt when unreadable)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from ocp import codegen

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def functions(scale: float = 1.0) -> dict[str, dict[str, ca.Function]]:
    """A stage-like dict of small SX Functions: f(x, p) = scale * sin(x) * p and its derivatives."""
    x, p, lam, sigma = ca.SX.sym("x", 3), ca.SX.sym("p", 2), ca.SX.sym("lam", 3), ca.SX.sym("sigma")
    g = scale * ca.sin(x) * p[0] + p[1] * x**2
    c = ca.sumsqr(g)
    lag = sigma * c + ca.dot(lam, g)
    return {"s": {
        "eval": ca.Function("s_eval", [x, p], [g, c]),
        "grad": ca.Function("s_grad", [x, p], [ca.gradient(c, x)]),
        "jac": ca.Function("s_jac", [x, p], [ca.vec(ca.densify(ca.jacobian(g, x)))]),
        "hess": ca.Function("s_hess", [x, p, lam, sigma], [ca.vec(ca.densify(ca.hessian(lag, x)[0]))]),
    }}


def check(compiled, reference) -> None:
    """The compiled Functions agree with the SX ones at a few random points."""
    rng = np.random.default_rng(3)
    for stage, group in reference.items():
        for kind, f in group.items():
            assert compiled[stage][kind].class_name() == ("SXFunction" if kind == "eval" else "External")
            for _ in range(3):
                args = [rng.normal(size=f.size_in(i)) for i in range(f.n_in())]
                for got, want in zip(compiled[stage][kind].call(args), f.call(args)):
                    np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12, atol=1e-12)


def library(cache: Path, scale: float = 1.0) -> Path:
    return cache / "ocp" / codegen._key(functions(scale), ("-O1",)) / "stages.so"


def run(script: str, env: dict[str, str], cache: Path) -> subprocess.CompletedProcess:
    """A fresh process, so a crash on loading (SIGBUS) shows as its exit code."""
    prelude = (f"import sys; sys.path[:0] = [{str(HERE)!r}, {str(ROOT)!r}]\n"
               "from test_codegen import functions, check\nfrom ocp import codegen\n")
    return subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(script)], capture_output=True, text=True,
                          env={**os.environ, "GETUP_CACHE": str(cache), **env}, timeout=120)


COMPILE_AND_CHECK = "check(codegen.compile_functions(functions()), functions()); print('ok')"


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("GETUP_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_results_equal_the_sx_functions(cache):
    reference = functions()
    compiled = codegen.compile_functions(reference)
    check(compiled, reference)
    assert compiled["s"]["eval"] is reference["s"]["eval"]  # eval stays in casadi's VM
    assert library(cache).is_file() and (library(cache).parent / "stages.sha256").is_file()
    assert not list(library(cache).parent.glob(".staging-*"))  # the staging folder is cleaned up


def test_warm_cache_does_no_codegen_and_needs_no_compiler(cache, monkeypatch):
    codegen.compile_functions(functions())
    def forbidden(*args, **kwargs):
        raise AssertionError("code generation on a warm cache")
    monkeypatch.setattr(ca, "CodeGenerator", forbidden)
    monkeypatch.setattr(codegen.subprocess, "run", forbidden)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check(codegen.compile_functions(functions()), functions())


def test_key_follows_functions_and_flags():
    assert codegen._key(functions(), ("-O1",)) == codegen._key(functions(), ("-O1",))  # rebuilt: same key
    assert codegen._key(functions(2.0), ("-O1",)) != codegen._key(functions(), ("-O1",))
    assert codegen._key(functions(), ("-O2",)) != codegen._key(functions(), ("-O1",))


def stage(scale: float = 1.0):
    """functions()'s piece as an ocp.assembly.Stage, whose derivatives the Stage derives itself."""
    from ocp.assembly import Stage

    x, p, d = ca.SX.sym("x", 3), ca.SX.sym("p", 2), ca.SX.sym("d", 0)
    g = scale * ca.sin(x) * p[0] + p[1] * x**2
    return Stage("s", x, p, d, g, ca.sumsqr(g), np.arange(3).reshape(3, 1), np.zeros((0, 1)), np.zeros((3, 1)),
                 np.zeros((3, 1)), {})


def test_a_stage_is_keyed_by_its_expressions_and_the_code_that_derives_its_derivatives(cache, monkeypatch):
    from ocp import assembly

    def key(piece):
        return codegen._key({"s": piece.functions()}, ("-O1",), {"s": piece.fingerprint()})

    assert key(stage()) == key(stage())  # rebuilt: same key
    assert key(stage(2.0)) != key(stage())
    assert key(stage()) != codegen._key({"s": stage().functions()}, ("-O1",))  # not the serialized derivatives'
    # the library a fingerprint names holds that stage's derivatives
    check(codegen.compile_functions({"s": stage().functions()}, fingerprints={"s": stage().fingerprint()}),
          {"s": stage().functions()})
    before = key(stage())
    monkeypatch.setattr(assembly, "_derivation", lambda: "derived some other way")
    assert key(stage()) != before


def test_a_warm_stage_derives_nothing_and_its_nlp_reads_the_patterns_from_the_library(cache):
    from ocp.assembly import BlockNLP

    codegen.compile_functions({"s": stage().functions()}, fingerprints={"s": stage().fingerprint()})  # cold
    warm, reference = stage(), stage()
    loaded = codegen.compile_functions({"s": warm.functions()}, fingerprints={"s": warm.fingerprint()})
    assert "jac" not in vars(warm) and "hess" not in vars(warm)  # never derived
    jac, hess = warm.patterns(loaded["s"])
    assert jac == reference.jac.sparsity() and hess == reference.hess.sparsity()
    # The block NLP of the loaded Functions is the one of the stage's own SX Functions.
    x, p, lam = np.array([0.3, -1.2, 0.7]), np.array([1.5, -0.4]), np.array([0.2, -1.0, 0.6])
    for a, b in zip(BlockNLP(3, 2, [warm], loaded).options.values(), BlockNLP(3, 2, [reference]).options.values()):
        args = [x, p] + ([2.0, lam] if a.n_in() == 4 else [])
        for got, want in zip(a.call(args), b.call(args)):
            np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12, atol=1e-12)


def test_a_lazy_group_refuses_a_function_named_unlike_its_declared_name():
    from ocp.assembly import Functions

    x = ca.SX.sym("x")
    group = Functions({"eval": "s_eval", "grad": "s_grad"},
                      {"eval": lambda: ca.Function("s_eval", [x], [x]), "grad": lambda: ca.Function("other", [x], [x])})
    assert group["eval"].name() == "s_eval" and list(group) == ["eval", "grad"]
    with pytest.raises(RuntimeError, match="the grad Function is called 'other', declared 's_grad'"):
        group["grad"]  # a library would be searched for s_grad and not hold it


def test_a_stage_that_derives_its_own_way_is_keyed_by_its_serialized_functions():
    from ocp.assembly import Stage

    class Doubled(Stage):  # its own Hessian: code the fingerprint's module source does not hold
        def __post_init__(self):
            super().__post_init__()
            self.hess = 2 * self.hess

    plain = stage()
    doubled = Doubled(*(getattr(plain, f) for f in ("name", "z", "p", "d", "g", "c", "index", "data", "lbg", "ubg",
                                                    "outputs")))
    assert plain.fingerprint() is not None and doubled.fingerprint() is None


def test_warm_cache_in_a_process_without_compiler(cache, tmp_path):
    codegen.compile_functions(functions())
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {"PATH": str(empty), "CC": "/nonexistent"}
    done = run(COMPILE_AND_CHECK, env, cache)  # same key in a new process, and no compiler needed
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
    assert "Warning" not in done.stderr
    cold = run("""
        try:
            codegen.compile_functions(functions(2.0))
        except RuntimeError as e:
            print(e)
    """, env, cache)
    assert "compiling the NLP derivatives needs a C compiler" in cold.stdout and "/nonexistent" in cold.stdout


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_damaged_library_heals(cache, damage):
    codegen.compile_functions(functions())
    lib = library(cache)
    data = lib.read_bytes()
    lib.write_bytes({"truncated": data[: len(data) // 2], "garbage": b"garbage" * 100, "empty": b""}[damage])
    done = run(COMPILE_AND_CHECK, {}, cache)
    assert done.returncode == 0 and done.stdout.strip() == "ok", (done.returncode, done.stderr)
    assert f"{lib} does not match its checksum" in done.stderr
    assert len(done.stderr.strip().splitlines()) <= 2  # the warning and the source line it points at
    again = run(COMPILE_AND_CHECK, {}, cache)  # healed: no further warning
    assert again.returncode == 0 and again.stderr == ""


def test_library_that_does_not_load_heals(cache):
    """A checksum that matches garbage (e.g. written by a broken tool) is caught by dlopen."""
    codegen.compile_functions(functions())
    lib = library(cache)
    lib.write_bytes(b"garbage")
    key = lib.parent.name
    (lib.parent / "stages.sha256").write_text(f"sha256 {codegen._sha256(lib)}\nkey {key}\n")
    with pytest.warns(UserWarning, match=r"^compiled-derivative library .*stages\.so does not load \(.*file too short"):
        check(codegen.compile_functions(functions()), functions())


def test_missing_checksum_recompiles(cache):
    codegen.compile_functions(functions())
    (library(cache).parent / "stages.sha256").unlink()
    with pytest.warns(UserWarning, match="has no checksum file; recompiling"):
        check(codegen.compile_functions(functions()), functions())
    assert (library(cache).parent / "stages.sha256").is_file()


@pytest.mark.parametrize("with_checksums", [True, False])
def test_swapped_libraries_are_detected(cache, with_checksums):
    codegen.compile_functions(functions(1.0))
    codegen.compile_functions(functions(2.0))
    one, two = library(cache, 1.0).parent, library(cache, 2.0).parent
    for name in ["stages.so", "stages.sha256"] if with_checksums else ["stages.so"]:
        (one / name).rename(one / "swap")
        (two / name).rename(one / name)
        (one / "swap").rename(two / name)
    reason = "was recorded for key" if with_checksums else "does not match its checksum"
    done = run("""
        check(codegen.compile_functions(functions(1.0)), functions(1.0))
        check(codegen.compile_functions(functions(2.0)), functions(2.0))
        print('ok')
    """, {}, cache)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr
    assert done.stderr.count(reason) == 2, done.stderr


def test_failing_compiler_is_named(cache, monkeypatch):
    monkeypatch.setenv("CC", "/bin/false")
    with pytest.raises(RuntimeError) as error:
        codegen.compile_functions(functions())
    message = str(error.value)
    assert "compiling the NLP derivatives failed" in message
    assert "`/bin/false -O1 -fPIC -shared" in message and "exited with code 1" in message
    assert "it printed nothing" in message
    assert not library(cache).exists() and not list(library(cache).parent.glob(".staging-*"))


def test_compiler_errors_are_shown(cache, monkeypatch, tmp_path):
    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\necho 'stages.c:1: error: something is wrong' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(RuntimeError, match=r"(?s)exited with code 3; its last lines:\nstages.c:1: error: something"):
        codegen.compile_functions(functions())


def test_file_size_limit_is_reported(cache):
    done = run("""
        import resource, signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # so the write fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, resource.RLIM_INFINITY))
        try:
            codegen.compile_functions(functions())
        except RuntimeError as e:
            print(e)
    """, {}, cache)
    assert done.returncode == 0, done.stderr
    message = done.stdout.strip()
    assert "compiling the NLP derivatives" in message and "disk full or file-size limit" in message
    assert f"writing {library(cache).parent}/.staging-" in message and "stages.c failed" in message
    assert not list(library(cache).parent.glob(".staging-*")) and not library(cache).exists()
    check(codegen.compile_functions(functions()), functions())  # without the limit it compiles


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_unusable_cache_falls_back_to_a_temporary_one(tmp_path, monkeypatch, where):
    file = tmp_path / "file"
    file.write_text("not a folder")
    bad = file if where == "a file" else file / "cache"
    monkeypatch.setenv("GETUP_CACHE", str(bad))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check(codegen.compile_functions(functions()), functions())
        check(codegen.compile_functions(functions()), functions())  # warm in the temporary cache
        check(codegen.compile_functions(functions(2.0)), functions(2.0))
    messages = [str(w.message) for w in caught]
    assert len(messages) == 1, messages  # once, in one line
    assert messages[0].startswith(f"compiled-derivative cache {bad} is unusable (Not a directory")
    assert "; using a temporary cache at " in messages[0] and "\n" not in messages[0]
    tmp = Path(messages[0].rsplit(" ", 1)[1])
    assert tmp.is_dir() and tmp != bad


def test_temporary_cache_is_removed_at_exit(tmp_path):
    file = tmp_path / "file"
    file.write_text("")
    done = run("""
        import warnings
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check(codegen.compile_functions(functions()), functions())
        print(str(caught[0].message).rsplit(" ", 1)[1])
    """, {}, file / "cache")
    assert done.returncode == 0, done.stderr
    assert not Path(done.stdout.strip()).exists()


def test_no_usable_cache_at_all(tmp_path, monkeypatch):
    file = tmp_path / "file"
    file.write_text("")
    monkeypatch.setenv("GETUP_CACHE", str(file / "cache"))
    monkeypatch.setattr(codegen.tempfile, "tempdir", str(file / "tmp"))
    with pytest.raises(RuntimeError) as error:
        codegen.compile_functions(functions())
    message = str(error.value)
    assert "compiled-derivative cache" in message and str(file / "cache") in message and str(file / "tmp") in message


@pytest.mark.parametrize("lock", [True, False])
def test_concurrent_compiles_of_one_key(cache, lock):
    """Four processes start compiling one key at once: with the lock one compiles and the others
    load its library; without it their renames interleave, and still every one loads a whole library."""
    script = (f"import time; time.sleep(max(0.0, {__import__('time').time() + 1.0} - time.time()))\n"
              + ("" if lock else "codegen.FileLock = type('NoLock', (), {'__init__': lambda self, path: None,\n"
                                 "    'acquire': lambda self: None, 'release': lambda self: None})\n")
              + "check(codegen.compile_functions(functions(), log=print), functions()); print('ok')")
    prelude = (f"import sys; sys.path[:0] = [{str(HERE)!r}, {str(ROOT)!r}]\n"
               "from test_codegen import functions, check\nfrom ocp import codegen\n")
    env = {**os.environ, "GETUP_CACHE": str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", prelude + script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env) for _ in range(4)]
    results = [p.communicate(timeout=120) + (p.returncode,) for p in procs]
    for out, err, code in results:
        assert code == 0 and out.splitlines()[-1] == "ok" and err == "", err
    compiles = sum(out.startswith("compiling NLP derivatives") for out, _, _ in results)
    assert compiles == 1 if lock else compiles >= 1
    done = run(COMPILE_AND_CHECK, {}, cache)  # the published library and checksum agree
    assert done.returncode == 0 and done.stderr == ""
    assert not list(library(cache).parent.glob(".staging-*"))


# -- the Pinocchio backend's models (robot.cache.remembered) ----------------------------------------

MODEL_IN_A_NEW_PROCESS = """
import sys, json, numpy as np, robot
m = robot.humanoid("pinocchio")
q = np.array([1.5, 6.0, 0.2, 3.0, 6.0])
print(json.dumps({"pinocchio": "pinocchio" in sys.modules, "M": np.array(m.mass_matrix(q)).tolist(),
                  "masses": list(m.links.masses)}))
"""


def test_a_model_is_built_once_and_read_back_by_the_next_process_without_pinocchio(cache):
    import json

    from robot import pinocchio_backend
    from robot.params import HumanoidParams

    p = HumanoidParams()  # built here without the cache, as humanoid() builds it
    reference = pinocchio_backend._construct(pinocchio_backend.HUMANOID_URDF.read_text(), p.point_names,
                                             (0.0, -p.g, 0.0), "humanoid", "humanoid URDF", None, p, False)
    q = np.array([1.5, 6.0, 0.2, 3.0, 6.0])
    runs = []
    for _ in range(2):
        done = run(MODEL_IN_A_NEW_PROCESS, {}, cache)
        assert done.returncode == 0, done.stderr
        runs.append(json.loads(done.stdout.splitlines()[-1]))
    assert len(list((cache / "models").glob("*.pickle"))) == 1
    assert runs[0]["pinocchio"] and not runs[1]["pinocchio"]  # built, then read back
    for got in runs:
        np.testing.assert_allclose(got["M"], np.array(reference.mass_matrix(q)), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(got["masses"], reference.links.masses)


def test_models_of_other_parameters_are_kept_apart(cache):
    from robot import pinocchio_backend
    from robot.params import HumanoidParams

    heavy = HumanoidParams(m=(6.32, 20.7, 46.8, 3.96, 3.26))
    light, heavier = pinocchio_backend.humanoid(), pinocchio_backend.humanoid(heavy)
    assert heavier.links.masses[2] == pytest.approx(46.8) and light.links.masses[2] == pytest.approx(36.8)
    assert pinocchio_backend.humanoid(heavy).links.masses[2] == pytest.approx(46.8)  # read back: its own file
    assert len(list((cache / "models").glob("*.pickle"))) == 2


def test_an_unreadable_model_file_is_rebuilt_with_a_warning(cache):
    from robot import pinocchio_backend

    pinocchio_backend.humanoid()
    (kept,) = (cache / "models").glob("*.pickle")
    kept.write_bytes(kept.read_bytes()[:1000])  # cut
    with pytest.warns(UserWarning, match="cannot be read back .* rebuilding"):
        model = pinocchio_backend.humanoid()
    assert model.links.masses[2] == pytest.approx(36.8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # healed: read back quietly
        assert pinocchio_backend.humanoid().nq == 5
    assert not list((cache / "models").glob(".staging-*"))


def test_a_model_cache_that_cannot_be_written_is_said_once_and_the_model_still_built(tmp_path, monkeypatch):
    from robot import cache as disk_cache
    from robot import pinocchio_backend

    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("GETUP_CACHE", str(blocker))
    monkeypatch.setattr(disk_cache, "_unwritable", set())
    with pytest.warns(UserWarning, match="cannot keep the models in .*a_file/models"):
        model = pinocchio_backend.humanoid()
    assert model.links.masses[2] == pytest.approx(36.8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per process
        pinocchio_backend.humanoid()
