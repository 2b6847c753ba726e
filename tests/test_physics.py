"""Physical properties of both backends: M positive definite, Mdot - 2C skew, energy, weight."""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot.report import random_states


def test_mass_matrix_symmetric_positive_definite(model, rng):
    for q in random_states(model, 50, rng)["q"]:
        M = np.array(model.mass_matrix(q))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 1e-6


def test_mdot_minus_2c_is_skew_symmetric(model, rng):
    q, v = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nq)
    M = model.mass_matrix(q)
    Mdot = ca.reshape(ca.jacobian(ca.vec(M), q) @ v, model.nq, model.nq)
    N = ca.Function("N", [q, v], [Mdot - 2 * model.coriolis_matrix(q, v)])
    states = random_states(model, 50, rng)
    for qi, vi in zip(states["q"], states["v"]):
        Ni = np.array(N(qi, vi))
        assert np.max(np.abs(Ni + Ni.T)) < 1e-9
        assert np.max(np.abs(Ni)) > 1e-3  # the check is not vacuous


def test_coriolis_matrix_gives_bias(model, rng):
    states = random_states(model, 20, rng)
    for q, v in zip(states["q"], states["v"]):
        h = np.array(model.coriolis_matrix(q, v) @ v + model.gravity(q)).ravel()
        np.testing.assert_allclose(np.array(model.bias(q, v)).ravel(), h, atol=1e-9)


def test_energy_conserved_without_torques(model):
    """RK4 (0.25 ms steps) on the unforced, unactuated chain for 1 s: energy drifts < 1e-5 J."""
    n = model.nq
    x = ca.SX.sym("x", 2 * n)
    dt = 2.5e-4

    def f(state):
        return ca.vertcat(state[n:], model.forward_dynamics(state[:n], state[n:], ca.DM.zeros(n)))

    k1 = f(x)
    k2 = f(x + dt / 2 * k1)
    k3 = f(x + dt / 2 * k2)
    k4 = f(x + dt * k3)
    step = ca.Function("rk4", [x], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    trajectory = np.array(step.mapaccum(4000)(np.r_[1.2, 5.5, 0.6, 2.0, 5.0, np.zeros(n)]))

    q, v = ca.SX.sym("q", n), ca.SX.sym("v", n)
    g = np.linalg.norm(model.gravity_vector)
    energy = ca.Function("E", [q, v], [0.5 * v.T @ model.mass_matrix(q) @ v + model.total_mass * g * model.com(q)[1]])
    E = np.array(energy.map(trajectory.shape[1])(trajectory[:n], trajectory[n:])).ravel()
    assert np.max(np.abs(trajectory[n:])) > 1.0  # it really moved
    assert np.max(np.abs(E - E[0])) < 1e-5  # of about 540 J


def test_total_weight_is_697_newtons(model):
    g = np.linalg.norm(model.gravity_vector)
    assert round(model.total_mass * g) == 697
    assert round(model.params.weight) == 697
    # Held still in any posture, the hinge carries the weight: the generalized gravity of the
    # ankle is the moment of the weight about it.
    q = np.array([1.2, 5.5, 0.6, 2.0, 5.0])
    com_x = float(model.com(q)[0])
    assert np.isclose(float(model.gravity(q)[0]), model.total_mass * g * com_x)
