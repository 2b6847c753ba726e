"""The smooth contact model of Section 3.4."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from robot.contact import contact_forces, normal_force, tangential_force
from robot.contact import ContactModel

P = ContactModel()


def slope(y: float) -> float:
    ys = ca.SX.sym("y")
    return float(ca.Function("d", [ys], [ca.jacobian(normal_force(ys, P), ys)])(y))


def test_normal_force_values():
    assert float(normal_force(0.0, P)) == pytest.approx(P.F0, rel=1e-12)
    assert float(normal_force(0.5, P)) < 1e-10
    # Deep in the ground it is the linear spring of stiffness kappa.
    assert slope(-0.2) == pytest.approx(-P.kappa, rel=1e-6)
    assert float(normal_force(-0.1, P)) == pytest.approx(P.kappa * 0.1, rel=1e-4)


def test_normal_force_gradients_quoted_in_section_522():
    """The thesis: dF_n/dy ~ -1e-3 N/m at 20 cm and ~ -1e-14 N/m at 50 cm."""
    assert -1e-2 < slope(0.2) < -1e-4
    assert -1e-13 < slope(0.5) < -1e-15


def test_friction_reaches_76_percent_at_reference_speed():
    fn = 300.0
    assert float(tangential_force(P.xdot_ref, fn, P)) == pytest.approx(-math.tanh(1.0) * P.mu * fn)
    assert math.tanh(1.0) == pytest.approx(0.76, abs=0.005)
    assert float(tangential_force(-10.0, fn, P)) == pytest.approx(P.mu * fn, rel=1e-9)


def test_contact_forces_stack_tangential_then_normal():
    f = np.array(contact_forces(0.0, 0.05, P)).ravel()
    np.testing.assert_allclose(f, [-math.tanh(1.0) * P.F0, P.F0])
