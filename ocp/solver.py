"""``ocp.solve``: the one-call shortcut over a :class:`~ocp.problem.Problem`."""

from __future__ import annotations

import robot
from ocp.problem import IPOPT_DEFAULTS, WARM_START, Problem
from ocp.result import Result
from ocp.tasks import Task


def solve(
    task: str | Task,
    backend: str = robot.DEFAULT_BACKEND,
    contacts: str = "augmented",
    inactive: str = "minimal",
    pseudo_static: bool = True,
    N: int | None = None,
    T: float | None = None,
    weights=None,
    contact=None,
    model: robot.Model | None = None,
    verbose: bool = False,
    ipopt: dict | None = None,
    compiled: bool = True,
    parallel: int = 1,
    warm_start: bool = False,
    transcription="midpoint",
    fidelity: bool = True,
    refine: float | None = None,
    max_intervals: int = 1000,
    coarse: int | str | None = "auto",
    **task_changes,
) -> Result:
    """Solve ``task`` (a benchmark name or a :class:`~ocp.tasks.Task`) and return a Result.

    The same as ``Problem(task, ...).solve(...)``; a problem of a structure already built in
    this process is not built again. ``N`` and other ``task_changes`` (``q_lower=...``) change
    the task before building; ``T``, ``weights`` ({term: weight} or
    :class:`ocp.humanoid.Weights`) and ``contact`` (a :class:`robot.contact.ContactModel`) are
    parameters of the solve. See :class:`~ocp.problem.Problem` for the other arguments.
    """
    if isinstance(task, str):
        from ocp.humanoid import humanoid_task

        task = humanoid_task(task)
    if not isinstance(task, Task):
        raise ValueError(f"task must be a task name or an ocp.Task, got {type(task).__name__}")
    if N is not None:
        task_changes["N"] = N
    if task_changes:
        task = task.with_options(**task_changes)
    problem = Problem(task, backend=backend, transcription=transcription, contacts=contacts, inactive=inactive,
                      model=model, compiled=compiled, parallel=parallel, ipopt=ipopt, verbose=verbose)
    return problem.solve(weights=weights, contact=contact, T=T, warm_start=warm_start, pseudo_static=pseudo_static,
                         fidelity=fidelity, refine=refine, max_intervals=max_intervals, coarse=coarse)


__all__ = ["IPOPT_DEFAULTS", "WARM_START", "solve"]
