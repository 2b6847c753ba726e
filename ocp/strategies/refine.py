"""Mesh refinement: split the intervals the dynamics do not reproduce, and solve again.

After each solve the fidelity check (:mod:`ocp.fidelity`) re-integrates every interval with
CVODES; an interval whose angle error is above ``tol`` is split into pieces small enough for
the scheme's local error (O(h^3) for the midpoint rule) to fall below it, the previous solution
is sampled onto the new grid and the dynamic phase is solved from there. This stops when every
interval is within ``tol`` or when the next grid would pass ``max_intervals`` or ``max_rounds``:
then the Result says so in its validation, never silently.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ocp import fidelity
from ocp.inputs import Boundary, Guess, Values
from ocp.problem import Problem
from ocp.result import Result

ORDER = 3  # the local error of one midpoint step falls like h^3
#: Ipopt's push of the start into its bounds, on the finer grids: a solution sampled onto them
#: has joints on their limits, and the default push (1e-2 of the bound) moved an elbow on its
#: limit of 2 pi by 0.06 rad, where multiple shooting's stages had no solution (NaN at the start).
START_PUSH = {"bound_push": 1e-6, "bound_frac": 1e-6}


def split(nodes: np.ndarray, errors: np.ndarray, tol: float, most: int = 4) -> np.ndarray:
    """New node fractions: each interval with an error above ``tol`` cut into equal pieces, as
    many as its error asks for (at most ``most``)."""
    out = [nodes[:1]]
    for i, error in enumerate(errors):
        pieces = 1
        if not math.isfinite(error):
            pieces = most
        elif error > tol:
            pieces = min(most, max(2, math.ceil((error / tol) ** (1 / ORDER))))
        out.append(np.linspace(nodes[i], nodes[i + 1], pieces + 1)[1:])
    grid = np.concatenate(out)
    grid[-1] = 1.0
    return grid


def resampled(result: Result, task) -> Result:
    """``result`` moved onto ``task``'s grid by its own interpolation, to start a solve from."""
    t = task.T * task.nodes
    scheme = result.transcription
    at_nodes = result.sample(t, names=("q", "v", "points"))
    u = result.sample(scheme.times(result._grid("u"), t), names=("u",))["u"]
    forces = result.sample(scheme.times(result._grid("forces"), t), names=("forces",))["forces"]
    return replace(result, t=t, q=at_nodes["q"], v=at_nodes["v"], points=at_nodes["points"], u=u, forces=forces,
                   base_reaction=np.zeros((task.N, 2)), constraints={})  # not a start's blocks


def refine(problem: Problem, tol: float, values: Values | None = None, boundary: Boundary | None = None,
           guess: Guess | None = None, pseudo_static: bool = True, warm_start: bool = False,
           max_intervals: int = 1000, max_rounds: int = 8, log=None) -> Result:
    """Solve ``problem``, then refine its grid until every interval's re-integration error is
    within ``tol`` (rad); each finer grid's dynamics start from the previous solution.

    Returns the last Result; its ``validation["refinement"]`` lists each round (intervals,
    largest error, iterations, seconds) and says whether ``tol`` was reached and, if not, why;
    ``validation["fidelity"]`` is the last round's fidelity check.
    """
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ValueError(f"refine tolerance must be a positive number of radians, got {tol!r}")
    if problem.budget_rows:
        raise ValueError("refine does not take budgets: refine without them, or solve the refined task")
    boundary = boundary or Boundary()
    if boundary.moving or (guess is not None and guess.iterate is not None):
        raise ValueError("refine does not take start_velocity, goal_velocity, goal_node or an iterate")
    t0 = time.perf_counter()
    result = problem.solve(values, boundary, guess, pseudo_static=pseudo_static, warm_start=warm_start)
    task, rounds, reason = result.definition, [], None
    for k in range(max_rounds + 1):
        report = fidelity.check(result, problem.model)
        errors = np.array([math.inf if e is None else e for e in report["angle_errors"]])
        rounds.append({"intervals": task.N, "max_angle_error": report["max_angle_error"],
                       "p90_angle_error": report["p90_angle_error"], "iterations": result.iterations,
                       "seconds": time.perf_counter() - t0, "success": result.success})
        if log:
            log(f"refinement round {k}: {task.N} intervals, largest error {1000 * report['max_angle_error']:.2f} mrad")
        if not result.success:
            reason = f"the solve on {task.N} intervals failed ({result.failure})"
            break
        if np.all(errors <= tol):
            break
        if k == max_rounds:
            reason = f"{max_rounds} rounds were not enough"
            break
        nodes = split(task.nodes, errors, tol)
        if len(nodes) - 1 > max_intervals:
            reason = f"the next grid would have {len(nodes) - 1} intervals, more than max_intervals = {max_intervals}"
            break
        task = task.with_options(N=len(nodes) - 1, grid=tuple(nodes))
        # the solved task carries the values: the finer grid's Problem takes them as its own
        result = problem.for_task(task, ipopt=START_PUSH).solve(guess=Guess(blocks=resampled(result, task)),
                                                                pseudo_static=False)
    result.validation["fidelity"] = report
    result.validation["refinement"] = {"tol": tol, "reached": reason is None, "reason": reason, "rounds": rounds}
    if reason is not None:
        result.validation.setdefault("notes", []).append(f"refinement to {1000 * tol:g} mrad stopped: {reason}")
        result.validation["ok"] = False
    return result


__all__ = ["refine", "resampled", "split"]
