"""Multistart: one task solved from many seeded, perturbed initial guesses; its distinct optima.

Run k starts from :func:`ocp.explore.sweeps.perturbed_guess` with seed ``[seed, k]`` (the straight line
from start to goal bent by random smooth modes of ``scale`` rad); the runs are a sweep
(:func:`ocp.explore.sweeps.sweep`), so they run on Dask and resume like one. The converged runs are then
grouped: two solutions are the same local optimum when their total costs agree within
``cost_tol`` (relative) and their joint angles within ``motion_tol`` rad (root mean square over
every node and joint); each group is one optimum, represented by its cheapest run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ocp.explore.sweeps import sweep

COST_TOL = 1e-3  # relative cost difference within one optimum
MOTION_TOL = 0.02  # rad, RMS joint-angle difference within one optimum


@dataclass
class Optimum:
    """One distinct local optimum: its cheapest run, the runs that reached it, its cost."""

    run: str
    members: list[str]
    cost: float
    result_path: Path

    def result(self):
        from ocp.result import Result

        return Result.load(self.result_path)


def seeds(seed: int, n: int) -> list[list[int]]:
    """The seeds of the n runs: [seed, k] (numpy's SeedSequence keeps the streams independent)."""
    return [[int(seed), k] for k in range(n)]


def group_optima(results: dict, cost_tol: float = COST_TOL, motion_tol: float = MOTION_TOL) -> list[list[str]]:
    """Group {run id: Result} into optima, cheapest first; each group's first run is its cheapest."""
    order = sorted(results, key=lambda k: results[k].total_cost)
    groups: list[list[str]] = []
    for k in order:
        r = results[k]
        cost = r.total_cost
        for group in groups:
            rep = results[group[0]]
            rep_cost = rep.total_cost
            same_cost = abs(cost - rep_cost) <= cost_tol * max(abs(rep_cost), 1e-12)
            if same_cost and float(np.sqrt(np.mean((r.q - rep.q) ** 2))) <= motion_tol:
                group.append(k)
                break
        else:
            groups.append([k])
    return groups


def multistart(task, n: int = 16, seed: int = 0, scale: float = 0.3, out=None, base: dict | None = None,
               cost_tol: float = COST_TOL, motion_tol: float = MOTION_TOL, scheduler: str | None = None,
               workers: int | None = None, resume: bool = False, progress: bool = True,
               client=None, model=None) -> tuple[list[Optimum], list[dict]]:
    """Solve ``task`` from ``n`` perturbed guesses and return its distinct optima and every row.

    Parameters
    ----------
    task
        A benchmark name or an :class:`ocp.Task`.
    n, seed, scale
        Number of starts, the seed of their perturbations, the perturbations' size (rad).
    out
        The sweep's folder.
    base
        Settings of every run (N, mode, backend ...; default PS+D, pinocchio).
    model
        The robot.Model of a Task of your own (:func:`ocp.explore.sweeps.sweep`).
    cost_tol, motion_tol
        When two solutions are the same optimum (see the module).

    Returns
    -------
    optima, rows
        The optima, cheapest first, and the sweep's rows (failed runs included).
    """
    if not isinstance(n, int) or n < 1:
        raise ValueError(f"multistart needs n >= 1 starts, got {n!r}")
    if not scale >= 0:
        raise ValueError(f"scale must be a non-negative angle in rad, got {scale!r}")
    if out is None:
        raise ValueError("multistart needs an output folder (out=...)")
    from ocp.result import Result

    runs = [{"perturb": {"seed": s, "scale": float(scale)}} for s in seeds(seed, n)]
    rows = sweep(task, out=out, runs=runs, base=base, scheduler=scheduler, workers=workers, resume=resume,
                 progress=progress, client=client, model=model)
    results = {r["run"]: Result.load(Path(out) / r["result"]) for r in rows if r.get("success")}
    groups = group_optima(results, cost_tol, motion_tol)
    optima = [Optimum(g[0], g, results[g[0]].total_cost, Path(out) / "runs" / g[0]) for g in groups]
    return optima, rows


__all__ = ["COST_TOL", "MOTION_TOL", "Optimum", "group_optima", "multistart", "seeds"]
