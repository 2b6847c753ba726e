"""Direct multiple shooting with ERK4 beyond the contract suite: its sub-steps, its integrator
and the faithfulness of its plans."""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import fidelity
from ocp.humanoid import humanoid_task
from ocp.problem import Problem
from ocp.transcriptions import MultipleShooting, transcription


def test_substeps_settle_from_the_longest_interval():
    task = humanoid_task("supine_to_standing")  # 100 intervals of 50 ms
    assert Problem(task, robot.humanoid(), transcription="multiple_shooting").scheme.substeps == 63  # 50 / 0.8 ms, rounded up
    uneven = task.with_options(N=3, grid=(0.0, 0.1, 0.5, 1.0))  # the longest interval is 2.5 s
    assert MultipleShooting(max_step=0.01).for_task(uneven).substeps == 250
    assert MultipleShooting(substeps=7).for_task(uneven).substeps == 7  # given ones are kept


def test_a_longer_horizon_than_built_for_is_refused():
    task = humanoid_task("standing_to_supine").with_options(N=10)
    settled = MultipleShooting(max_step=0.05).for_task(task)
    settled.check(task)
    with pytest.raises(ValueError, match="T = 6 s gives Runge-Kutta steps of 60 ms, longer than max_step = 50 ms"):
        settled.check(task.with_options(T=6.0))
    MultipleShooting(substeps=1).check(task.with_options(T=6.0))  # the user's own choice is not second-guessed


@pytest.mark.parametrize("options, message", [
    ({"substeps": 0}, "substeps must be a positive integer"),
    ({"substeps": 2.5}, "substeps must be a positive integer"),
    ({"substeps": True}, "substeps must be a positive integer"),
    ({"max_step": float("nan")}, "max_step must be a positive time"),
    ({"max_step": -1e-3}, "max_step must be a positive time"),
    ({"steps": 3}, "transcription 'multiple_shooting': .*steps"),
])
def test_bad_options_are_named(options, message):
    with pytest.raises(ValueError, match=message):
        transcription("multiple_shooting", **options)


def test_the_substeps_are_part_of_the_structure(pendulum):
    model, task = pendulum
    two, three = (Problem(task, model=model, transcription=MultipleShooting(substeps=n), compiled=False)
                  for n in (2, 3))
    assert two._key(False) != three._key(False)
    assert two.nlp(False) is not three.nlp(False)


def _interval(model, task, substeps):
    """(q0, v0, u) -> the interval's end state by the scheme's own continuity constraint."""
    problem = Problem(task, model=model, transcription=MultipleShooting(substeps=substeps), compiled=False)
    nlp = problem.nlp(pseudo_static=False)
    stage = next(s for s in nlp.stages if s.name == "interval")
    p = nlp.form.spec.pack(nlp.form.parameter_values(task, problem.scheme.parameter_values(task)))
    fn = ca.Function("continuity", [stage.z, stage.p, stage.d], [stage.outputs["continuity"]])
    nq = model.nq

    def end(q0, v0, u):
        z = np.concatenate([q0, np.zeros(nq), v0, np.zeros(nq), u, np.zeros(stage.z.numel() - 5 * nq)])
        return -np.array(fn(z, p, [0.0, 1.0])).ravel()  # x1 - F(x0, u) with x1 = 0

    return end


def test_the_interval_is_classical_rk4_on_the_forward_dynamics(pendulum, rng):
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    dt, n = task.T / task.N, 3
    f = lambda x: np.concatenate([x[2:], np.array(model.forward_dynamics(x[:2], x[2:], u)).ravel()])  # noqa: E731
    x, h = np.concatenate([q0, v0]), dt / n
    for _ in range(n):  # written out here, independently of the scheme
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(_interval(model, task, n)(q0, v0, u), x, rtol=1e-12, atol=1e-12)


def test_the_integrator_error_falls_as_the_fourth_power_of_the_step(pendulum, rng):
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    exact = _interval(model, task, 256)(q0, v0, u)
    coarse, fine = (np.abs(_interval(model, task, n)(q0, v0, u) - exact).max() for n in (2, 4))
    assert 10 < coarse / fine < 22  # 2^4 = 16 for a fourth-order method


@pytest.mark.solve
def test_its_plans_are_what_the_dynamics_produce(pendulum):
    """The plan re-integrates (CVODES, ocp.fidelity) within a micro-radian, where the midpoint
    rule's plan on the same grid is off by more than a milliradian. Both swing up with the same
    torque and velocity costs; the shooting's acceleration cost integrates the true |a|^2 along
    each interval, which is never below the midpoint rule's |dv / dt|^2 of the interval's mean
    acceleration (Jensen), and here it is well above it (0.46 against 0.17)."""
    model, task = pendulum
    shooting = Problem(task, model, transcription="multiple_shooting").solve(pseudo_static=False)
    midpoint = Problem(task, model).solve(pseudo_static=False)
    assert shooting.success and midpoint.success
    assert fidelity.check(shooting, model)["max_angle_error"] < 1e-6
    assert fidelity.check(midpoint, model)["max_angle_error"] > 1e-3
    for term in ("L_u", "L_qd"):
        assert shooting.costs[term] == pytest.approx(midpoint.costs[term], rel=0.03)
    assert shooting.costs["L_qdd"] > midpoint.costs["L_qdd"]
    loaded_scheme = shooting.transcription  # rebuilt from the Result's options
    assert loaded_scheme.substeps == Problem(task, model=model, transcription="multiple_shooting").scheme.substeps


def test_substeps_without_multiple_shooting_is_bad_input(tmp_path):
    out = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "standing_to_supine", "--substeps", "8",
                          "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert "--substeps applies to --transcription multiple_shooting" in out.stderr
    assert not (tmp_path / "x").exists()


def test_path_constraints_can_hold_at_every_substep():
    """With ``path_at_substeps`` the foot constraint (5 rows) holds at the start of each of the
    2 inner sub-steps too: 10 more rows per interval, at the integrator's own states."""
    task = humanoid_task("standing_to_supine").with_options(N=4)
    nlps = [Problem(task, robot.humanoid(), transcription=MultipleShooting(substeps=3, path_at_substeps=flag),
                    compiled=False).nlp(False)
            for flag in (False, True)]
    rows = [next(s for s in nlp.stages if s.name == "interval").outputs for nlp in nlps]
    assert "foot@substeps" not in rows[0] and rows[1]["foot@substeps"].numel() == 2 * rows[1]["foot"].numel() == 10
    assert nlps[1].block.ng - nlps[0].block.ng == 4 * 10
