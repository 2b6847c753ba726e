"""Smooth ground-contact model of Section 3.4.

Both functions accept floats, numpy arrays or casadi expressions, so the same formula serves the
NLP and the numeric checks.
"""

from __future__ import annotations

import math

import casadi as ca

from robot.params import HumanoidParams


def normal_force(y, params: HumanoidParams):
    """F_n(y) = F0 / log 2 * log(1 + 2^(-kappa y / F0)), N.

    y is the normal gap (m, positive above the ground). F_n(0) = F0, dF_n/dy -> -kappa as
    y -> -inf and F_n -> 0 as y -> +inf.
    """
    p = params
    return p.F0 / math.log(2.0) * ca.log1p(ca.exp(-math.log(2.0) * p.kappa / p.F0 * y))


def tangential_force(xdot, fn, params: HumanoidParams):
    """F_t = -mu F_n tanh(xdot / xdot_ref), N: Coulomb friction smoothed by tanh.

    xdot is the tangential velocity (m/s); at xdot = xdot_ref the force is 76 % of mu F_n.
    """
    return -params.mu * fn * ca.tanh(xdot / params.xdot_ref)


def contact_forces(height, xdot, params: HumanoidParams):
    """Forces [F_t, F_n] on one point at gap ``height`` sliding at ``xdot``, shape (2,)."""
    fn = normal_force(height, params)
    return ca.vertcat(tangential_force(xdot, fn, params), fn)
