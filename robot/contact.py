"""The smooth ground contact of Section 3.4: the one place its parameters and formula live.

A :class:`ContactModel` holds F0, kappa, mu and xdot_ref. Its formulas accept floats, numpy
arrays or casadi expressions, and so do its parameters: the NLP passes casadi symbols in their
place (:meth:`ContactModel.symbolic`) so that one compiled problem serves every contact setting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import casadi as ca

from robot.checks import positive


@dataclass(frozen=True)
class ContactModel:
    """Parameters of the smooth contact (N, N/m, -, m/s); the thesis's values by default.

    Attributes
    ----------
    F0
        Normal force at zero gap, N.
    kappa
        Stiffness for deep penetration, N/m.
    mu
        Friction coefficient.
    xdot_ref
        Sliding speed at which friction reaches tanh(1) = 76 % of mu F_n, m/s.
    """

    F0: float = 400.0
    kappa: float = 5.0e4
    mu: float = 1.0
    xdot_ref: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            positive(f"ContactModel.{f.name}", getattr(self, f.name))

    @staticmethod
    def names() -> tuple[str, ...]:
        """Names of the parameters, in declaration order."""
        return tuple(f.name for f in fields(ContactModel))

    def values(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in self.names()}

    @classmethod
    def symbolic(cls, values: dict) -> "SymbolicContact":
        """The same formulas on parameter values that may be casadi symbols (no validation)."""
        return SymbolicContact(**{name: values[name] for name in cls.names()})

    def normal_force(self, y):
        return normal_force(y, self)

    def forces(self, height, xdot):
        return contact_forces(height, xdot, self)


@dataclass(frozen=True)
class SymbolicContact:
    """A :class:`ContactModel` whose parameters are expressions (inside the NLP)."""

    F0: object
    kappa: object
    mu: object
    xdot_ref: object

    normal_force = ContactModel.normal_force
    forces = ContactModel.forces


def normal_force(y, c: ContactModel):
    """F_n(y) = F0 / log 2 * log(1 + 2^(-kappa y / F0)), N.

    y is the normal gap (m, positive above the ground). F_n(0) = F0, dF_n/dy -> -kappa as
    y -> -inf and F_n -> 0 as y -> +inf.
    """
    return c.F0 / math.log(2.0) * ca.log1p(ca.exp(-math.log(2.0) * c.kappa / c.F0 * y))


def tangential_force(xdot, fn, c: ContactModel):
    """F_t = -mu F_n tanh(xdot / xdot_ref), N: Coulomb friction smoothed by tanh.

    xdot is the tangential velocity (m/s); at xdot = xdot_ref the force is 76 % of mu F_n.
    """
    return -c.mu * fn * ca.tanh(xdot / c.xdot_ref)


def contact_forces(height, xdot, c: ContactModel):
    """Forces [F_t, F_n] on one point at gap ``height`` sliding at ``xdot``, shape (2,)."""
    fn = normal_force(height, c)
    return ca.vertcat(tangential_force(xdot, fn, c), fn)
