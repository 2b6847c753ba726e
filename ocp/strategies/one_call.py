"""``ocp.solve``: the one-call path over a :class:`~ocp.problem.Problem` and its strategies."""

from __future__ import annotations

import robot
from ocp import fidelity as checking
from ocp.inputs import Values
from ocp.problem import Problem
from ocp.result import Result
from ocp.strategies.coarse import auto_intervals, coarse_start, scheme_start
from ocp.strategies.refine import refine as refined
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
    solver: str = "ipopt",
    fatrop: dict | None = None,
    compiled: bool = True,
    parallel: int | None = None,
    warm_start: bool = False,
    transcription="midpoint",
    fidelity: bool = True,
    refine: float | None = None,
    max_intervals: int = 1000,
    coarse: int | str | None = "auto",
    start_scheme: str | None = "auto",
    **task_changes,
) -> Result:
    """Solve ``task`` and return a Result: the common case in one call.

    ``task`` is an :class:`~ocp.tasks.Task` (on ``model``, or the humanoid of ``backend``), a
    built-in task's name or a TOML task file (:mod:`ocp.catalog`). ``N`` and other
    ``task_changes`` (``q_lower=...``) change the task before building; ``T``, ``weights``
    ({term: weight} or :class:`ocp.humanoid.Weights`) and ``contact`` (a
    :class:`robot.contact.ContactModel`) are the solve's :class:`~ocp.inputs.Values`. A problem
    of a structure already built in this process is not built again. Then, in order:

    - ``coarse``: intervals of a coarse grid solved first (:func:`ocp.strategies.coarse.coarse_start`);
      "auto" (default): N // 10 on a uniform grid of more than :data:`ocp.problem.LONG_GRID`
      intervals unless ``refine`` or ``warm_start`` is given; None: none.
    - ``start_scheme``: a scheme whose solution (PS+D or D as ``pseudo_static`` says) starts
      the dynamic phase (:func:`ocp.strategies.coarse.scheme_start`; multiple shooting's Radau IIA
      intervals that its steps take inaccurately from that solution are halved first:
      ``MultipleShooting(split_tol=...)``); "auto" (default): the scheme's
      ``dynamic_start_scheme`` (multiple shooting's: the midpoint rule) unless
      ``coarse``, ``refine`` or ``warm_start`` is given; None: none.
    - ``refine``: refine the grid until every interval re-integrates within this many radians,
      on at most ``max_intervals`` (:func:`ocp.strategies.refine.refine`).
    - ``fidelity``: re-integrate the intervals with CVODES (:func:`ocp.fidelity.check`) into
      ``validation["fidelity"]``.

    See :class:`~ocp.problem.Problem` for the other arguments.
    """
    from ocp import catalog  # the humanoid's names and task files

    spec = task
    task, model = catalog.resolve(spec, backend=backend, model=model)
    if N is not None:
        task_changes["N"] = N
    if task_changes:
        task = task.with_options(**task_changes)
    problem = Problem(task, model, transcription=transcription, contacts=contacts, inactive=inactive,
                      compiled=compiled, parallel=parallel, ipopt=ipopt, verbose=verbose, solver=solver, fatrop=fatrop)
    values = Values(weights=weights, contact=contact, T=T)
    chosen = start_scheme not in ("auto", None)  # a start the user named: the auto coarse start yields to it
    if coarse == "auto":
        coarse = None if refine is not None or warm_start or chosen else auto_intervals(problem)
    if coarse is not None and (refine is not None or warm_start):
        raise ValueError("coarse starts the full dynamics from a coarse solve: it takes neither refine nor warm_start")
    if start_scheme == "auto":
        start_scheme = (None if coarse is not None or refine is not None or warm_start
                        else getattr(problem.scheme, "dynamic_start_scheme", None))
    elif chosen and (coarse is not None or refine is not None or warm_start):
        raise ValueError("start_scheme starts the full dynamics from another scheme's solve: it takes neither "
                         "coarse, refine nor warm_start")
    if refine is not None:
        result = refined(problem, refine, values, pseudo_static=pseudo_static, warm_start=warm_start,
                         max_intervals=max_intervals, log=print if verbose else None)
    elif coarse is not None:
        result = coarse_start(problem, coarse, values, pseudo_static=pseudo_static)
    elif start_scheme is not None:
        result = scheme_start(problem, start_scheme, values, pseudo_static=pseudo_static)
    else:
        result = problem.solve(values, pseudo_static=pseudo_static, warm_start=warm_start)
    if fidelity and refine is None:  # refinement checked its last round already
        result.validation["fidelity"] = checking.check(result, model)
    catalog.remember(result, spec)  # a task file's Result rebuilds its robot from it
    return result


__all__ = ["solve"]
