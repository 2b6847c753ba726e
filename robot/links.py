"""The moving links of a planar robot: names, masses, and each centre of mass as casadi Functions.

What a force on a link acts through: a force F (N, in the plane) at link k's centre of mass
c_k(q) adds the joint torques J_k(q)^T F, with J_k = dc_k/dq (2 x nq). The mass-weighted mean of
the c_k is the model's ``com``.

Two builders, one per kind of backend: :func:`on_segments` for a chain whose link k runs from
point k to point k + 1 with its centre of mass on that segment (the humanoid's closed-form and
Lagrange backends), :func:`from_pinocchio` for any planar chain Pinocchio has parsed (the
Pinocchio backend: the URDF's moving bodies, fixed links merged).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)
class Links:
    """A robot's moving links, in chain order (link k is moved by joint k).

    Attributes
    ----------
    names
        Link names: the URDF's link names for a URDF robot.
    masses
        Link masses, kg, shape (n_links,); fixed links merged into the body they hang from.
    coms
        One casadi Function ``link_com_<k>(q) -> c`` per link: its centre of mass, m, shape (2,),
        in the model's plane coordinates (those of ``model.points``).
    jacobians
        One casadi Function ``link_com_jacobian_<k>(q) -> J`` per link, shape (2, nq): the
        centre of mass moves at J v.
    """

    names: tuple[str, ...]
    masses: np.ndarray
    coms: tuple[ca.Function, ...]
    jacobians: tuple[ca.Function, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "masses", np.asarray(self.masses, dtype=float))
        n = len(self.names)
        if len(set(self.names)) != n:
            raise TypeError(f"link names must be distinct, got {list(self.names)}")
        if self.masses.shape != (n,) or len(self.coms) != n or len(self.jacobians) != n:
            raise TypeError(f"one mass, centre of mass and Jacobian per link is required: {n} links, "
                            f"{self.masses.size} masses, {len(self.coms)} centres of mass, {len(self.jacobians)} "
                            "Jacobians")
        for label, functions, out in (("coms", self.coms, "c"), ("jacobians", self.jacobians, "J")):
            for f in functions:
                if tuple(f.name_in()) != ("q",) or tuple(f.name_out()) != (out,):
                    raise TypeError(f"Links.{label}: {f.name()} has inputs {f.name_in()} and outputs "
                                    f"{f.name_out()}, expected ['q'] -> ['{out}']")


def from_expressions(names, masses, q: ca.SX, coms, jacobians=None) -> Links:
    """:class:`Links` from each link's centre of mass, an SX expression (2,) in the symbol ``q``
    (nq,), and its Jacobian (2 x nq; by default its derivative)."""
    if jacobians is None:
        jacobians = [ca.jacobian(c, q) for c in coms]
    return Links(
        names=tuple(names),
        masses=masses,
        coms=tuple(ca.Function(f"link_com_{k}", [q], [c], ["q"], ["c"]) for k, c in enumerate(coms)),
        jacobians=tuple(ca.Function(f"link_com_jacobian_{k}", [q], [J], ["q"], ["J"]) for k, J in enumerate(jacobians)),
    )


def on_segments(names, masses, fractions, q: ca.SX, points: ca.SX, jacobians) -> Links:
    """Links whose k-th runs from point k to point k + 1 with its centre of mass on that segment.

    Parameters
    ----------
    names, masses
        Link names and masses (kg), one per link.
    fractions
        Where each centre of mass lies, as a fraction of the way from point k to point k + 1
        (the humanoid's (a_k - c_k) / a_k).
    q
        The joint symbol (nq,) that ``points`` and ``jacobians`` are expressions in.
    points, jacobians
        The points (2 x (n_links + 1)) and their Jacobians (one 2 x nq each).
    """
    n = len(names)
    if points.shape[1] != n + 1 or len(jacobians) != n + 1 or len(fractions) != n:
        raise TypeError(f"{n} links on segments need {n + 1} points and Jacobians and {n} fractions")
    coms, jacs = [], []
    for k, frac in enumerate(fractions):
        frac = float(frac)
        coms.append((1 - frac) * points[:, k] + frac * points[:, k + 1])
        jacs.append((1 - frac) * jacobians[k] + frac * jacobians[k + 1])
    return from_expressions(names, masses, q, coms, jacs)


def from_pinocchio(model, rows=(0, 1)) -> Links:
    """The moving bodies of a numeric Pinocchio model of a serial chain, kinematics on casadi SX.

    Body j (j = 1 ... njoints - 1) is what joint j carries, fixed links merged into it; it is
    named after the URDF link the joint moves (its first body frame). Its placement is composed
    along the chain, oMi_j = oMi_{j-1} * jointPlacements[j] * X_j(q_j), with X_j the joint's
    rotation about (revolute) or translation along (prismatic) its axis, and its centre of mass is
    oMi_j applied to ``inertias[j].lever``.

    Parameters
    ----------
    model
        A ``pinocchio.Model`` that :func:`robot.urdf.check_planar_chain` accepts, with one
        configuration entry per joint (continuous joints written as revolute).
    rows
        The world coordinates that are the plane coordinates: (0, 1) for a robot turned into the
        x-y plane (:func:`robot.urdf.in_plane_frame`).
    """
    import pinocchio as pin

    from robot.urdf import _joint_axis

    q = ca.SX.sym("q", model.nq)
    rotation, translation = ca.SX.eye(3), ca.SX.zeros(3)
    names, masses, coms = [], [], []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind, axis = _joint_axis(joint)
        if kind not in ("revolute", "prismatic") or joint.nq != 1 or model.parents[j] != j - 1:
            raise ValueError(f"joint '{model.names[j]}' ({joint.shortname()}) is not one revolute or prismatic "
                             "joint of a serial chain")
        qj = q[joint.idx_q]
        placement = model.jointPlacements[j]
        translation = translation + rotation @ ca.DM(placement.translation)
        rotation = rotation @ ca.DM(placement.rotation)
        if kind == "revolute":  # Rodrigues: R = cos I + sin [w]x + (1 - cos) w w^T
            w = ca.DM(axis)
            skew = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            rotation = rotation @ (ca.cos(qj) * ca.DM.eye(3) + ca.sin(qj) * skew + (1 - ca.cos(qj)) * (w @ w.T))
        else:
            translation = translation + rotation @ (qj * ca.DM(axis))
        body = model.inertias[j]
        coms.append((translation + rotation @ ca.DM(body.lever))[list(rows)])
        masses.append(float(body.mass))
        names.append(next(f.name for f in model.frames
                          if f.type == pin.FrameType.BODY and f.parentJoint == j
                          and model.frames[f.parentFrame].type == pin.FrameType.JOINT))
    return from_expressions(names, masses, q, coms)
