"""ocp.fidelity: the model re-integrated over each interval of a plan, and open loop.

A motion the dynamics produce exactly (the double pendulum's own torques integrated by an
independent fine RK4) must come back with tiny errors; the midpoint rule's plans must not, with
errors that fall with the rule's order; a humanoid interval with stiff contact must agree with
an RK4 written out here from the mass matrix, the bias and the contact law; a node moved by
0.1 rad must show up where it was moved; and the report must be storable as strict JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import fidelity
from ocp.humanoid import Weights, humanoid_task
from ocp.problem import Problem
from ocp.storage import dumps_json
from ocp.tasks import Task
from robot.contact import ContactModel
from robot.urdf import example_robot_urdf

pytestmark = pytest.mark.solve


@pytest.fixture(scope="module")
def pendulum():
    return robot.load_urdf(example_robot_urdf("double_pendulum_description", "double_pendulum_simple.urdf"),
                           points=["joint1", "link3"])


def swing_up(model, N: int):
    task = Task(name="swing_up", start=(np.pi, 0.0), goal=(0.0, 0.0), contacts=(),
                costs=Weights(u=(1.0, 1.0), qd=0.01, qdd=0.01).terms(), N=N, T=2.0, ground=False,
                q_lower=(-2 * np.pi, -2 * np.pi), q_upper=(2 * np.pi, 2 * np.pi))
    result = Problem(task, model=model).solve(pseudo_static=False)
    assert result.success, result.summary()
    return result


@pytest.fixture(scope="module")
def swings(pendulum):
    return {N: swing_up(pendulum, N) for N in (20, 30, 40)}


def rk4(step_rhs, nx: int, nu: int, substeps: int) -> ca.Function:
    """(x0, u, dt) -> x after ``substeps`` classical RK4 steps of x' = step_rhs(x, u)."""
    x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("h")
    k1 = step_rhs(x, u)
    k2 = step_rhs(x + h / 2 * k1, u)
    k3 = step_rhs(x + h / 2 * k2, u)
    k4 = step_rhs(x + h * k3, u)
    step = ca.Function("rk4", [x, u, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    many = step.mapaccum("rk4_n", substeps)
    dt = ca.SX.sym("dt")
    return ca.Function("rk4_interval", [x, u, dt], [many(x, ca.repmat(u, 1, substeps), dt / substeps)[:, -1]])


@pytest.fixture(scope="module")
def exact_swing(pendulum, swings):
    """The N = 30 swing-up with q, v replaced by its own torques integrated from its start."""
    result, model = swings[30], pendulum
    nq = model.nq
    step = rk4(lambda x, u: ca.vertcat(x[nq:], model.forward_dynamics(x[:nq], x[nq:], u)), 2 * nq, nq, 200)
    x = np.concatenate([result.q[0], result.v[0]])
    states = [x]
    for i in range(len(result.t) - 1):
        x = np.array(step(x, result.u[i], result.t[i + 1] - result.t[i])).ravel()
        states.append(x)
    states = np.array(states)
    return dataclasses.replace(result, q=states[:, :nq], v=states[:, nq:])


@pytest.fixture(scope="module")
def humanoid20():
    result = Problem(humanoid_task("standing_to_supine").with_options(N=20), model=robot.humanoid("pinocchio")).solve()
    assert result.success, result.summary()
    return result


def test_a_motion_the_dynamics_produce_comes_back_exact(pendulum, swings, exact_swing):
    report = fidelity.check(exact_swing, model=pendulum)
    assert report["failures"] == [] and report["open_loop_failure"] is None
    # CVODES's own error at rtol = 1e-8 (velocities reach 32 rad/s): 3e-7 rad, 1e-5 rad/s
    assert report["max_angle_error"] < 2e-6 and report["max_velocity_error"] < 1e-4
    assert report["p90_angle_error"] <= report["max_angle_error"]
    assert report["open_loop_final_angle_error"] < 1e-5 and report["drift_time"] is None
    np.testing.assert_allclose(report["open_loop_q"], exact_swing.q, atol=1e-5)
    tight = fidelity.check(exact_swing, model=pendulum, rtol=1e-11, atol=1e-12)
    assert tight["max_angle_error"] < 1e-8 and tight["max_velocity_error"] < 1e-6
    # The plan it was made from is not a motion of the model: the small numbers above mean something.
    planned = fidelity.check(swings[30], model=pendulum)
    assert planned["max_angle_error"] > 1e-3 and planned["drift_time"] is not None


def test_interval_errors_fall_with_the_midpoint_rules_order(pendulum, swings):
    """The rule's local error is O(dt^3): halving dt divides each interval's error by about 8."""
    coarse, fine = (fidelity.check(swings[N], model=pendulum)["max_angle_error"] for N in (20, 40))
    assert 5.0 < coarse / fine < 16.0, (coarse, fine)


def test_humanoid_with_contacts_is_far_from_its_dynamics(pendulum, swings, humanoid20):
    report = fidelity.check(humanoid20)
    errors = np.array(report["angle_errors"])
    assert errors.shape == (20,) and np.all(np.isfinite(errors)) and np.all(np.isfinite(report["velocity_errors"]))
    assert report["failures"] == []
    assert report["settings"]["force_points"] == ["hip", "hand"]
    assert report["max_angle_error"] > 0.01  # tens of mrad and more (dt = 0.25 s against a ~0.1 s contact period)
    assert report["max_angle_error"] > 10 * fidelity.check(swings[20], model=pendulum)["max_angle_error"]
    w = report["worst_interval"]
    assert w["angle_error"] == report["max_angle_error"] == errors.max()
    assert w["time"] == pytest.approx(humanoid20.t[w["index"]])


def test_a_contact_interval_agrees_with_an_rk4_written_out_here(humanoid20):
    """M a = tau + sum_k J_k^T f_k - h with the smooth contact law of Section 3.4, by RK4."""
    model, result = robot.humanoid("pinocchio"), humanoid20
    c, nq = result.definition.contact, model.nq
    hand, hip = model.point_index("hand"), model.point_index("hip")
    i = int(np.argmax(result.forces[:, hand, 1]))  # the interval the hand pushes hardest
    assert result.forces[i, hand, 1] > 50.0

    def rhs(x, u):
        q, v = x[:nq], x[nq:]
        p, pdot = model.points(q), model.point_velocities(q, v)
        tau = u
        for k in (hand, hip):
            fn = c.F0 / math.log(2) * ca.log(1 + 2 ** (-c.kappa * p[1, k] / c.F0))
            ft = -c.mu * fn * ca.tanh(pdot[0, k] / c.xdot_ref)
            tau = tau + model.point_jacobian(q, k).T @ ca.vertcat(ft, fn)
        return ca.vertcat(v, ca.solve(model.mass_matrix(q), tau - model.bias(q, v)))

    step = rk4(rhs, 2 * nq, nq, 4000)
    end = np.array(step(np.concatenate([result.q[i], result.v[i]]), result.u[i], result.t[i + 1] - result.t[i])).ravel()
    report = fidelity.check(result)
    assert report["angle_errors"][i] == pytest.approx(np.abs(end[:nq] - result.q[i + 1]).max(), rel=1e-6, abs=1e-7)
    assert report["velocity_errors"][i] == pytest.approx(np.abs(end[nq:] - result.v[i + 1]).max(), rel=1e-6, abs=1e-6)


def test_a_node_moved_by_a_tenth_of_a_radian_is_the_worst_interval(pendulum, exact_swing):
    k = 12
    q = exact_swing.q.copy()
    q[k, 1] += 0.1
    report = fidelity.check(dataclasses.replace(exact_swing, q=q), model=pendulum)
    errors = np.array(report["angle_errors"])
    assert errors[k - 1] == pytest.approx(0.1, abs=1e-6)  # lands where the node was, 0.1 rad from it
    assert report["velocity_errors"][k - 1] < 1e-5
    assert report["worst_interval"]["index"] in (k - 1, k)  # the one into it or the one out of it
    assert 0.05 < report["max_angle_error"] < 0.3
    assert np.all(np.delete(errors, [k - 1, k]) < 2e-6)


def _finite_or_none(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_or_none(v) for v in obj]
    return obj


def _plain(obj) -> bool:
    if isinstance(obj, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in obj.items())
    if isinstance(obj, list):
        return all(_plain(v) for v in obj)
    return obj is None or type(obj) in (float, int, str, bool)


def test_failed_intervals_are_reported_and_the_report_is_json(humanoid20):
    full = fidelity.check(humanoid20)
    report = fidelity.check(humanoid20, max_num_steps=100)  # too few steps for the contact intervals
    failed = [f["interval"] for f in report["failures"]]
    assert failed and len(failed) < 20
    assert all("TOO_MUCH_WORK" in f["reason"] for f in report["failures"])
    errors = np.array(report["angle_errors"])
    assert np.all(np.isinf(errors[failed])) and report["max_angle_error"] == math.inf
    ok = np.setdiff1d(np.arange(20), failed)
    np.testing.assert_allclose(errors[ok], np.array(full["angle_errors"])[ok], rtol=1e-12)
    assert report["open_loop_failure"] is not None and report["open_loop_final_angle_error"] == math.inf
    assert report["drift_time"] is not None  # a failed open loop has left the plan
    for r in (full, report):
        assert _plain(r), r
        text = json.dumps(_finite_or_none(r), allow_nan=False)
        back = json.loads(text)
        assert set(back) == set(r) and len(back["angle_errors"]) == 20
        assert json.loads(dumps_json(r)) == back  # as result.json would store it
    assert json.loads(dumps_json(report))["max_angle_error"] is None


def test_another_robot_needs_its_model_and_integrators_are_built_once(pendulum, exact_swing):
    with pytest.raises(ValueError, match="model="):
        fidelity.check(exact_swing)
    fidelity.check(exact_swing, model=pendulum)
    sim = fidelity.simulator(pendulum, ())  # the one the check built
    assert (sim.integrator.name(), 30) in sim.maps  # its map over the 30 intervals, kept
    fidelity.check(exact_swing, model=pendulum)
    assert fidelity.simulator(pendulum, ()) is sim
    quick = fidelity.check(exact_swing, model=pendulum, open_loop=False)
    assert quick["angle_errors"] == fidelity.check(exact_swing, model=pendulum)["angle_errors"]
    assert quick["open_loop_q"] is None and quick["drift_time"] is None and quick["open_loop_final_angle_error"] is None


def test_the_compiled_ode_integrates_as_casadis_virtual_machine(pendulum, swings):
    result = swings[20]
    x0 = np.concatenate([result.q[3], result.v[3]])
    contact = list(ContactModel().values().values())
    p = np.concatenate([result.u[3], result.u[4], contact, [result.t[4] - result.t[3]]])
    compiled, vm = (fidelity.simulator(pendulum, (), compiled=c) for c in (True, False))
    assert "External" in str(compiled.integrator.oracle()) and "External" not in str(vm.integrator.oracle())
    end = compiled.run(x0, p)
    np.testing.assert_allclose(end, vm.run(x0, p), rtol=1e-10, atol=1e-12)
    assert np.abs(end - x0).max() > 1e-3  # the interval moved: the agreement is about something


def test_the_open_loop_stops_once_it_is_lost(pendulum, swings):
    plan = swings[30]  # a midpoint plan: the open loop leaves it
    whole = fidelity.check(plan, model=pendulum, lost_threshold=math.inf)
    assert whole["lost_time"] is None and np.isfinite(whole["open_loop_final_angle_error"])
    deviation = np.abs(np.array(whole["open_loop_q"]) - plan.q).max(axis=1)
    threshold = 0.5 * deviation.max()
    assert threshold > whole["settings"]["drift_threshold"]
    stopped = fidelity.check(plan, model=pendulum, lost_threshold=threshold)
    k = int(np.argmax(deviation > threshold))  # the first node that far off
    assert stopped["lost_time"] == pytest.approx(plan.t[k])
    q = stopped["open_loop_q"]
    np.testing.assert_allclose(q[:k + 1], np.array(whole["open_loop_q"])[:k + 1], rtol=0, atol=1e-12)
    assert all(x is None for row in q[k + 1:] for x in row) and stopped["open_loop_final_angle_error"] is None
    assert stopped["open_loop_max_angle_error"] == pytest.approx(deviation[k])
    assert json.loads(dumps_json(stopped)) == json.loads(json.dumps(stopped))  # stored as it is
    assert stopped["drift_time"] == whole["drift_time"] and "stopped there" in fidelity.summary(stopped)
    for bad in (0.0, -1.0, math.nan, True):
        with pytest.raises(ValueError, match="lost_threshold"):
            fidelity.check(plan, model=pendulum, lost_threshold=bad)
    with pytest.raises(ValueError, match="below drift_threshold"):
        fidelity.check(plan, model=pendulum, lost_threshold=0.05)


def test_figure_shows_the_task_and_the_largest_error(pendulum, exact_swing, humanoid20):
    import matplotlib.pyplot as plt

    from viz import figures

    report = fidelity.check(humanoid20)
    fig = figures.fidelity(humanoid20, report)
    title = fig.axes[0].get_title()
    assert "standing_to_supine" in title and f"{1000 * report['max_angle_error']:.3g} mrad" in title
    assert fig.axes[0].get_yscale() == "log" and fig.axes[1].get_yscale() == "log"
    plt.close(fig)
    fig = figures.fidelity(exact_swing, model=pendulum)  # computes its report
    assert "swing_up" in fig.axes[0].get_title()
    plt.close(fig)
