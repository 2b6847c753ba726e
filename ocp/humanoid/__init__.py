"""The thesis's humanoid as an application of the core: its four tasks, its feet as a constraint
term and its weights (:mod:`ocp.humanoid.tasks`); the thesis's studies (:mod:`ocp.humanoid.studies`)."""

from ocp.humanoid.tasks import (BENCHMARKS, GROUND_POINTS, TASK_NAMES, FootConstraint, Weights, foot_of, humanoid_task,
                                planning_task, posture, with_foot, with_foot_margin)

__all__ = ["BENCHMARKS", "GROUND_POINTS", "TASK_NAMES", "FootConstraint", "Weights", "foot_of", "humanoid_task",
           "planning_task", "posture", "with_foot", "with_foot_margin"]
