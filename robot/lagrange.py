"""A naive Euler-Lagrange backend: energies written down, everything else by symbolic differentiation.

This is how a computer-algebra derivation proceeds (the thesis's first attempt, Section 3.1):
write the CoM positions, differentiate them for the velocities, form the kinetic and potential
energies, and differentiate the Lagrangian for the equations of motion. It exists to compare
graph sizes with the closed forms and with Pinocchio; it satisfies the same interface.
"""

from __future__ import annotations

import casadi as ca

from robot.closed_form import ClosedForm
from robot.model import Model
from robot.params import HumanoidParams
from robot.symbolic import humanoid_model


def build(params: HumanoidParams | None = None) -> Model:
    p = params or HumanoidParams()
    geometry = ClosedForm(p)  # positions only: every derivative below is taken by casadi
    q, v, a = geometry.q, geometry.v, geometry.a
    g = p.g

    com = [geometry.position(i, com=True) for i in range(1, p.n + 1)]
    kinetic = 0
    potential = 0
    for k, c in enumerate(com):
        velocity = ca.jtimes(c, q, v)
        omega = ca.sum1(v[: k + 1])
        kinetic += 0.5 * p.m[k] * ca.dot(velocity, velocity) + 0.5 * p.i[k] * omega**2
        potential += p.m[k] * g * c[1]
    lagrangian = kinetic - potential
    dL_dv = ca.gradient(lagrangian, v)
    M = ca.jacobian(dL_dv, v)
    h = ca.jacobian(dL_dv, q) @ v - ca.gradient(lagrangian, q)  # d/dt dL/dv - dL/dq at a = 0
    G = ca.gradient(potential, q)
    C = geometry.coriolis_matrix(M)  # Christoffel symbols of the derived M: C v = h - G

    points = ca.horzcat(*[geometry.position(i) for i in range(p.n + 1)])
    jacobians = [ca.jacobian(points[:, k], q) for k in range(p.n + 1)]
    c_total = sum(p.m[k] * com[k] for k in range(p.n)) / p.total_mass
    c_dot = ca.jtimes(c_total, q, v)
    c_ddot = ca.jtimes(c_dot, q, v) + ca.jtimes(c_dot, v, a)
    return humanoid_model("lagrange", p, q, v, a, M, h, G, C, points, jacobians, c_total, c_ddot)
