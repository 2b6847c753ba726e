"""Named cost and constraint terms: what a task is made of (Crocoddyl's ``addCost`` in spirit).

A term reads the motion at one *point* (:class:`Point`: q, v and, for terms that need inputs,
a, u and the contact forces) and declares the parameters it reads by name (its weight, say),
so that a built problem is solved again with new values without rebuilding. The transcription
decides where terms are evaluated: terms of the state alone (``needs_inputs = False``) at the
grid nodes, the others on every interval; costs are integrands that the scheme integrates.

Adding a term is one small dataclass with :meth:`Term.parameters`, :meth:`Term.values` and
``integrand`` (a cost) or ``expression`` plus bounds (a constraint).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field, fields
from typing import ClassVar

import casadi as ca
import numpy as np

from robot.checks import non_negative, vector


@dataclass
class Point:
    """Symbolic quantities of the motion where a term is evaluated.

    ``q``, ``v`` (nq) always; ``a``, ``u`` (nq) and ``forces`` (2 x n_points: [F_t, F_n] on
    every point, zero where there is no contact) only where inputs are known (else None).
    ``s`` is t / T; ``base_reaction`` the ground's force on the fixed base (the humanoid's
    ankle hinge), from the balance of the whole body: m (a_C - g) - sum f.
    """

    model: object
    q: ca.SX
    v: ca.SX
    s: ca.SX
    a: ca.SX | None = None
    u: ca.SX | None = None
    forces: ca.SX | None = None
    inertial: bool = True
    _reaction: ca.SX | None = field(default=None, repr=False)

    @property
    def base_reaction(self) -> ca.SX:
        if self._reaction is None:
            m = self.model
            com_acc = m.com_acceleration(self.q, self.v, self.a) if self.inertial else ca.SX.zeros(2)
            self._reaction = m.total_mass * (com_acc - ca.DM(m.gravity_vector)) - ca.sum2(self.forces)
        return self._reaction


class Term:
    """Base of cost and constraint terms. Dataclass fields named in ``PARAMETERS`` are NLP
    parameters (changed per solve); every other field is part of the problem's structure."""

    name: str
    needs_inputs: ClassVar[bool] = False
    PARAMETERS: ClassVar[tuple[str, ...]] = ()

    def parameters(self, nq: int) -> dict[str, int]:
        """Size of each parameter this term reads, by its local name."""
        return {k: np.size(getattr(self, k)) for k in self.PARAMETERS}

    def values(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(getattr(self, k), dtype=float) for k in self.PARAMETERS}

    def structure(self) -> tuple:
        """What a new value of changes the NLP's shape (everything but the parameters)."""
        return (type(self).__name__,) + tuple(
            (f.name, getattr(self, f.name)) for f in fields(self) if f.name not in self.PARAMETERS)

    def check(self, model) -> None:
        """Errors that name what does not fit ``model``."""

    def to_dict(self) -> dict:
        return {"type": type(self).__name__, "module": type(self).__module__,
                **{f.name: getattr(self, f.name) for f in fields(self)}}


class Cost(Term):
    """A cost term: ``integrand(point, p)`` is integrated over the horizon by the scheme."""

    def integrand(self, at: Point, p: dict):
        raise NotImplementedError


class Constraint(Term):
    """A path constraint: ``lower <= expression(point, p) <= upper`` wherever it is evaluated."""

    def expression(self, at: Point, p: dict):
        raise NotImplementedError

    def bounds(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(size), np.full(size, np.inf)

    #: Key of the Result's validation that reports the smallest margin (or None); a term that
    #: reports has its values in ``Result.constraints[name]`` too.
    report: ClassVar[str | None] = None

    def row_names(self, size: int) -> list[str]:
        """Names of the expression's ``size`` rows, for messages (a simulated run names the one it broke)."""
        return [f"row {i}" for i in range(size)]


def _weight(self, name: str) -> None:
    object.__setattr__(self, "weight", non_negative(f"{name} weight", self.weight))


@dataclass(frozen=True)
class Torque(Cost):
    """L_u = integral of sum_j W_u,j u_j^2 dt (W_u one per joint, 1/(N^2 m^2 s))."""

    weight: tuple[float, ...]
    name: str = "L_u"
    needs_inputs: ClassVar[bool] = True
    PARAMETERS: ClassVar[tuple[str, ...]] = ("weight",)

    def __post_init__(self) -> None:
        w = vector(f"{self.name} weight", self.weight)
        if any(x < 0 for x in w):
            raise ValueError(f"{self.name} weight must be non-negative, got {w}")
        object.__setattr__(self, "weight", w)

    def check(self, model) -> None:
        if len(self.weight) != model.nq:
            raise ValueError(f"{self.name} weight has {len(self.weight)} entries for {model.nq} joints")

    def integrand(self, at, p):
        return ca.dot(p["weight"], at.u * at.u)


@dataclass(frozen=True)
class Velocity(Cost):
    """L_qd = integral of W_qd |v|^2 dt."""

    weight: float
    name: str = "L_qd"
    PARAMETERS: ClassVar[tuple[str, ...]] = ("weight",)

    def __post_init__(self) -> None:
        _weight(self, self.name)

    def integrand(self, at, p):
        return p["weight"] * ca.sumsqr(at.v)


@dataclass(frozen=True)
class Acceleration(Cost):
    """L_qdd = integral of W_qdd |a|^2 dt."""

    weight: float
    name: str = "L_qdd"
    needs_inputs: ClassVar[bool] = True
    PARAMETERS: ClassVar[tuple[str, ...]] = ("weight",)

    def __post_init__(self) -> None:
        _weight(self, self.name)

    def integrand(self, at, p):
        return p["weight"] * ca.sumsqr(at.a)


@dataclass(frozen=True)
class PointHeight(Cost):
    """L_yH = integral of W_H y_point^2 (1 - t/T) dt: the thesis's hand-height term (Section 4.1.2),
    relaxed towards the end of the motion when ``relaxed``."""

    point: str
    weight: float
    relaxed: bool = True
    name: str = "L_yH"
    PARAMETERS: ClassVar[tuple[str, ...]] = ("weight",)

    def __post_init__(self) -> None:
        _weight(self, self.name)

    def check(self, model) -> None:
        model.point_index(self.point)

    def integrand(self, at, p):
        height = at.model.points(at.q)[1, at.model.point_index(self.point)]
        relax = 1 - at.s if self.relaxed else 1
        return p["weight"] * height**2 * relax


#: Every term type by name, to rebuild a task from a saved Result.
TERM_TYPES: dict[str, type] = {cls.__name__: cls for cls in (Torque, Velocity, Acceleration, PointHeight)}


def register(cls: type) -> type:
    """Make a term type known to :func:`term_from_dict` (a decorator)."""
    TERM_TYPES[cls.__name__] = cls
    return cls


#: Where the term types of files written before terms named their module live (result schema 2).
SAVED_WITHOUT_MODULE = {"FootConstraint": "ocp.humanoid.tasks"}


def term_from_dict(data: dict) -> Term:
    """The term ``data`` describes (:meth:`Term.to_dict`); a type not registered yet is imported
    from the module it names, as pickle would: a task of any application's terms loads anywhere."""
    data = dict(data)
    kind = data.pop("type", None)
    module = data.pop("module", None) or SAVED_WITHOUT_MODULE.get(kind)
    if kind not in TERM_TYPES and isinstance(module, str):
        try:
            importlib.import_module(module)  # registers its terms
        except ImportError as err:
            raise ValueError(f"term type {kind!r} lives in module {module!r}, which cannot be imported ({err})") from None
    if kind not in TERM_TYPES:
        raise ValueError(f"unknown term type {kind!r}; known: {', '.join(TERM_TYPES)}")
    cls = TERM_TYPES[kind]
    known = {f.name for f in fields(cls)}
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"term {kind} has no field(s) {sorted(unknown)}")
    return cls.from_dict(data) if hasattr(cls, "from_dict") else cls(**{k: _tuple(v) for k, v in data.items()})


def _tuple(value):
    return tuple(value) if isinstance(value, list) else value
