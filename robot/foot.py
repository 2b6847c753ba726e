"""The removed feet of Section 3.6: the one place the foot constraint is written.

The humanoid's feet are replaced by a hinge at the ankle fixed to the ground. The feet stay on
the ground, do not slip and do not tip when the hinge force F = (F_t, F_n) of the ground and the
ankle torque u_1 satisfy five inequalities (:meth:`Foot.margins`, each >= 0). Both the posture
search (robot.postures) and the NLP (ocp.humanoid) use this formula.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import casadi as ca

from robot.checks import positive


@dataclass(frozen=True)
class Foot:
    """Foot lengths ahead of (a01, to the toes) and behind (a02, to the heel) the ankle, m, and
    the friction coefficient between feet and ground."""

    a01: float = 0.200
    a02: float = 0.058
    mu: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(f"Foot.{f.name}", getattr(self, f.name))

    @staticmethod
    def names() -> tuple[str, ...]:
        return tuple(f.name for f in fields(Foot))

    def values(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in self.names()}

    def margins(self, u_ankle, ft, fn):
        return margins(u_ankle, ft, fn, self.a01, self.a02, self.mu)


#: What each margin says, in the order :func:`margins` returns them.
MARGINS = ("normal force", "friction, backwards", "friction, forwards", "toe tipping", "heel tipping")


def margins(u_ankle, ft, fn, a01, a02, mu):
    """[F_n, mu F_n - F_t, mu F_n + F_t, u_1 + a01 F_n, a02 F_n - u_1], each >= 0 when feasible.

    The last two keep the centre of pressure -u_1 / F_n within the foot, [-a01, a02].
    Arguments may be floats or casadi expressions.
    """
    return ca.vertcat(fn, mu * fn - ft, mu * fn + ft, u_ankle + a01 * fn, a02 * fn - u_ankle)
