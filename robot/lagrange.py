"""A naive Euler-Lagrange backend: energies written down, everything else by symbolic differentiation.

This is how a computer-algebra derivation proceeds (the thesis's first attempt, Section 3.1):
write the CoM positions, differentiate them for the velocities, form the kinetic and potential
energies, and differentiate the Lagrangian for the equations of motion. It exists to compare
graph sizes with the closed forms and with Pinocchio; it satisfies the same interface.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot.closed_form import ClosedForm
from robot.model import Model
from robot.params import HumanoidParams
from robot.urdf import HUMANOID_URDF


def build(params: HumanoidParams | None = None) -> Model:
    p = params or HumanoidParams()
    geometry = ClosedForm(p)  # positions only: every derivative below is taken by casadi
    q, v, a = geometry.q, geometry.v, geometry.a
    tau = ca.SX.sym("tau", p.n)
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
    # C with C v = h - G, from the Christoffel symbols of the derived M.
    n = p.n
    dM = [ca.jacobian(M[:, k], q) for k in range(n)]
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sum(0.5 * (dM[j][i, k] + dM[k][i, j] - dM[k][j, i]) * v[k] for k in range(n))

    points = ca.horzcat(*[geometry.position(i) for i in range(p.n + 1)])
    jacobians = [ca.jacobian(points[:, k], q) for k in range(p.n + 1)]
    c_total = sum(p.m[k] * com[k] for k in range(p.n)) / p.total_mass
    c_dot = ca.jtimes(c_total, q, v)
    c_ddot = ca.jtimes(c_dot, q, v) + ca.jtimes(c_dot, v, a)

    def fn(name, inputs, outputs, names_in, names_out):
        return ca.Function(name, inputs, outputs, names_in, names_out)

    return Model(
        name="humanoid",
        backend="lagrange",
        nq=n,
        point_names=p.point_names,
        q_lower=np.array(p.q_lower),
        q_upper=np.array(p.q_upper),
        total_mass=p.total_mass,
        gravity_vector=p.gravity,
        mass_matrix=fn("mass_matrix", [q], [M], ["q"], ["M"]),
        bias=fn("bias", [q, v], [h], ["q", "v"], ["h"]),
        gravity=fn("gravity", [q], [G], ["q"], ["g"]),
        coriolis_matrix=fn("coriolis_matrix", [q, v], [C], ["q", "v"], ["C"]),
        inverse_dynamics=fn("inverse_dynamics", [q, v, a], [M @ a + h], ["q", "v", "a"], ["tau"]),
        forward_dynamics=fn("forward_dynamics", [q, v, tau], [ca.solve(M, tau - h)], ["q", "v", "tau"], ["a"]),
        points=fn("points", [q], [points], ["q"], ["p"]),
        point_velocities=fn("point_velocities", [q, v], [ca.horzcat(*[J @ v for J in jacobians])], ["q", "v"], ["pdot"]),
        com=fn("com", [q], [c_total], ["q"], ["c"]),
        com_acceleration=fn("com_acceleration", [q, v, a], [c_ddot], ["q", "v", "a"], ["c_ddot"]),
        point_jacobians=tuple(fn(f"point_jacobian_{k}", [q], [J], ["q"], ["J"]) for k, J in enumerate(jacobians)),
        params=p,
        urdf_path=HUMANOID_URDF if p == HumanoidParams() else None,
    )
