"""Pareto fronts between cost terms: weighted sums and the epsilon-constraint method.

For terms a, b (and c) of a task, the objectives are f_i = J_i + rho R: J_i the term with its
reference weight (the task's), R the task's other terms with theirs, rho = ``rest`` (the other
terms are kept, scaled by rho, in every objective, so the weighted sum of the f_i with weights
adding to 1 is sum_i alpha_i J_i + rho R).

- Weighted sums: minimise sum_i alpha_i f_i over a grid of alpha on the simplex (end points
  included). They reach only the convex part of the front.
- epsilon-constraint: minimise f_a subject to f_i <= eps_i for the others, a true bound on the
  horizon's total (an :class:`ocp.budget.Budget`, a global row of the NLP), eps spread between
  the weighted-sum anchors. Each run starts from the weighted-sum solution nearest its bound and
  solves the full dynamics (D) from it.

Every run measures every f_i exactly (each objective is a budget row; the unbounded ones only
measure), so the front's points are the NLP's own totals. Non-dominated filtering keeps the
front; a point of it above the lower convex hull of the front is one no weighted sum can reach,
and the front is non-convex there.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ocp.explore.sweeps import sweep

HULL_TOL = 1e-3  # relative height above the convex hull that makes a point unsupported


@dataclass
class Front:
    """The runs of a Pareto study and their objectives.

    Attributes
    ----------
    terms
        The cost terms (objective i is f_i, see the module).
    rows
        Every run's row (``method`` "weighted" or "epsilon", ``alpha`` or ``eps``, ``f`` the
        objectives, ``success``, ``result`` its saved folder).
    f
        (n, m) objectives of the successful runs, in the order of ``points``.
    points
        Indices into ``rows`` of the successful runs.
    front
        Boolean (n,): non-dominated among the successful runs.
    supported
        Boolean (n,): on the lower convex hull of the front (reachable by a weighted sum); only
        for two terms.
    """

    terms: tuple[str, ...]
    rows: list[dict]
    out: Path
    f: np.ndarray = field(default=None)
    points: list[int] = field(default_factory=list)
    front: np.ndarray = field(default=None)
    supported: np.ndarray = field(default=None)

    @property
    def nonconvex(self) -> bool:
        """True when a front point is not on the convex hull: weighted sums cannot reach it."""
        return bool(np.any(self.front & ~self.supported)) if self.supported is not None else False

    def method(self, k: int) -> str:
        return self.rows[self.points[k]]["method"]

    def result(self, k: int):
        from ocp.result import Result

        return Result.load(self.out / self.rows[self.points[k]]["sweep"] / self.rows[self.points[k]]["result"])


def non_dominated(f) -> np.ndarray:
    """Boolean mask of the rows of ``f`` (n, m), all objectives minimised, that no other row
    dominates (no worse in every objective and better in one); duplicates are both kept."""
    f = np.asarray(f, dtype=float)
    keep = np.ones(len(f), dtype=bool)
    for i in range(len(f)):
        worse = np.all(f <= f[i], axis=1) & np.any(f < f[i], axis=1)
        keep[i] = not worse.any()
    return keep


def lower_hull(f: np.ndarray) -> np.ndarray:
    """Indices of the 2-D points ``f`` on their lower-left convex hull (Andrew's monotone chain),
    ordered by the first objective."""
    order = np.lexsort((f[:, 1], f[:, 0]))
    hull: list[int] = []
    for i in order:
        while len(hull) >= 2:
            (x1, y1), (x2, y2), (x3, y3) = f[hull[-2]], f[hull[-1]], f[i]
            if (x2 - x1) * (y3 - y1) - (y2 - y1) * (x3 - x1) <= 0:  # not a left turn: drop the middle
                hull.pop()
            else:
                break
        hull.append(int(i))
    # Keep the part that faces the origin: from the lowest-f_a point to the lowest-f_b one.
    low = int(np.argmin([f[i, 1] for i in hull]))
    return np.array(hull[:low + 1])


def supported(f: np.ndarray, tol: float = HULL_TOL) -> np.ndarray:
    """Boolean mask of 2-D front points on (within ``tol``, relative) the lower convex hull."""
    hull = lower_hull(f)
    xs, ys = f[hull, 0], f[hull, 1]
    scale = np.ptp(f[:, 1]) or 1.0
    out = np.zeros(len(f), dtype=bool)
    for k, (x, y) in enumerate(f):
        if x < xs[0] or x > xs[-1]:
            continue
        out[k] = y <= np.interp(x, xs, ys) + tol * scale
    return out


def objectives(task, terms, rest: float) -> list[dict]:
    """Each objective's weights {term: weight}: its term and ``rest`` times the others."""
    weights = task.weights
    unknown = [t for t in terms if t not in weights]
    if unknown or len(set(terms)) != len(terms) or not 2 <= len(terms) <= 3:
        raise ValueError(f"a Pareto front needs 2 or 3 distinct cost terms of {task.name!r} "
                         f"({', '.join(weights)}), got {list(terms)}")
    others = {k: _scale(w, rest) for k, w in weights.items() if k not in terms}
    return [{**others, t: weights[t]} for t in terms]


def _scale(w, s: float):
    return tuple(s * x for x in w) if isinstance(w, tuple) else s * w


def _combine(objective_weights: list[dict], alphas) -> dict:
    """sum_i alpha_i f_i as weights ({term: weight})."""
    out = {}
    for a, weights in zip(alphas, objective_weights):
        for k, w in weights.items():
            out[k] = out.get(k, 0.0) + a * np.asarray(w, dtype=float)
    return {k: (tuple(map(float, v)) if v.ndim else float(v)) for k, v in out.items()}


def simplex(m: int, n: int) -> list[tuple[float, ...]]:
    """The points of the (m-1)-simplex with coordinates in steps of 1/(n-1), ends included."""
    steps = n - 1
    return [tuple(k / steps for k in ks) for ks in itertools.product(range(steps + 1), repeat=m)
            if sum(ks) == steps]


def pareto(task, terms, out=None, weighted: int = 9, epsilons: int = 8, rest: float = 1.0,
           base: dict | None = None, scheduler: str | None = None, workers: int | None = None,
           resume: bool = False, progress: bool = True, client=None, model=None) -> Front:
    """The Pareto front of ``task`` between ``terms``, by weighted sums and by epsilon constraints.

    Parameters
    ----------
    task
        A built-in task's name, an :class:`ocp.Task` (on ``model``) or a TOML task file.
    terms
        Two or three of its cost terms' names, e.g. ("L_u", "L_qd").
    out
        Folder of the study: ``weighted/`` and ``epsilon/``, two sweeps (:func:`ocp.sweep.sweep`).
    weighted
        Weighted sums: steps along each weight, end points included (2 terms: ``weighted`` runs).
    epsilons
        Bounds per bounded objective, spread strictly between the weighted-sum anchors.
    rest
        rho: the factor on the other terms' weights in every objective.
    base, scheduler, workers, resume, progress, client, model
        As for :func:`ocp.explore.sweeps.sweep` (``base`` sets N, backend and the like).
    """
    from ocp import catalog

    if out is None:
        raise ValueError("pareto needs an output folder (out=...)")
    out = Path(out)
    if catalog.kind(task) == "file":  # both sweeps run its task on its robot
        task, model = catalog.resolve(task)
    definition = catalog.resolve(task, model=model)[0]
    f_weights = objectives(definition, tuple(terms), rest)
    measure = [{"weights": _plain(w), "limit": None} for w in f_weights]
    common = dict(base=base, scheduler=scheduler, workers=workers, resume=resume, progress=progress, client=client,
                  model=model)

    alphas = simplex(len(terms), weighted)
    runs = [{"weights": _plain(_combine(f_weights, a)), "budgets": measure} for a in alphas]
    ws = sweep(task, out=out / "weighted", runs=runs, **common)
    for row, a in zip(ws, alphas):
        row.update(method="weighted", alpha=list(a), sweep="weighted")
    ok = [r for r in ws if r.get("success")]
    if len(ok) < len(terms):
        raise RuntimeError(f"only {len(ok)} weighted-sum runs converged: too few anchors for the epsilon bounds")
    F = np.array([[r[f"budget.{j}"] for j in range(len(terms))] for r in ok])

    # Bounds on f_2 (and f_3) strictly between their best and the value where f_1 is best.
    anchor = int(np.argmin(F[:, 0]))
    grids = [np.linspace(F[:, j].min(), F[anchor, j], epsilons + 2)[1:-1] for j in range(1, len(terms))]
    eps_runs, eps_values = [], []
    for eps in itertools.product(*grids):
        budgets = [measure[0]] + [{"weights": measure[j]["weights"], "limit": float(e)}
                                  for j, e in zip(range(1, len(terms)), eps)]
        # Start from the weighted-sum solution nearest to the bounds, among those that meet them.
        gap = np.sum([(F[:, j] - e) / (np.ptp(F[:, j]) or 1.0) for j, e in zip(range(1, len(terms)), eps)], axis=0)
        near = int(np.argmin(np.where(gap <= 0, -gap, np.inf))) if np.any(gap <= 0) else int(np.argmin(np.abs(gap)))
        eps_runs.append({"weights": _plain(f_weights[0]), "budgets": budgets, "mode": "D",
                         "guess": f"../weighted/{ok[near]['result']}"})
        eps_values.append(list(map(float, eps)))
    ec = sweep(task, out=out / "epsilon", runs=eps_runs, **common) if eps_runs else []
    for row, e in zip(ec, eps_values):
        row.update(method="epsilon", eps=e, sweep="epsilon")
    return _front(tuple(terms), ws + ec, out)


def _front(terms, rows, out) -> Front:
    points = [k for k, r in enumerate(rows) if r.get("success")]
    f = np.array([[rows[k][f"budget.{j}"] for j in range(len(terms))] for k in points]).reshape(-1, len(terms))
    for k in points:
        rows[k]["f"] = [rows[k][f"budget.{j}"] for j in range(len(terms))]
    front = non_dominated(f) if len(f) else np.zeros(0, dtype=bool)
    sup = None
    if len(terms) == 2 and front.any():
        sup = np.zeros(len(f), dtype=bool)
        idx = np.flatnonzero(front)
        sup[idx] = supported(f[idx])
    return Front(terms, rows, out, f, points, front, sup)


def _plain(weights: dict) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else float(v)) for k, v in weights.items()}


__all__ = ["Front", "lower_hull", "non_dominated", "objectives", "pareto", "simplex", "supported"]
