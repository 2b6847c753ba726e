"""A :class:`Model` from casadi SX expressions: what the symbolic humanoid backends share."""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot.links import on_segments
from robot.model import Model
from robot.params import HumanoidParams


def humanoid_model(backend: str, params: HumanoidParams, q, v, a, M, h, G, C, points, jacobians, com, com_acc,
                   extras: dict | None = None) -> Model:
    """A humanoid :class:`Model` from SX expressions in the symbols q, v, a (each (nq,)).

    M, h, G, C are the dynamics; ``points`` is 2 x n_points, ``jacobians`` one 2 x nq matrix per
    point, ``com`` and ``com_acc`` the CoM position and acceleration; link k runs from point k to
    point k + 1, its centre of mass a_k - c_k from its joint. The forward dynamics are a symbolic
    linear solve of M a = tau - h: the thesis's "state space form".
    """
    from robot.urdf import HUMANOID_URDF, humanoid_urdf

    tau = ca.SX.sym("tau", params.n)

    def fn(name, inputs, outputs, names_in, names_out):
        return ca.Function(name, inputs, outputs, names_in, names_out)

    return Model(
        name="humanoid",
        backend=backend,
        nq=params.n,
        point_names=params.point_names,
        q_lower=np.array(params.q_lower),
        q_upper=np.array(params.q_upper),
        total_mass=params.total_mass,
        gravity_vector=params.gravity,
        mass_matrix=fn("mass_matrix", [q], [M], ["q"], ["M"]),
        bias=fn("bias", [q, v], [h], ["q", "v"], ["h"]),
        gravity=fn("gravity", [q], [G], ["q"], ["g"]),
        coriolis_matrix=fn("coriolis_matrix", [q, v], [C], ["q", "v"], ["C"]),
        inverse_dynamics=fn("inverse_dynamics", [q, v, a], [M @ a + h], ["q", "v", "a"], ["tau"]),
        forward_dynamics=fn("forward_dynamics", [q, v, tau], [ca.solve(M, tau - h)], ["q", "v", "tau"], ["a"]),
        points=fn("points", [q], [points], ["q"], ["p"]),
        point_velocities=fn("point_velocities", [q, v], [ca.horzcat(*[J @ v for J in jacobians])], ["q", "v"], ["pdot"]),
        com=fn("com", [q], [com], ["q"], ["c"]),
        com_acceleration=fn("com_acceleration", [q, v, a], [com_acc], ["q", "v", "a"], ["c_ddot"]),
        point_jacobians=tuple(fn(f"point_jacobian_{k}", [q], [J], ["q"], ["J"]) for k, J in enumerate(jacobians)),
        links=on_segments(params.link_names, params.m, params.com_offsets() / np.asarray(params.a), q, points,
                          jacobians),
        params=params,
        urdf_path=HUMANOID_URDF if params == HumanoidParams() else None,
        urdf=humanoid_urdf(params),
        extras=extras or {},
    )
