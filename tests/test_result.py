"""Results that move: what a saved Result carries, what loading refuses, what validation counts."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import robot
from ocp.humanoid import Weights, humanoid_task
from ocp.problem import Problem
from ocp.result import Result
from ocp.tasks import Task
from robot.urdf import example_robot_urdf


@pytest.fixture(scope="module")
def result(models):
    return Problem(humanoid_task("standing_to_supine").with_options(N=15), model=models["pinocchio"]).solve()


@pytest.mark.solve
def test_a_saved_result_carries_everything_to_reproduce_it(result, tmp_path):
    result.save(tmp_path)
    meta = json.loads((tmp_path / "result.json").read_text(), parse_constant=lambda c: pytest.fail(f"JSON has {c}"))
    assert meta["schema"] == 4 and meta["definition"]["contact"]["kappa"] == 5e4
    assert meta["definition"]["constraints"][0]["foot"] == {"a01": 0.2, "a02": 0.058, "mu": 1.0}
    assert meta["model"]["urdf"].startswith("<?xml") and "/work/" not in json.dumps(meta)  # no absolute paths
    assert set(meta["versions"]) >= {"casadi", "pin", "numpy", "getup-trajopt"}
    assert meta["validation"]["min_guard_height"] is None  # inf is not JSON: written as null
    loaded = Result.load(tmp_path)
    assert loaded.validation["min_guard_height"] == np.inf
    # The saved task solves again to the same motion.
    again = Problem(loaded.definition, model=robot.humanoid(loaded.backend)).solve()
    np.testing.assert_allclose(again.q, result.q, atol=1e-9)


def test_a_result_records_the_installed_versions_importlib_metadata_reads():
    from importlib import metadata

    from ocp.result import versions

    assert versions() == {name: metadata.version(name) for name in ("getup-trajopt", "casadi", "pin", "numpy")}


def _schema_1(result, directory):
    """The files an older getup wrote: no schema, definition, model, grids or versions."""
    result.save(directory)
    meta = json.loads((directory / "result.json").read_text())
    for key in ("schema", "definition", "model", "grids", "versions"):
        meta.pop(key)
    meta["options"]["urdf"] = "/somewhere/else/humanoid.urdf"
    (directory / "result.json").write_text(json.dumps(meta))


@pytest.mark.solve
def test_a_result_of_the_older_schema_loads_and_redraws(result, tmp_path):
    from viz.animation import _urdf_text

    _schema_1(result, tmp_path)
    old = Result.load(tmp_path)
    assert old.definition is None and old.grids == {}
    np.testing.assert_allclose(old.times("u"), result.times("u"))
    assert _urdf_text(old) == robot.HUMANOID_URDF.read_text()


@pytest.mark.solve
def test_a_result_of_schema_2_loads_under_the_new_names(result, tmp_path):
    """Schema 2 named two arrays after the humanoid: "hinge" is the base reaction now, and
    "foot_margins" the foot term's constraint values."""
    result.save(tmp_path)
    meta = json.loads((tmp_path / "result.json").read_text())
    meta["schema"] = 2
    meta["grids"] = {("hinge" if k == "base_reaction" else k): g for k, g in meta["grids"].items()
                     if not k.startswith("constraint:")} | {"foot_margins": "intervals"}
    (tmp_path / "result.json").write_text(json.dumps(meta))
    with np.load(tmp_path / "result.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["hinge"], arrays["foot_margins"] = arrays.pop("base_reaction"), arrays.pop("constraint:foot")
    np.savez(tmp_path / "result.npz", **arrays)
    old = Result.load(tmp_path)
    np.testing.assert_array_equal(old.base_reaction, result.base_reaction)
    np.testing.assert_array_equal(old.constraints["foot"], result.constraints["foot"])
    assert old.grids["base_reaction"] == "intervals" and "hinge" not in old.grids
    assert old.summary() == result.summary()


@pytest.mark.solve
@pytest.mark.parametrize("damage, message", [
    (lambda m: m.pop("phases"), r"has no field\(s\) \['phases'\]"),
    (lambda m: m.pop("backend"), r"has no field\(s\) \['backend'\]"),
    (lambda m: m.update(colour="red"), r"unknown field\(s\) \['colour'\]"),
    (lambda m: m.update(schema=9), "has result schema 9"),
    (lambda m: m["phases"][0].update(extra=1), "a phase in .* is malformed"),
    (lambda m: m.update(active=[*m["active"], "foo"]),
     r"result\.json: active point 'foo' is not one of the Result's points \(\w+(, \w+)+\)$"),
])
def test_a_damaged_json_names_the_field(result, tmp_path, damage, message):
    result.save(tmp_path)
    meta = json.loads((tmp_path / "result.json").read_text())
    damage(meta)
    (tmp_path / "result.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match=message):
        Result.load(tmp_path)


@pytest.mark.solve
def test_damaged_files_are_named(result, tmp_path):
    result.save(tmp_path)
    (tmp_path / "result.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="holds a JSON list, not an object"):
        Result.load(tmp_path)
    result.save(tmp_path)
    data = (tmp_path / "result.npz").read_bytes()
    (tmp_path / "result.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt Result: cannot read .*result.npz"):
        Result.load(tmp_path)
    result.save(tmp_path)
    arrays = dict(np.load(tmp_path / "result.npz"))
    arrays["u"] = arrays["u"][:, :3]
    np.savez(tmp_path / "result.npz", **arrays)
    with pytest.raises(ValueError, match=r"u has shape \(15, 3\), expected \(15, 5\)"):
        Result.load(tmp_path)
    with pytest.raises(FileNotFoundError, match="is not a folder"):
        Result.load(tmp_path / "nothing")


@pytest.mark.solve
def test_a_point_below_the_ground_without_contact_fails_validation():
    """The double pendulum hangs 0.3 m below its pivot: with a ground at the pivot's height its
    tip, which has no contact, starts 300 mm below the floor and the Result must say so."""
    model = robot.load_urdf(example_robot_urdf("double_pendulum_description", "double_pendulum_simple.urdf"),
                            points=["joint1", "link3"])
    task = Task(name="swing_up", start=(np.pi, 0.0), goal=(0.0, 0.0), contacts=(),
                costs=Weights(u=(1.0, 1.0), qd=0.01, qdd=0.01).terms(), N=20, T=2.0, ground=True,
                q_lower=(-2 * np.pi, -2 * np.pi), q_upper=(2 * np.pi, 2 * np.pi))
    result = Problem(task, model=model).solve(pseudo_static=False)
    assert all(p.success for p in result.phases)
    assert not result.success and not result.validation["ok"]
    assert result.validation["max_inactive_penetration"] == pytest.approx(0.3, abs=1e-6)
    assert "300 mm below the ground" in result.summary()
    assert Problem(task.with_options(ground=False), model=model).solve(pseudo_static=False).success


INTERRUPTED = """
import ocp, robot
from ocp.humanoid import humanoid_task
problem = ocp.Problem(humanoid_task("prone_to_standing"), model=robot.humanoid("pinocchio"),
                      ipopt={"max_iter": 100000, "tol": 1e-14})
problem.nlp(True)
print("solving", flush=True)
try:
    problem.solve()
except KeyboardInterrupt as err:
    print("interrupted:", err, flush=True)
    raise SystemExit(130)
print("not interrupted")
"""


@pytest.mark.solve
def test_ctrl_c_stops_ipopt_and_is_raised_again():
    proc = subprocess.Popen([sys.executable, "-c", INTERRUPTED], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "solving"
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, (out, err)
    assert "interrupted: the solver was interrupted" in out
