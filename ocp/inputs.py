"""What one solve of a built :class:`~ocp.problem.Problem` takes, in three objects.

- :class:`Values`: new numbers for the NLP's parameters (weights, contact law, term parameters,
  horizon, clock, budgets), which rebuild nothing.
- :class:`Boundary`: where the motion starts and ends (postures, velocities, the node the goal is
  reached at) and the joint bounds, which are the NLP's variable bounds.
- :class:`Guess`: where Ipopt starts: a previous solution's blocks, or a primal-dual point.

Each checks its own fields when made; a None field keeps the task's value (or the scheme's own
guess). Like rockit's ``set_value``/``set_initial`` before ``solve()``, and Crocoddyl's solvers,
whose ``solve`` takes a guess only: strategies that solve several times live outside
(:mod:`ocp.strategies`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from ocp.result import Result
from robot.checks import positive, vector
from robot.contact import ContactModel


@dataclass(frozen=True)
class Values:
    """New numbers for a built Problem's parameters; None keeps the task's.

    Attributes
    ----------
    weights
        {cost term name: weight}, or an object with ``as_mapping()`` (:class:`ocp.humanoid.Weights`).
    contact
        The smooth contact law's parameters.
    terms
        {term name: {field: value}}: new parameters of named terms, e.g. the humanoid's feet
        ``{"foot": {"foot": Foot(a01=0.04)}}``; only fields that are NLP parameters.
    T
        Horizon, s.
    clock
        (s0, scale): the time-varying terms read s0 + scale t / T (a re-plan over part of a task,
        :mod:`ocp.mpc`); for a scheme built with ``clock=True``.
    budgets
        One :class:`ocp.budget.Budget` per budget row the Problem was built with (``budget_rows``).
    """

    weights: object = None
    contact: ContactModel | None = None
    terms: Mapping | None = None
    T: float | None = None
    clock: tuple[float, float] | None = None
    budgets: tuple | None = None

    def __post_init__(self) -> None:
        if self.weights is not None and not (isinstance(self.weights, Mapping) or hasattr(self.weights, "as_mapping")):
            raise ValueError(f"Values.weights must be a mapping {{term: weight}} or have as_mapping(), "
                             f"got {type(self.weights).__name__}")
        if self.contact is not None and not isinstance(self.contact, ContactModel):
            raise ValueError(f"Values.contact must be a robot.contact.ContactModel, got {type(self.contact).__name__}")
        if self.terms is not None:
            if not isinstance(self.terms, Mapping) or not all(isinstance(v, Mapping) for v in self.terms.values()):
                raise ValueError(f"Values.terms must map term names to {{field: value}}, got {self.terms!r}")
        if self.T is not None:
            object.__setattr__(self, "T", positive("Values.T", self.T))
        if self.clock is not None:
            clock = tuple(float(c) for c in self.clock)
            if len(clock) != 2 or not all(math.isfinite(c) for c in clock):
                raise ValueError(f"Values.clock must be two finite numbers (s0, scale), got {self.clock!r}")
            object.__setattr__(self, "clock", clock)
        if self.budgets is not None:
            object.__setattr__(self, "budgets", tuple(self.budgets))


@dataclass(frozen=True)
class Boundary:
    """Where the motion starts and ends, and the joint bounds; None keeps the task's.

    Attributes
    ----------
    start, goal
        Joint positions (nq,), rad (m for a prismatic joint).
    start_velocity, goal_velocity
        A start and a goal that are not at rest (nq,), rad/s; None: at rest. For schemes whose
        bounds take them (the midpoint rule).
    goal_node
        The node the goal is reached at and held to the last node (re-planning), or None: the last.
    q_lower, q_upper
        Joint bounds (nq,) replacing the task's.
    """

    start: tuple | None = None
    goal: tuple | None = None
    start_velocity: tuple | None = None
    goal_velocity: tuple | None = None
    goal_node: int | None = None
    q_lower: tuple | None = None
    q_upper: tuple | None = None

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or f.name == "goal_node":
                continue
            # infinite joint bounds are allowed (a continuous joint), nothing else is
            finite = np.asarray(value, dtype=float) if f.name.startswith("q_") else None
            if finite is not None and np.any(np.isnan(finite)):
                raise ValueError(f"Boundary.{f.name} must not hold NaN, got {list(finite)}")
            checked = tuple(finite) if finite is not None else vector(f"Boundary.{f.name}", value)
            object.__setattr__(self, f.name, checked)
        node = self.goal_node
        if node is not None:
            if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or node < 1:
                raise ValueError(f"Boundary.goal_node must be a node number >= 1, got {self.goal_node!r}")
            object.__setattr__(self, "goal_node", int(self.goal_node))

    @property
    def moving(self) -> dict:
        """The fields that make the ends move: start_velocity, goal_velocity, goal_node (given ones)."""
        return {k: getattr(self, k) for k in ("start_velocity", "goal_velocity", "goal_node")
                if getattr(self, k) is not None}


@dataclass(frozen=True)
class Guess:
    """Where Ipopt starts; empty: the scheme's own guess (Section 4.1.4).

    Attributes
    ----------
    blocks
        A previous :class:`~ocp.result.Result` or a dict of its blocks ("q" (N + 1, nq) at least,
        "v", "u", "forces"): the blocks the layout has are taken, the rest guessed.
    iterate
        {"x", "lam_x", "lam_g"}: the dynamic phase's primal-dual start (flat vectors of the
        Problem's dynamic NLP, e.g. a previous solve's shifted ``result.iterate``), with the
        warm-start settings of :data:`ocp.problem.WARM_START`.
    """

    blocks: object = None
    iterate: Mapping | None = None

    def __post_init__(self) -> None:
        if self.blocks is not None:
            if not isinstance(self.blocks, (Result, Mapping)):
                raise ValueError(f"Guess.blocks must be a Result, a dict of blocks or None, "
                                 f"got {type(self.blocks).__name__}")
            blocks = self.blocks.blocks() if isinstance(self.blocks, Result) else dict(self.blocks)
            if np.ndim(blocks.get("q")) != 2:
                raise ValueError("Guess.blocks must hold the joint angles 'q', shape (N + 1, nq)")
            object.__setattr__(self, "blocks", blocks)
        if self.iterate is not None:
            missing = [k for k in ("x", "lam_x", "lam_g") if k not in self.iterate]
            if missing:
                raise ValueError(f"Guess.iterate must hold x, lam_x and lam_g; it lacks {', '.join(missing)}")

    @property
    def empty(self) -> bool:
        return self.blocks is None and self.iterate is None


def of_task(task) -> tuple[Values, Boundary]:
    """Every value of ``task`` as Values and a Boundary: what solves a built Problem of the same
    structure on ``task`` (a sweep's run, whose task differs from the built one in numbers only)."""
    terms = {t.name: {f.name: getattr(t, f.name) for f in fields(t) if f.name != "name"} for t in task.constraints}
    values = Values(weights=task.weights, contact=task.contact, terms=terms or None, T=task.T)
    return values, Boundary(start=task.start, goal=task.goal, q_lower=task.q_lower, q_upper=task.q_upper)


__all__ = ["Boundary", "Guess", "Values", "of_task"]
