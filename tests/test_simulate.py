"""The simulator: pushes, link centres of mass, the foot check, Results of simulated runs."""

from __future__ import annotations

import numpy as np
import pytest

from ocp.humanoid import humanoid_task
from ocp.result import Result
from ocp.fidelity.simulate import Push, Simulation, link_com, parse_push, run, to_result


@pytest.fixture(scope="module")
def standing():
    """The standing task's goal, and a task that starts and ends there."""
    task = humanoid_task("supine_to_standing")
    return task.with_options(name="stand", start=task.goal, N=10, T=0.2)


def test_push_text_is_parsed_and_bad_pushes_are_named():
    push = parse_push("trunk, -80, 5, 2.5, 0.2")
    assert push == Push("trunk", (-80.0, 5.0), 2.5, 0.2) and push.end == pytest.approx(2.7)
    assert np.array_equal(push.at(2.6), [-80.0, 5.0]) and not push.at(2.7).any() and not push.at(2.4).any()
    with pytest.raises(ValueError, match="LINK,FX,FY,T0,DT"):
        parse_push("trunk,-80,0,2.5")
    with pytest.raises(ValueError, match="FY must be a number, got 'x'"):
        parse_push("trunk,-80,x,2.5,0.2")
    with pytest.raises(ValueError, match="duration must be positive"):
        parse_push("trunk,-80,0,2.5,-0.1")
    with pytest.raises(ValueError, match="start must be >= 0"):
        parse_push("trunk,-80,0,-1,0.1")


def test_an_unknown_link_is_named(models, standing):
    with pytest.raises(ValueError, match="unknown link 'head'.*shank, thigh, trunk, upper_arm, forearm"):
        Simulation(models["pinocchio"], standing, push=Push("head", (1.0, 0.0), 0.0, 0.1))


@pytest.mark.parametrize("backend", ["closed_form", "pinocchio"])
def test_link_centres_of_mass_make_the_models_centre_of_mass(models, backend, rng):
    model = models[backend]
    masses = np.array(model.params.m)
    for q in rng.uniform(-np.pi, np.pi, (5, model.nq)):
        coms = np.array([np.array(link_com(model, k)(q)).ravel() for k in range(model.nq)])
        np.testing.assert_allclose(masses @ coms / masses.sum(), np.array(model.com(q)).ravel(), atol=1e-12)


def _hold(model, task):
    """Torques that hold the start posture at rest against gravity (no contact is loaded)."""
    u = np.array(model.gravity(task.start)).ravel()
    return lambda t, q, v: u


def test_standing_held_passes_and_a_hard_push_slides_the_feet_while_it_acts(models, standing, tmp_path):
    model = models["pinocchio"]
    x0 = np.concatenate([standing.start, np.zeros(model.nq)])
    calm = run(Simulation(model, standing), x0, _hold(model, standing), 0.05, 0.2)
    assert calm["failure"] is None and calm["t"][-1] == pytest.approx(0.2)
    assert np.abs(calm["x"][:, :model.nq] - standing.start).max() < 1e-3  # it barely moves in 0.2 s
    assert calm["g"].min() > -1.0  # every foot margin held at every step

    # Held torques keep the centre of pressure (an ankle hinge: it moves only with u_1 and F_n),
    # but a hard push backwards needs more friction than the feet have.
    push = Push("trunk", (1500.0, 0.0), 0.07, 0.1)
    pushed = Simulation(model, standing, push=push)
    trace = run(pushed, x0, _hold(model, standing), 0.05, 0.2)
    assert trace["failure"] is not None and "friction, forwards violated" in trace["failure"]["what"]
    assert push.start <= trace["failure"]["time"] < push.end
    assert push.start in trace["t"].tolist()  # the integration stops and restarts where the push begins
    result = to_result(pushed, trace)
    assert not result.success and "friction, forwards violated" in result.failure
    result.save(tmp_path / "pushed")
    loaded = Result.load(tmp_path / "pushed")
    assert loaded.validation["simulation"]["failure"] == trace["failure"]
    assert loaded.validation["simulation"]["push"]["link"] == "trunk"
    np.testing.assert_array_equal(loaded.q, result.q)


def test_a_push_changes_the_motion_by_its_impulse(models, standing):
    """Over a short push the generalised momentum M v changes by J_c^T F dt (gravity is held)."""
    from ocp.fidelity.simulate import link_com_jacobian

    model = models["pinocchio"]
    x0 = np.concatenate([standing.start, np.zeros(model.nq)])
    F, dt = np.array([0.0, -40.0]), 0.004  # downwards: the feet stay loaded
    push = Push("upper_arm", tuple(F), 0.0, dt)
    trace = run(Simulation(model, standing, push=push, sample=dt), x0, _hold(model, standing), dt, dt)
    v = trace["x"][-1, model.nq:]
    M = np.array(model.mass_matrix(standing.start))
    expected = np.array(link_com_jacobian(model, 3)(standing.start)).T @ F * dt
    np.testing.assert_allclose(M @ v, expected, rtol=0.02, atol=1e-4)
