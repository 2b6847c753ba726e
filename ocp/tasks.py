"""Tasks as plain data, and the four benchmark tasks of the thesis (Sections 4.2.1 to 4.2.4)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class Weights:
    """Cost weights of Section 4.1.2.

    Attributes
    ----------
    u
        Diagonal of W_u, one per joint, on the torques (1/(N^2 m^2 s) so that L_u is a number).
    qd, qdd
        W_qd on the velocities and W_qdd on the accelerations.
    hand
        W_H on the squared hand height, relaxed by (1 - t/T).
    """

    u: tuple[float, ...]
    qd: float
    qdd: float
    hand: float = 0.0

    def __post_init__(self) -> None:
        values = np.array([*self.u, self.qd, self.qdd, self.hand], dtype=float)
        if not np.all(np.isfinite(values)):
            raise ValueError(f"cost weights must be finite, got {self._described()}")
        if np.any(values < 0):
            raise ValueError(f"cost weights must be non-negative, got {self._described()}")

    def _described(self) -> str:
        return f"W_u={self.u}, W_qd={self.qd}, W_qdd={self.qdd}, W_H={self.hand}"


@dataclass(frozen=True)
class ContactModel:
    """Parameters of the smooth contact of Section 3.4 (N, N/m, -, m/s)."""

    F0: float = 400.0
    kappa: float = 5.0e4
    mu: float = 1.0
    xdot_ref: float = 0.05

    def __post_init__(self) -> None:
        for name in ("F0", "kappa", "mu", "xdot_ref"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"contact parameter {name} must be finite and positive, got {value}")


@dataclass(frozen=True)
class Foot:
    """The removed feet of Section 3.6: foot lengths ahead of and behind the hinge (m), friction."""

    a01: float = 0.200
    a02: float = 0.058
    mu: float = 1.0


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
    weights
        Cost weights.
    hand
        Point whose height L_yH penalises, or None.
    contact
        Smooth contact parameters.
    foot
        Foot constraints at the base hinge, or None for a robot without feet.
    N, T
        Collocation intervals and horizon (s).
    q_lower, q_upper
        Joint bounds (rad) replacing the model's, or None to use the model's.
    ground
        Whether there is a ground at y = 0 (its penetration is then reported).
    """

    name: str
    start: tuple[float, ...]
    goal: tuple[float, ...]
    contacts: tuple[str, ...]
    weights: Weights
    hand: str | None = "hand"
    contact: ContactModel = field(default_factory=ContactModel)
    foot: Foot | None = field(default_factory=Foot)
    N: int = 100
    T: float = 5.0
    q_lower: tuple[float, ...] | None = None
    q_upper: tuple[float, ...] | None = None
    ground: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.N, (int, np.integer)) or self.N < 1:
            raise ValueError(f"N must be a positive integer, got {self.N!r}")
        if not math.isfinite(self.T) or self.T <= 0:
            raise ValueError(f"T must be a positive number of seconds, got {self.T!r}")
        if len(self.start) != len(self.goal):
            raise ValueError(f"start has {len(self.start)} angles but goal has {len(self.goal)}")
        if len(self.weights.u) != len(self.start):
            raise ValueError(f"W_u has {len(self.weights.u)} entries for {len(self.start)} joints")
        for label, q in (("start", self.start), ("goal", self.goal)):
            if not np.all(np.isfinite(q)):
                raise ValueError(f"{label} posture must be finite, got {q}")

    def with_options(self, **changes) -> "Task":
        """A copy with some fields changed (``N``, ``T``, ``weights``, ``contact`` ...)."""
        return replace(self, **changes)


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


def humanoid_task(name: str, params=None, model=None) -> Task:
    """One of the four benchmark tasks, starting and ending at the nearest feasible postures.

    The postures are searched with the closed-form backend (both backends agree to 1e-12) and the
    task's active contacts.
    """
    import robot
    from robot import postures

    if name not in BENCHMARKS:
        raise ValueError(f"unknown task {name!r}; choose one of {', '.join(TASK_NAMES)}")
    start_name, goal_name, contacts, weights = BENCHMARKS[name]
    model = model or robot.humanoid("closed_form", params)
    p = model.params
    ends = []
    for posture in (start_name, goal_name):
        q, _ = postures.nearest_feasible(model, postures.nominal(posture, p), contacts)
        ends.append(tuple(float(x) for x in q))
    return Task(
        name=name,
        start=ends[0],
        goal=ends[1],
        contacts=contacts,
        weights=weights,
        contact=ContactModel(F0=p.F0, kappa=p.kappa, mu=p.mu, xdot_ref=p.xdot_ref),
        foot=Foot(a01=p.a01, a02=p.a02, mu=p.mu),
    )
