"""What a task a user names can be: an ``ocp.Task``, a built-in task's name or a task file.

The one place that turns it into a (Task, Model) pair, for ``ocp.solve`` and every command line
subcommand, so an unknown name gets one error everywhere.
"""

from __future__ import annotations

import robot
from ocp.tasks import Task


def resolve(spec, backend: str = robot.DEFAULT_BACKEND, model: robot.Model | None = None) -> tuple[Task, robot.Model]:
    """(Task, Model) of ``spec``: a Task (on ``model``, else the humanoid of ``backend``) or the
    name of a built-in task (:data:`ocp.humanoid.TASK_NAMES`, on the humanoid)."""
    from ocp import humanoid

    if isinstance(spec, Task):
        return spec, model or robot.humanoid(backend)
    if isinstance(spec, str) and spec in humanoid.TASK_NAMES:
        return humanoid.humanoid_task(spec), model or robot.humanoid(backend)
    if isinstance(spec, str):
        raise ValueError(f"unknown task {spec!r}; choose one of {', '.join(humanoid.TASK_NAMES)}")
    raise ValueError(f"task must be an ocp.Task or a task's name, got {type(spec).__name__}")


__all__ = ["resolve"]
