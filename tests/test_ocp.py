"""The collocation builder and solver: convergence, agreement between formulations, results."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ocp.humanoid import TASK_NAMES, Weights, humanoid_task
from ocp.inputs import Guess
from ocp.problem import Problem
from ocp.result import Result
from ocp import solve

SMALL_N = 30
pytestmark = pytest.mark.solve  # nearly every test here runs Ipopt
# The prone tasks have several local optima that rounding alone can switch between; this one has one.
REFERENCE = "supine_to_standing"


@pytest.fixture(scope="module")
def tasks():
    return {name: humanoid_task(name) for name in TASK_NAMES}


@pytest.mark.parametrize("name", TASK_NAMES)
def test_each_task_converges_at_small_n(models, tasks, name):
    result = solve(tasks[name], model=models["pinocchio"], N=SMALL_N)
    assert result.success, result.summary()
    v = result.validation
    assert v["max_defect"] < 1e-6 and v["min_foot_margin"] > -1e-6 and v["bounds_ok"]
    np.testing.assert_allclose(result.q[0], tasks[name].start, atol=1e-7)
    np.testing.assert_allclose(result.q[-1], tasks[name].goal, atol=1e-7)
    np.testing.assert_allclose(result.v[[0, -1]], 0.0, atol=1e-7)
    # The hands carry load at some point of every task.
    assert result.forces[:, result.point_names.index("hand"), 1].max() > 50.0


@pytest.fixture(scope="module")
def reference(models, tasks):
    return solve(tasks[REFERENCE], model=models["pinocchio"], N=SMALL_N, pseudo_static=False)


def same_optimum(a: Result, b: Result):
    assert a.success and b.success
    total_a, total_b = sum(a.costs.values()), sum(b.costs.values())
    assert total_a == pytest.approx(total_b, rel=1e-5)
    np.testing.assert_allclose(a.q, b.q, atol=1e-4)
    np.testing.assert_allclose(a.u, b.u, atol=1e-2)


def test_embedded_and_augmented_share_their_optimum(models, tasks, reference):
    """Both formulations have the same solutions (from a cold start each may find another local
    optimum: the thesis's tasks have several); started at the augmented optimum, the embedded
    formulation stays there."""
    embedded = Problem(tasks[REFERENCE].with_options(N=SMALL_N), model=models["pinocchio"], contacts="embedded")
    same_optimum(reference, embedded.solve(guess=Guess(reference), pseudo_static=False))


def test_backends_reach_the_same_optimum(models, tasks, reference):
    closed = solve(tasks[REFERENCE], model=models["closed_form"], N=SMALL_N, pseudo_static=False)
    same_optimum(reference, closed)


def test_compiled_and_virtual_machine_derivatives_agree(models, tasks, reference):
    vm = solve(tasks[REFERENCE], model=models["pinocchio"], N=SMALL_N, pseudo_static=False, compiled=False)
    same_optimum(reference, vm)
    assert vm.iterations == reference.iterations


def test_cost_terms_add_up_and_weights_matter(reference, models, tasks):
    assert set(reference.costs) == {"L_u", "L_qd", "L_qdd", "L_yH"}
    assert all(v > 0 for v in reference.costs.values())
    heavier = {"L_u": tuple(10 * x for x in tasks[REFERENCE].weights["L_u"])}
    other = solve(tasks[REFERENCE], model=models["pinocchio"], N=SMALL_N, pseudo_static=False, weights=heavier)
    assert other.success
    # Penalising torques more lowers them.
    assert other.costs["L_u"] / 10 < reference.costs["L_u"]


def test_guard_keeps_inactive_points_above_ground(models, tasks):
    result = solve(tasks["supine_to_standing"], model=models["pinocchio"], N=SMALL_N, inactive="guard")
    assert result.success, result.summary()
    assert result.validation["min_guard_height"] > -1e-6
    assert result.validation["max_inactive_penetration"] < 1e-6


def test_variable_counts_are_the_thesis(models, tasks):
    def count(name, contacts, inactive="minimal"):
        problem = Problem(tasks[name], model=models["closed_form"], contacts=contacts, inactive=inactive)
        return problem.layout().n_variables

    for name, n in (("prone_to_standing", 2110), ("supine_to_standing", 1910)):
        assert count(name, "augmented") == n
        assert count(name, "embedded") == 1510
    assert count("supine_to_standing", "augmented", "all") == 2510


def test_save_then_load_gives_the_same_result(reference, tmp_path):
    reference.save(tmp_path)
    loaded = Result.load(tmp_path)
    for name in ("t", "q", "v", "u", "forces", "base_reaction", "points"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(reference, name))
    assert set(loaded.constraints) == {"foot"} and loaded.constraints["foot"].shape == (reference.u.shape[0], 5)
    np.testing.assert_array_equal(loaded.constraints["foot"], reference.constraints["foot"])
    assert loaded.times("constraint:foot").shape == (reference.u.shape[0],)
    assert loaded.costs == reference.costs
    assert loaded.phases == reference.phases
    assert loaded.validation == reference.validation
    assert loaded.success == reference.success and loaded.point_names == reference.point_names


def test_corrupt_or_missing_result(tmp_path):
    with pytest.raises(FileNotFoundError, match="result.json is missing"):
        Result.load(tmp_path)
    (tmp_path / "result.json").write_text("{not json")
    (tmp_path / "result.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="corrupt Result"):
        Result.load(tmp_path)


def test_a_failed_solve_is_reported_as_failed(models, tasks):
    result = solve(tasks["supine_to_standing"], model=models["pinocchio"], N=SMALL_N, ipopt={"max_iter": 3})
    assert not result.success
    assert result.status == "Maximum_Iterations_Exceeded"
    assert len(result.phases) == 1  # the failed pseudo-static stage is not used as a warm start


def test_bad_input_is_named(models, tasks):
    task = tasks["prone_to_standing"]
    with pytest.raises(ValueError, match="unknown task 'cartwheel'"):
        solve("cartwheel")
    with pytest.raises(ValueError, match="Task.N must be at least 1"):
        task.with_options(N=0)
    with pytest.raises(ValueError, match="Task.N must be an integer, got True"):
        task.with_options(N=True)
    with pytest.raises(ValueError, match="Task.T must be a number, got '5'"):
        task.with_options(T="5")
    with pytest.raises(ValueError, match=r"W_u\[1\] must be finite"):
        Weights(u=(0.1, float("nan"), 0.1, 0.1, 0.1), qd=1.0, qdd=1.0)
    with pytest.raises(ValueError, match="Task.contacts names a point twice"):
        task.with_options(contacts=("hand", "hand"))
    with pytest.raises(ValueError, match="Ipopt linear_solver 'ma57' is not available"):
        solve(task, model=models["closed_form"], ipopt={"linear_solver": "ma57"})
    with pytest.raises(ValueError, match=r"start posture is out of bounds: q_3 = 190.000 deg"):
        solve(task.with_options(start=(3.0, 6.0, np.radians(190), 1.0, 5.0)), model=models["closed_form"])
    with pytest.raises(ValueError, match="infeasible bounds: q_1 lower bound"):
        solve(task.with_options(q_lower=(1.0, 0, 0, 0, 0), q_upper=(0.5, 7, 7, 7, 7)), model=models["closed_form"])
    with pytest.raises(ValueError, match="unknown contact mode 'soft'"):
        solve(task, model=models["closed_form"], contacts="soft")
    with pytest.raises(ValueError, match="unknown inactive-contact policy 'some'"):
        solve(task, model=models["closed_form"], inactive="some")


def test_cli_solve_writes_a_result(tmp_path):
    out = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "standing_to_prone", "--N", "15", "--quiet",
                          "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "standing_to_prone" in out.stdout and "success" in out.stdout
    assert Result.load(tmp_path).success


def test_cli_rejects_unknown_task(tmp_path):
    out = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "cartwheel", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "unknown task 'cartwheel'" in out.stderr and "Traceback" not in out.stderr
