"""The humanoid's tasks: the thesis's weights, its feet as a constraint term, the four benchmarks.

Nothing here is known to the generic builder: the foot constraint and the hand-height cost are
terms these tasks add (Sections 3.6 and 4.1.2), and the benchmark tasks start and end at the
nearest feasible postures searched with the task's own contact and foot parameters.
"""

from __future__ import annotations

import math

from dataclasses import asdict, dataclass, field, replace
from typing import ClassVar

from ocp.tasks import Task
from ocp.terms import Acceleration, Constraint, PointHeight, Torque, Velocity, register
from robot.checks import non_negative, vector
from robot.contact import ContactModel
from robot.foot import MARGINS, Foot, margins


@dataclass(frozen=True)
class Weights:
    """The thesis's cost weights (Section 4.1.2): W_u (one per joint), W_qd, W_qdd, W_H.

    A shorthand for the four cost terms L_u, L_qd, L_qdd and L_yH (:meth:`terms`).
    """

    u: tuple[float, ...]
    qd: float
    qdd: float
    hand: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "u", vector("W_u", self.u))
        for name, label in (("qd", "W_qd"), ("qdd", "W_qdd"), ("hand", "W_H")):
            object.__setattr__(self, name, non_negative(label, getattr(self, name)))
        if any(x < 0 for x in self.u):
            raise ValueError(f"W_u must be non-negative, got {self.u}")

    def as_mapping(self) -> dict[str, object]:
        """{term name: weight}, as :meth:`ocp.tasks.Task.with_weights` takes it."""
        return {"L_u": self.u, "L_qd": self.qd, "L_qdd": self.qdd, "L_yH": self.hand}

    def terms(self, hand: str | None = None) -> tuple:
        """The cost terms; the hand-height term only with a ``hand`` point."""
        costs = (Torque(self.u), Velocity(self.qd), Acceleration(self.qdd))
        return costs + ((PointHeight(hand, self.hand),) if hand else ())


@register
@dataclass(frozen=True)
class FootConstraint(Constraint):
    """The removed feet of Section 3.6 hold: the five margins of :func:`robot.foot.margins` are
    >= 0 on every interval, with the ground's force on the ankle hinge (the base reaction) and
    the torque of joint ``joint`` (the ankle). With a ``margin`` (m) the centre of pressure stays
    that far inside both ends of the sole: a plan for a real foot (MuJoCo's, :mod:`ocp.engines`)
    rather than the removed one, whose plans ride the heel's edge."""

    foot: Foot = field(default_factory=Foot)
    joint: int = 0
    name: str = "foot"
    margin: float = 0.0
    needs_inputs: ClassVar[bool] = True
    report: ClassVar[str] = "min_foot_margin"

    def __post_init__(self) -> None:
        if not isinstance(self.foot, Foot):
            raise ValueError(f"FootConstraint.foot must be a robot.foot.Foot, got {type(self.foot).__name__}")
        margin = self.margin
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not math.isfinite(margin) or margin < 0:
            raise ValueError(f"FootConstraint.margin must be a non-negative number of metres, got {margin!r}")
        if margin >= min(self.foot.a01, self.foot.a02):
            raise ValueError(f"FootConstraint.margin {margin:g} m leaves no sole: the foot reaches "
                             f"{self.foot.a01:g} m ahead of the ankle and {self.foot.a02:g} m behind it")
        object.__setattr__(self, "margin", float(margin))

    def parameters(self, nq: int) -> dict[str, int]:
        return {k: 1 for k in Foot.names()}

    def values(self) -> dict:
        return self.foot.values()

    def structure(self) -> tuple:
        return ("FootConstraint", self.name, self.joint, self.margin)

    def row_names(self, size: int) -> list[str]:
        return list(MARGINS) if size == len(MARGINS) else super().row_names(size)

    def check(self, model) -> None:
        if not 0 <= self.joint < model.nq:
            raise ValueError(f"FootConstraint.joint {self.joint} is not a joint of {model.name}")

    def expression(self, at, p):
        ft, fn = at.base_reaction[0], at.base_reaction[1]
        return margins(at.u[self.joint], ft, fn, p["a01"] - self.margin, p["a02"] - self.margin, p["mu"])

    def to_dict(self) -> dict:
        return {"type": "FootConstraint", "module": __name__, "foot": asdict(self.foot), "joint": self.joint,
                "name": self.name, "margin": self.margin}

    @classmethod
    def from_dict(cls, data: dict) -> "FootConstraint":
        return cls(foot=Foot(**data.get("foot", {})), joint=data.get("joint", 0), name=data.get("name", "foot"),
                   margin=data.get("margin", 0.0))


#: Weights and contacts of the four benchmark tasks: (start, goal, active contacts, weights).
BENCHMARKS = {
    "prone_to_standing": ("prone", "standing", ("knee", "elbow", "hand"),
                          Weights(u=(0.100, 0.010, 0.018, 0.002, 0.002), qd=100.0, qdd=100.0, hand=1000.0)),
    "standing_to_prone": ("standing", "prone", ("knee", "elbow", "hand"),
                          Weights(u=(0.030, 0.015, 0.060, 0.003, 0.003), qd=50.0, qdd=50.0, hand=5000.0)),
    "supine_to_standing": ("supine", "standing", ("hip", "hand"),
                           Weights(u=(0.10, 0.05, 0.05, 0.01, 0.01), qd=50.0, qdd=10.0, hand=1000.0)),
    "standing_to_supine": ("standing", "supine", ("hip", "hand"),
                           Weights(u=(0.10, 0.05, 0.05, 0.01, 0.01), qd=50.0, qdd=100.0, hand=1000.0)),
}

TASK_NAMES = tuple(BENCHMARKS)


def humanoid_task(name: str, params=None, model=None, contact: ContactModel | None = None,
                  foot: Foot | None = None) -> Task:
    """One of the four benchmark tasks, starting and ending at the nearest feasible postures.

    The postures are searched with ``contact`` and ``foot`` (the thesis's by default) and the
    task's active contacts, on the closed-form backend unless ``model`` is given (the backends
    agree to 1e-12).
    """
    import robot
    from robot import postures

    if name not in BENCHMARKS:
        raise ValueError(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    contact = ContactModel() if contact is None else contact
    foot = Foot() if foot is None else foot
    start_name, goal_name, contacts, weights = BENCHMARKS[name]
    model = model or robot.humanoid("closed_form", params)
    ends = []
    for posture in (start_name, goal_name):
        q, _ = postures.nearest_feasible(model, postures.nominal(posture, model.params), contacts, contact, foot)
        ends.append(tuple(float(x) for x in q))
    return Task(name=name, start=ends[0], goal=ends[1], contacts=contacts, costs=weights.terms(hand="hand"),
                constraints=(FootConstraint(foot),), contact=contact)


#: The humanoid's points that may touch the ground in a planned motion (its ankle is the base).
GROUND_POINTS = ("knee", "hip", "shoulder", "elbow", "hand")
#: The weights of a planned motion: supine -> standing's (Table 5.1).
PLANNING_WEIGHTS = BENCHMARKS["supine_to_standing"][3]


def posture(name: str, model=None, contact: ContactModel | None = None, foot: Foot | None = None) -> tuple:
    """The named posture (:data:`robot.postures.POSTURES`) nearest to its nominal one that can be
    held still on its own contacts, searched with ``contact`` and ``foot`` (the thesis's by
    default) on ``model`` (the closed-form humanoid by default), rad."""
    import robot
    from robot import postures

    if name not in postures.POSTURES:
        raise ValueError(f"unknown posture {name!r}; choose one of {', '.join(postures.POSTURES)}")
    model = model or robot.humanoid("closed_form")
    q, _ = postures.nearest_feasible(model, postures.nominal(name, model.params), postures.CONTACTS[name],
                                     ContactModel() if contact is None else contact, Foot() if foot is None else foot)
    return tuple(float(x) for x in q)


def planning_task(start, goal, model=None, weights: Weights = PLANNING_WEIGHTS, contact: ContactModel | None = None,
                  foot: Foot | None = None) -> Task:
    """A motion of the humanoid between two postures (names of :func:`posture`, or joint angles
    in rad) with every point of :data:`GROUND_POINTS` allowed to touch the ground, its feet
    (Section 3.6) and ``weights``: what ``getup plan`` solves."""
    contact = ContactModel() if contact is None else contact
    ends = [posture(e, model, contact, foot) if isinstance(e, str) else tuple(float(x) for x in e)
            for e in (start, goal)]
    names = [e if isinstance(e, str) else "posture" for e in (start, goal)]
    return Task(name=f"{names[0]}_to_{names[1]}", start=ends[0], goal=ends[1], contacts=GROUND_POINTS,
                costs=weights.terms(hand="hand"), constraints=(FootConstraint(Foot() if foot is None else foot),),
                contact=contact)


def foot_of(task: Task) -> Foot | None:
    """The feet of a task with a :class:`FootConstraint`, else None."""
    return next((t.foot for t in task.constraints if isinstance(t, FootConstraint)), None)


def with_foot(task: Task, **changes) -> Task:
    """``task`` with every :class:`FootConstraint`'s :class:`Foot` changed (``mu=0.8``: a plan
    that keeps the ankle's force inside a smaller friction cone than the floor's)."""
    if foot_of(task) is None:
        raise ValueError(f"task {task.name!r} has no feet to change")
    return _each_foot(task, lambda t: replace(t, foot=replace(t.foot, **changes)))


def with_foot_margin(task: Task, margin: float) -> Task:
    """``task`` with the centre of pressure of every :class:`FootConstraint` kept ``margin`` (m)
    inside the sole (a plan for a real foot); ``task`` itself if it has no feet."""
    if foot_of(task) is None:
        return task
    return _each_foot(task, lambda t: replace(t, margin=margin))


def _each_foot(task: Task, change) -> Task:
    """``task`` with ``change`` applied to every :class:`FootConstraint` of its constraints."""
    return replace(task, constraints=tuple(change(t) if isinstance(t, FootConstraint) else t for t in task.constraints))
