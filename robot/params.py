"""Parameters of the planar five-link humanoid's body (thesis Table 3.1 and Table 4.1).

The contact parameters of Section 3.4 live in :class:`robot.contact.ContactModel` and the foot
parameters of Section 3.6 in :class:`robot.foot.Foot`, each with the thesis's values.

Links are numbered from the feet up: 1 shank, 2 thigh, 3 trunk (with the head), 4 upper arm,
5 forearm (with the hand). Joint i sits at point O_{i-1} at the proximal end of link i; O_0 is the
ankle hinge fixed to the ground, O_1 the knee, O_2 the hip, O_3 the shoulder, O_4 the elbow and
O_5 the hand. Joint angles q_i are relative: q_i is the angle of link i from the direction of
link i-1 (link 0 is the ground, pointing along +x), counter-clockwise positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot.checks import positive


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True)
class HumanoidParams:
    """The humanoid's body in SI units (lengths m, masses kg, angles rad).

    Attributes
    ----------
    link_names, joint_names, point_names
        Names of the 5 links, the 5 joints and the 6 points O_0 ... O_5.
    a
        Link lengths a_i, m: distance from O_{i-1} to O_i.
    c
        Centre-of-mass offsets c_i, m, measured from the distal point O_i back along the link,
        so that link i's CoM lies a_i - c_i from its joint (the thesis's "a^i trick").
    m
        Link masses, kg.
    i
        Link moments of inertia about the CoM, normal to the plane, kg m^2.
    g
        Gravitational acceleration, m/s^2, acting along -y.
    q_lower, q_upper
        Joint bounds of Table 4.1, rad.
    """

    link_names: tuple[str, ...] = ("shank", "thigh", "trunk", "upper_arm", "forearm")
    joint_names: tuple[str, ...] = ("ankle", "knee", "hip", "shoulder", "elbow")
    point_names: tuple[str, ...] = ("ankle", "knee", "hip", "shoulder", "elbow", "hand")
    a: tuple[float, ...] = (0.473, 0.422, 0.532, 0.282, 0.355)
    c: tuple[float, ...] = (0.208, 0.173, 0.179, 0.119, 0.174)
    m: tuple[float, ...] = (6.32, 20.7, 36.8, 3.96, 3.26)
    i: tuple[float, ...] = (0.0855, 0.399, 1.92, 0.0227, 0.0434)
    g: float = 9.81
    q_lower: tuple[float, ...] = _deg(-90.0, 190.0, 0.0, 0.0, 190.0)
    q_upper: tuple[float, ...] = _deg(270.0, 360.0, 170.0, 270.0, 360.0)

    def __post_init__(self) -> None:
        n = len(self.a)
        for name in ("c", "m", "i", "link_names", "joint_names", "q_lower", "q_upper"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"HumanoidParams.{name} has {len(getattr(self, name))} entries, expected {n}")
        if len(self.point_names) != n + 1:
            raise ValueError(f"HumanoidParams.point_names needs {n + 1} entries (O_0 ... O_{n})")
        for name in ("a", "m", "i"):
            values = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(values)) or np.any(values <= 0):
                raise ValueError(f"HumanoidParams.{name} must be finite and positive, got {values}")
        positive("HumanoidParams.g", self.g)
        if not all(0 <= ci <= ai for ai, ci in zip(self.a, self.c)):
            raise ValueError("HumanoidParams.c: each CoM offset must lie on its link (0 <= c_i <= a_i)")
        if not all(lo < up for lo, up in zip(self.q_lower, self.q_upper)):
            raise ValueError("HumanoidParams: every q_lower must be below its q_upper")

    @property
    def n(self) -> int:
        """Number of links and joints."""
        return len(self.a)

    @property
    def total_mass(self) -> float:
        """Sum of the link masses, kg."""
        return float(sum(self.m))

    @property
    def weight(self) -> float:
        """Total weight, N (697 N for the thesis's humanoid)."""
        return self.total_mass * self.g

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the plane, m/s^2."""
        return np.array([0.0, -self.g])

    def com_offsets(self) -> np.ndarray:
        """Distance of each link's CoM from its proximal joint, a_i - c_i, m."""
        return np.subtract(self.a, self.c)
