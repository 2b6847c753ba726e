"""Tasks as plain data: a point-to-point motion made of named cost and constraint terms."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from ocp.terms import Constraint, Cost, Term, term_from_dict
from robot.checks import integer, positive, vector
from robot.contact import ContactModel


@dataclass(frozen=True)
class Task:
    """A point-to-point motion: everything the builder needs besides the model.

    Attributes
    ----------
    name
        Task name.
    start, goal
        Joint angles at t = 0 and t = T, rad, reached with zero velocity.
    contacts
        Names of the model's points with an active ground contact.
    costs
        Named cost terms (:mod:`ocp.terms`), each with its weight; their names key
        ``Result.costs``.
    constraints
        Named path constraints (e.g. the humanoid's feet, :class:`ocp.humanoid.FootConstraint`).
    contact
        Smooth contact parameters of the ground.
    N, T
        Intervals and horizon (s).
    q_lower, q_upper
        Joint bounds (rad, m for a prismatic joint) replacing the model's, or None to use the
        model's (its URDF's position limits; none for a continuous joint: -inf and inf).
    u_max, v_max
        Largest |u_j| (N m or N) and |v_j| (rad/s or m/s) per joint, inf for none, replacing the
        model's (its URDF's effort and velocity limits), or None to use the model's.
    actuated
        Names of the joints that have a motor (every other joint's u is fixed to 0, so it adds
        nothing to any cost), or None for the model's (a URDF joint with effort limit 0 has none).
        A joint named here whose URDF says it has no motor gets one with no torque limit, unless
        ``u_max`` gives it one.
    ground
        Whether there is a ground at y = 0 (its penetration is then reported and checked).
    grid
        Node times as fractions of T (N + 1 increasing numbers from 0 to 1), or None for the
        uniform grid; mesh refinement makes non-uniform ones.
    """

    name: str
    start: tuple[float, ...]
    goal: tuple[float, ...]
    contacts: tuple[str, ...]
    costs: tuple[Cost, ...]
    constraints: tuple[Constraint, ...] = ()
    contact: ContactModel = field(default_factory=ContactModel)
    N: int = 100
    T: float = 5.0
    q_lower: tuple[float, ...] | None = None
    q_upper: tuple[float, ...] | None = None
    ground: bool = True
    grid: tuple[float, ...] | None = None
    u_max: tuple[float, ...] | None = None
    v_max: tuple[float, ...] | None = None
    actuated: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Task.name must be a non-empty string, got {self.name!r}")
        set_("N", integer("Task.N", self.N))
        set_("T", positive("Task.T", self.T))
        set_("start", vector("Task.start", self.start))
        set_("goal", vector("Task.goal", self.goal))
        if len(self.goal) != len(self.start):
            raise ValueError(f"Task.start has {len(self.start)} angles but Task.goal has {len(self.goal)}")
        for label, unbounded in (("q_lower", -np.inf), ("q_upper", np.inf)):
            if getattr(self, label) is not None:
                set_(label, joint_limits(f"Task.{label}", getattr(self, label), len(self.start), unbounded))
        for label in ("u_max", "v_max"):
            if getattr(self, label) is not None:
                set_(label, limits(f"Task.{label}", getattr(self, label), len(self.start)))
        if self.actuated is not None:
            if isinstance(self.actuated, str) or not all(isinstance(n, str) for n in self.actuated):
                raise ValueError(f"Task.actuated must be a sequence of joint names, got {self.actuated!r}")
            if len(set(self.actuated)) != len(tuple(self.actuated)):
                raise ValueError(f"Task.actuated names a joint twice: {tuple(self.actuated)}")
            set_("actuated", tuple(self.actuated))
        contacts = tuple(self.contacts)
        if len(set(contacts)) != len(contacts):
            raise ValueError(f"Task.contacts names a point twice: {contacts}")
        set_("contacts", contacts)
        if not isinstance(self.contact, ContactModel):
            raise ValueError(f"Task.contact must be a ContactModel, got {type(self.contact).__name__}")
        for label, kind in (("costs", Cost), ("constraints", Constraint)):
            terms = tuple(getattr(self, label))
            for term in terms:
                if not isinstance(term, kind):
                    raise ValueError(f"Task.{label} holds {term!r}, not a {kind.__name__} term")
            set_(label, terms)
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"two terms of task {self.name!r} share a name: {names}")
        if not isinstance(self.ground, bool):
            raise ValueError(f"Task.ground must be True or False, got {self.ground!r}")
        if self.grid is not None:
            grid = vector("Task.grid", self.grid, self.N + 1)
            if grid[0] != 0.0 or grid[-1] != 1.0 or not all(b > a for a, b in zip(grid, grid[1:])):
                raise ValueError("Task.grid must increase strictly from 0 to 1")
            set_("grid", grid)

    @property
    def nodes(self) -> np.ndarray:
        """Node times as fractions of T, shape (N + 1,)."""
        return np.arange(self.N + 1) / self.N if self.grid is None else np.array(self.grid)

    @property
    def terms(self) -> tuple[Term, ...]:
        return self.costs + self.constraints

    @property
    def weights(self) -> dict[str, object]:
        """Each cost term's weight, by term name."""
        return {term.name: term.weight for term in self.costs}

    def term(self, name: str) -> Term:
        for term in self.terms:
            if term.name == name:
                return term
        raise ValueError(f"task {self.name!r} has no term {name!r}; its terms are {[t.name for t in self.terms]}")

    def with_options(self, **changes) -> "Task":
        """A copy with some fields changed (``N``, ``T``, ``contact`` ...); ``weights=`` takes a
        mapping {term name: weight} or :class:`ocp.humanoid.Weights`, see :meth:`with_weights`."""
        weights = changes.pop("weights", None)
        task = replace(self, **changes) if changes else self
        return task.with_weights(weights) if weights is not None else task

    def with_weights(self, weights) -> "Task":
        """A copy whose cost terms take new weights: {term name: weight} (or an object with
        ``as_mapping()``, such as :class:`ocp.humanoid.Weights`)."""
        mapping = weights.as_mapping() if hasattr(weights, "as_mapping") else dict(weights)
        known = {t.name for t in self.costs}
        unknown = [k for k in mapping if k not in known]
        if unknown:
            raise ValueError(f"task {self.name!r} has no cost term {unknown}; its costs are {sorted(known)}")
        costs = tuple(replace(t, weight=mapping[t.name]) if t.name in mapping else t for t in self.costs)
        return replace(self, costs=costs)

    # -- persistence ------------------------------------------------------------------------

    def to_dict(self) -> dict:
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["costs"] = [t.to_dict() for t in self.costs]
        out["constraints"] = [t.to_dict() for t in self.constraints]
        out["contact"] = self.contact.values()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "Task":
        if not isinstance(data, dict):
            raise ValueError(f"a task must be a JSON object, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"task has unknown field(s) {sorted(unknown)}")
        required = ("name", "start", "goal", "contacts", "costs")
        missing = [k for k in required if k not in data]
        if missing:
            raise ValueError(f"task is missing field(s) {missing}")
        values = dict(data)
        values["costs"] = tuple(term_from_dict(t) for t in data["costs"])
        values["constraints"] = tuple(term_from_dict(t) for t in data.get("constraints", ()))
        if "contact" in data:
            values["contact"] = ContactModel(**data["contact"])
        for k in ("start", "goal", "contacts", "q_lower", "q_upper", "grid", "actuated"):
            if values.get(k) is not None:
                values[k] = tuple(values[k])
        for k, unbounded in (("u_max", np.inf), ("v_max", np.inf), ("q_lower", -np.inf), ("q_upper", np.inf)):
            if values.get(k) is not None:  # strict JSON keeps "no limit" (inf) as null
                values[k] = tuple(unbounded if x is None else x for x in values[k])
        return cls(**values)


def joint_limits(name: str, values, size: int, unbounded: float) -> tuple[float, ...]:
    """``size`` joint bounds, each a number or ``unbounded`` (-inf for a lower bound, inf for
    an upper one: a continuous joint)."""
    given = _sequence(name, values)
    items = vector(name, [0.0 if x == unbounded else x for x in given], size)  # the rest: finite numbers
    return tuple(unbounded if x == unbounded else y for x, y in zip(given, items))


def _sequence(name: str, values) -> tuple:
    try:
        return tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None


def limits(name: str, values, size: int) -> tuple[float, ...]:
    """``size`` limits, each a number > 0 or inf (no limit)."""
    items = _sequence(name, values)
    if len(items) != size:
        raise ValueError(f"{name} has {len(items)} entries, expected {size}")
    out = []
    for k, x in enumerate(items):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)) or not x > 0:
            raise ValueError(f"{name}[{k}] must be a number > 0 or inf (no limit), got {x!r}")
        out.append(float(x))
    return tuple(out)


def check_bounds(label: str, lower: np.ndarray, upper: np.ndarray) -> None:
    if np.any(lower > upper):
        j = int(np.argmax(lower > upper))
        raise ValueError(f"infeasible bounds: {label}_{j + 1} lower bound {lower[j]:.4g} is above its upper bound "
                         f"{upper[j]:.4g}")


__all__ = ["Task", "check_bounds", "joint_limits", "limits"]
