"""Budgets: bounds on the whole horizon's total of some cost terms (the epsilon-constraint method).

``Problem(task, model, budget_rows=k)`` builds k budget rows into the dynamic phase's NLP
(:class:`ocp.assembly.BlockNLP`); each solve then takes ``Values(budgets=[Budget(weights, limit), ...])``:

    sum over the horizon of  sum_k W_k L_k  <=  limit

with W_k the budget's own weight of cost term k (any of the task's terms, 0 for the others) and
L_k the term's integrand, so ``Budget({"L_qd": 50.0}, 12.0)`` bounds the velocity cost as
``Result.costs["L_qd"]`` would report it with weight 50. The weights and limits are parameters and
bounds of the built NLP: a new budget rebuilds nothing. A budget with ``limit = inf`` only
measures: its total is reported in ``Result.validation["budgets"]`` either way. The
pseudo-static phase of PS+D is solved without budgets (it only gives the dynamic phase its start).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TOL = 1e-6  # relative excess over its limit a budget may keep in a valid solution


@dataclass(frozen=True)
class Budget:
    """sum over the horizon of the cost terms in ``weights`` (as they would be with these weights)
    <= ``limit``; ``limit = inf`` only measures the total."""

    weights: dict
    limit: float = math.inf

    def __post_init__(self) -> None:
        if not isinstance(self.weights, dict) or not self.weights:
            raise ValueError(f"Budget.weights must be a non-empty {{cost term: weight}} mapping, got {self.weights!r}")
        limit = float(self.limit)
        if math.isnan(limit):
            raise ValueError("Budget.limit must be a number or inf, got nan")
        object.__setattr__(self, "limit", limit)

    def vector(self, task) -> np.ndarray:
        """The budget's weights in the order of the task's cost terms (each term's weight size)."""
        known = {t.name for t in task.costs}
        unknown = sorted(set(self.weights) - known)
        if unknown:
            raise ValueError(f"budget names cost term(s) {unknown} that task {task.name!r} does not have; "
                             f"its costs are {sorted(known)}")
        parts = []
        for term in task.costs:
            size = np.size(term.weight)
            value = np.asarray(self.weights.get(term.name, 0.0), dtype=float).ravel()
            if value.size == 1:
                value = np.full(size, value[0])
            if value.size != size or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ValueError(f"budget weight of {term.name} must be {size} non-negative number(s), got "
                                 f"{self.weights.get(term.name)!r}")
            parts.append(value)
        return np.concatenate(parts)

    def to_dict(self) -> dict:
        return {"weights": {k: (list(v) if isinstance(v, (tuple, list, np.ndarray)) else float(v))
                            for k, v in self.weights.items()}, "limit": self.limit}


def weight_indices(form) -> np.ndarray:
    """Positions in the NLP's parameter vector of the cost terms' weights, in the task's order."""
    index = form.spec.unpack(np.arange(form.spec.size))
    return np.concatenate([index[f"{t.name}.weight"] for t in form.task.costs]).astype(np.int64)


def check_count(rows) -> int:
    if isinstance(rows, bool) or not isinstance(rows, int) or rows < 0:
        raise ValueError(f"budget_rows must be a non-negative integer (how many budget rows to build), got {rows!r}")
    return rows


def values(block, task, budgets) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The budgets' extra parameter entries and the NLP's lbg and ubg with their limits."""
    budgets = list(budgets or ())
    for b in budgets:
        if not isinstance(b, Budget):
            raise ValueError(f"budget entries must be ocp.budget.Budget, got {type(b).__name__}")
    if len(budgets) != block.budget_rows:
        raise ValueError(f"the problem was built with {block.budget_rows} budget row(s) (Problem(..., budget_rows=k)), "
                         f"the solve gives {len(budgets)}")
    extra = np.concatenate([b.vector(task) for b in budgets]) if budgets else np.zeros(0)
    lbg, ubg = block.bounds([b.limit for b in budgets])
    return extra, lbg, ubg


def report(budgets, g: np.ndarray) -> tuple[list[dict], list[str]]:
    """Each budget's total (the last rows of g) beside its limit, and a note for each one exceeded."""
    budgets = list(budgets or ())
    totals = np.asarray(g, dtype=float).ravel()[len(g) - len(budgets):] if budgets else []
    rows, notes = [], []
    for b, total in zip(budgets, totals):
        rows.append({**b.to_dict(), "value": float(total)})
        if total > b.limit + TOL * (1 + abs(b.limit)):
            notes.append(f"a budget is exceeded: {total:.6g} > {b.limit:.6g}")
    return rows, notes


__all__ = ["Budget", "TOL", "check_count", "report", "values", "weight_indices"]
