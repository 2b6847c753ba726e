"""The central test: both backends agree with each other and with numeric Pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robot
from robot.model import INTERFACE
from robot.pinocchio_backend import numeric_model
from robot.report import backend_differences, evaluate, random_states

STATES = 60
TOL = 1e-9


@pytest.fixture(scope="module")
def states(models):
    return random_states(models["closed_form"], STATES, np.random.default_rng(7))


@pytest.mark.parametrize("backend", [b for b in robot.BACKENDS if b != "pinocchio"])
@pytest.mark.parametrize("name", [*INTERFACE, *(f"point_jacobian_{k}" for k in range(6))])
def test_backends_agree(models, states, name, backend):
    ours, pn = (models[b].functions()[name] for b in (backend, "pinocchio"))
    diff = np.max(np.abs(evaluate(ours, states) - evaluate(pn, states)))
    assert diff < TOL, f"{name}: {backend} and pinocchio differ by {diff:.3e}"


def test_report_helper_covers_every_function(models, states):
    diffs = backend_differences(models["closed_form"], models["pinocchio"], states)
    assert set(diffs) == set(models["closed_form"].functions())
    assert max(diffs.values()) < TOL


class NumericPinocchio:
    """Numeric Pinocchio on the shipped URDF, the third reference."""

    def __init__(self, model: robot.Model):
        self.model = numeric_model(model.urdf_path.read_text(), (0.0, -9.81, 0.0))
        self.data = self.model.createData()
        self.frames = [self.model.getFrameId(name) for name in model.point_names]


@pytest.fixture(scope="module")
def numeric(models):
    return NumericPinocchio(models["closed_form"])


def test_numeric_pinocchio_dynamics(model, numeric, states):
    m, d = numeric.model, numeric.data
    for q, v, a, tau in zip(states["q"][:20], states["v"], states["a"], states["tau"]):
        np.testing.assert_allclose(np.array(model.inverse_dynamics(q, v, a)).ravel(), pin.rnea(m, d, q, v, a), atol=TOL)
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(np.array(model.mass_matrix(q)), M, atol=TOL)
        np.testing.assert_allclose(np.array(model.forward_dynamics(q, v, tau)).ravel(), pin.aba(m, d, q, v, tau), atol=TOL)
        np.testing.assert_allclose(np.array(model.bias(q, v)).ravel(), pin.nonLinearEffects(m, d, q, v), atol=TOL)
        np.testing.assert_allclose(np.array(model.gravity(q)).ravel(), pin.computeGeneralizedGravity(m, d, q), atol=TOL)
        np.testing.assert_allclose(np.array(model.coriolis_matrix(q, v)), pin.computeCoriolisMatrix(m, d, q, v), atol=TOL)


def test_numeric_pinocchio_kinematics(model, numeric, states):
    m, d = numeric.model, numeric.data
    for q, v, a in zip(states["q"][:20], states["v"], states["a"]):
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        pin.computeJointJacobians(m, d, q)
        points = np.array(model.points(q))
        velocities = np.array(model.point_velocities(q, v))
        for k, fid in enumerate(numeric.frames):
            np.testing.assert_allclose(points[:, k], d.oMf[fid].translation[:2], atol=TOL)
            J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[:2]
            np.testing.assert_allclose(np.array(model.point_jacobian(q, k)), J, atol=TOL)
            vel = pin.getFrameVelocity(m, d, fid, pin.LOCAL_WORLD_ALIGNED).linear[:2]
            np.testing.assert_allclose(velocities[:, k], vel, atol=TOL)
        np.testing.assert_allclose(np.array(model.com(q)).ravel(), pin.centerOfMass(m, d, q)[:2], atol=TOL)
        pin.centerOfMass(m, d, q, v, a)
        np.testing.assert_allclose(np.array(model.com_acceleration(q, v, a)).ravel(), d.acom[0][:2], atol=TOL)


def test_closed_form_transforms_match_points(models, states):
    cf = models["closed_form"]
    for q in states["q"][:10]:
        transforms = cf.extras["transforms"](q)
        points = np.array(cf.points(q))
        for i, T in enumerate(transforms, start=1):
            T = np.array(T)
            np.testing.assert_allclose(T[:2, 2], points[:, i], atol=1e-12)
            angle = np.sum(q[:i])
            np.testing.assert_allclose(T[:2, :2], [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]], atol=1e-12)


def test_point_jacobians_match_finite_differences(model, states):
    eps = 1e-6
    for q in states["q"][:5]:
        for k in range(model.n_points):
            J = np.array(model.point_jacobian(q, k))
            fd = np.column_stack([
                (np.array(model.points(q + eps * e))[:, k] - np.array(model.points(q - eps * e))[:, k]) / (2 * eps)
                for e in np.eye(model.nq)
            ])
            np.testing.assert_allclose(J, fd, atol=1e-7)


def test_point_jacobian_by_name(model):
    q = np.linspace(0.3, 1.5, 5)
    np.testing.assert_array_equal(np.array(model.point_jacobian(q, "hand")), np.array(model.point_jacobian(q, 5)))
    with pytest.raises(ValueError, match="no point 'toe'"):
        model.point_jacobian(q, "toe")
