"""What a task a user names can be: an ``ocp.Task``, a built-in task's name or a task file.

The one place that turns it into a (Task, Model) pair (:func:`resolve`), for ``ocp.solve`` and
every subcommand of the command line, so that an unknown name gets one error everywhere; and
back, from a saved Result (:func:`load_result`) to the robot it was solved on (:func:`model_of`),
which a Result of a task file finds through the file it remembers (:func:`remember`).
"""

from __future__ import annotations

import os
from pathlib import Path

import robot
from ocp import task_file
from ocp.tasks import Task

#: The key of ``Result.options`` that holds the absolute path of a Result's task file.
TASK_FILE = "task_file"


def is_task_file(spec) -> bool:
    """Whether ``spec`` names a task file (a path ending in .toml)."""
    return isinstance(spec, (str, os.PathLike)) and Path(spec).suffix.lower() == ".toml"


def kind(spec) -> str:
    """``"task"`` (an ocp.Task), ``"builtin"`` (a built-in task's name) or ``"file"`` (a task
    file, not read yet); anything else raises the one error that lists what a task can be."""
    from ocp.humanoid import TASK_NAMES

    if isinstance(spec, Task):
        return "task"
    if is_task_file(spec):
        return "file"
    if isinstance(spec, str):
        if spec in TASK_NAMES:
            return "builtin"
        raise ValueError(f"unknown task {spec!r}; choose one of {', '.join(TASK_NAMES)} or give a .toml task file")
    raise ValueError(f"a task is an ocp.Task, a built-in task's name or a .toml task file, got {type(spec).__name__}")


def resolve(spec, backend: str = robot.DEFAULT_BACKEND, model: robot.Model | None = None) -> tuple[Task, robot.Model]:
    """(Task, Model) of ``spec``.

    Parameters
    ----------
    spec
        An :class:`ocp.Task` (on ``model``, else the humanoid of ``backend``), a built-in task's
        name (:data:`ocp.humanoid.TASK_NAMES`: the task of :func:`ocp.humanoid.humanoid_task` on
        ``model``, else the humanoid of ``backend``, its postures searched on that model) or the
        path of a ``.toml`` task file (its Task and robot, :func:`ocp.task_file.load`; ``backend``
        must be pinocchio).
    """
    what = kind(spec)
    if what == "file":
        if model is not None:
            raise ValueError(f"{spec}: a task file brings its own robot (its urdf); model= is for an ocp.Task")
        return task_file.load(spec, backend=backend)
    model = model or robot.humanoid(backend)
    if what == "builtin":  # its postures searched on the model it is solved on: no second model built
        from ocp.humanoid import humanoid_task

        spec = humanoid_task(spec, model=model)
    return spec, model


def remember(result, spec) -> None:
    """Record in ``result.options`` the task file ``spec`` it was solved from (absolute), so that
    :func:`model_of` rebuilds its robot; nothing for any other task."""
    if is_task_file(spec):
        result.options[TASK_FILE] = str(Path(spec).resolve())


def model_of(result) -> robot.Model:
    """The robot a saved Result was solved on: rebuilt from the task file it remembers, or the
    humanoid of its backend.

    Raises a ValueError when the task file is gone or now describes another robot, when a Result
    of another robot names no task file, or when the humanoid's URDF differs from the Result's.
    """
    path = result.options.get(TASK_FILE)
    if path is None:
        name = (result.model or {}).get("name", "humanoid")
        if name != "humanoid" or result.backend not in robot.BACKENDS:
            raise ValueError(f"the Result of {result.task!r} is of robot {name!r} (backend {result.backend!r}) and "
                             "names no task file to rebuild it from (only a Result of `getup solve FILE.toml` does): "
                             "pass its robot.Model as model=")
        model = robot.humanoid(result.backend)
        urdf = (result.model or {}).get("urdf")
        if urdf and model.urdf and urdf != model.urdf:
            raise ValueError(f"the Result of {result.task!r} was solved for another humanoid than "
                             f"robot.humanoid({result.backend!r}) (its URDF differs): pass its model=")
        return model
    if not Path(path).is_file():
        raise ValueError(f"the Result of {result.task!r} was solved from the task file {path}, which is not there "
                         "any more: put it back to rebuild the robot")
    _, model = task_file.load(path)
    if model.urdf != (result.model or {}).get("urdf") or tuple(model.point_names) != tuple(result.point_names):
        raise ValueError(f"the task file {path} of the Result of {result.task!r} now describes another robot (its URDF "
                         "or points changed since the solve)")
    return model


__all__ = ["TASK_FILE", "is_task_file", "kind", "model_of", "remember", "resolve"]
