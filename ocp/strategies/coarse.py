"""A cheaper problem first: the task on a coarse grid, or with a cheaper scheme, then the full
problem started from its solution.

:func:`coarse_start` solves on fewer intervals first. :func:`scheme_start` solves with another
scheme first: multiple shooting's dynamic phase starts from the midpoint rule's dynamic solution
(``dynamic_start_scheme``) rather than from its pseudo-static one: a motion of nearly the same
dynamics, from which the Radau IIA intervals take far fewer iterations (benchmarks/shooting.py).
That solution also shows where one Radau IIA step per 50 ms interval is too inaccurate: each
interval whose steps, from the solution's state and torques there, land further than the scheme's
``split_tol`` from CVODES is halved before the shooting starts (more shooting nodes where the
contacts make the motion fast; its solve took fewer iterations on three of the four tasks, and
put every interval within 1 mrad, benchmarks/shooting.py).

Coarse grids: on long grids the pseudo-static phase from the linear guess diverges (N = 2000; N = 1000
converges), so ``ocp.solve`` starts grids of more than :data:`ocp.problem.LONG_GRID` intervals
from a coarse solve on a tenth of them. There the full dynamics take the coarse motion and
torques only (:data:`FROM_COARSE`), their contact forces from the contact law along that motion:
the coarse grid's forces, interpolated, disagree with the law at the fine grid's states (it is
exponential in the height). At N = 2000 the closed-form backend then did not converge in 500
iterations; from the law's forces it converged in 278, Pinocchio's in 170 (254 from the
interpolated ones), both to the same optimum (benchmarks/long_grid.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ocp import fidelity
from ocp.inputs import Boundary, Guess, Values
from ocp.problem import LONG_GRID, Problem
from ocp.result import Result
from ocp.strategies.refine import resampled, split
from ocp.transcriptions.multiple_shooting import RADAU_STAGES

#: The blocks the full dynamics on a long grid take from the coarse solve (see the module).
FROM_COARSE = ("q", "v", "u")


def auto_intervals(problem: Problem) -> int | None:
    """The coarse grid ``ocp.solve(coarse="auto")`` uses: N // 10 on a uniform grid longer than
    :data:`LONG_GRID`, else None (no coarse start)."""
    task = problem.task
    return task.N // 10 if task.grid is None and task.N > LONG_GRID else None


def scheme_start(problem: Problem, scheme=None, values: Values | None = None, boundary: Boundary | None = None,
                 pseudo_static: bool = True) -> Result:
    """Solve ``problem``'s task with ``scheme`` (PS+D or D as ``pseudo_static`` says; None: the
    scheme's ``dynamic_start_scheme``), then ``problem`` (D) from its motion and torques.

    Intervals the scheme's integrator cannot take accurately from that solution are halved first
    (a scheme with a ``split_tol``; see the module); ``options["halved"]`` then says how many,
    of how many, and the largest error. Its phases lead the Result's phases (named
    ``<scheme>_...``); ``options["scheme_start"]`` is its name. A failed first solve is the answer,
    never a start.
    """
    scheme = getattr(problem.scheme, "dynamic_start_scheme", None) if scheme is None else scheme
    if scheme is None:
        raise ValueError(f"the {problem.scheme.name} scheme names no scheme to start its dynamic phase from: "
                         "give one")
    cheap = problem.for_task(problem.task, transcription=scheme)
    first = cheap.solve(values, boundary, pseudo_static=pseudo_static)
    if not first.success:
        return first
    problem, halved = _halved(problem, first)
    start = first if halved is None else resampled(first, problem.task_with(values, boundary))
    guess = Guess(blocks={name: getattr(start, name) for name in FROM_COARSE})
    result = problem.solve(values, boundary, guess, pseudo_static=False)
    name = cheap.scheme.name
    result.phases[:0] = [replace(ph, name=f"{name}_{ph.name}") for ph in first.phases]
    result.options["scheme_start"] = name
    if halved is not None:
        result.options["halved"] = halved
    return result


def _halved(problem: Problem, start: Result) -> tuple[Problem, dict | None]:
    """``problem`` on its grid with every interval halved whose integrator steps, run from
    ``start``'s state and torques there, miss CVODES by more than the scheme's ``split_tol``
    (multiple shooting's Radau IIA: :func:`ocp.fidelity.radau_errors`), and what was halved
    ({tol, intervals, halved, largest_error}); ``problem`` and None when nothing is."""
    scheme, task = problem.scheme, problem.task
    tol = getattr(scheme, "split_tol", None)
    if tol is None:
        return problem, None
    errors = fidelity.radau_errors(start, problem.model, steps=scheme.substeps, stages=RADAU_STAGES)
    if not np.any(errors > tol):
        return problem, None
    grid = split(task.nodes, errors, tol, most=2)  # halves (more pieces were tried: no faster)
    finer = task.with_options(N=grid.size - 1, grid=grid)
    return problem.for_task(finer), {"tol": tol, "intervals": task.N, "halved": int(np.sum(errors > tol)),
                                     "largest_error": float(errors.max())}


def coarse_start(problem: Problem, intervals: int, values: Values | None = None, boundary: Boundary | None = None,
                 pseudo_static: bool = True) -> Result:
    """Solve ``problem``'s task on ``intervals`` uniform intervals (PS+D or D as
    ``pseudo_static`` says), then ``problem`` (D) from that solution sampled onto its grid.

    The coarse phases lead the Result's phases (named ``coarse_...``); ``options["coarse"]`` is
    the coarse grid and ``options["from_coarse"]`` the blocks the fine solve started from. A
    failed coarse solve is the answer, never a start.
    """
    N = problem.task.N
    if isinstance(intervals, bool) or not isinstance(intervals, (int, np.integer)) or not 0 < intervals < N:
        raise ValueError(f"coarse must be a number of intervals between 1 and N - 1 = {N - 1}, got {intervals!r}")
    boundary = boundary or Boundary()
    if boundary.moving:
        raise ValueError(f"a coarse start takes ends at rest: it does not take {', '.join(boundary.moving)}")
    rough = problem.for_task(problem.task.with_options(N=int(intervals), grid=None))
    first = rough.solve(values, boundary, pseudo_static=pseudo_static)
    if not first.success:
        return first
    guess = resampled(first, problem.task_with(values, boundary)).blocks()
    taken = [name for name in guess if N <= LONG_GRID or name in FROM_COARSE]
    result = problem.solve(values, boundary, Guess(blocks={name: guess[name] for name in taken}), pseudo_static=False)
    result.phases[:0] = [replace(ph, name=f"coarse_{ph.name}") for ph in first.phases]
    result.options["coarse"] = int(intervals)
    result.options["from_coarse"] = taken
    return result


__all__ = ["FROM_COARSE", "auto_intervals", "coarse_start", "scheme_start"]
