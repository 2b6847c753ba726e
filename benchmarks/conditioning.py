"""Is the NLP well posed? The active set's rank and the reduced Hessian at each phase's optimum,
and where Ipopt's iterations and inertia corrections go.

For each task (default path: Pinocchio, PS+D, augmented, minimal, N = 100) and each phase, at the
point Ipopt converged to:

- the active set: every equality row, every inequality row within 1e-6 of a bound or with a
  multiplier above 1e-6, every variable bound with a multiplier above 1e-6; the fixed end
  postures are not in it (Ipopt removes fixed variables: ``fixed_variable_treatment``);
- its Jacobian with rows scaled to unit length (the contact law's rows are 1e4 times the
  kinematic ones), and how many singular values are below 1e-8 of the largest: dependent rows,
  named by a pivoted QR;
- the reduced Hessian (the Lagrangian's Hessian on the null space of the active Jacobian): its
  smallest eigenvalue and how many are negative;
- from Ipopt's iterations: how many took an inertia correction (a regularisation of the Hessian
  block, each one a factorisation more), and how many ran at the first barrier parameter (0.1:
  the globalisation from the straight-line guess).

``--ablation`` solves again with the foot's margins without their first row (F_n >= 0, implied
by the two friction rows and by the two tipping rows together): the rows that are dependent
when the foot is unloaded. Writes its section of BENCHMARKS.md.

    python benchmarks/conditioning.py [--tasks TASK ...] [--ablation]
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from dataclasses import replace
from datetime import date

import casadi as ca
import numpy as np
import scipy.linalg

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402

ACTIVE = 1e-6  # a multiplier above this, or a row this close to its bound, is active
DEPENDENT = 1e-8  # singular values below this times the largest: dependent rows


def row_labels(nlp) -> np.ndarray:
    """Each NLP row's stage output name (the order the stages stack them, then the NLP's)."""
    labels = []
    for stage in nlp.stages:
        names, n = [], 0
        for name, expr in stage.outputs.items():  # the constraint rows come first, in order
            if n >= stage.g.numel():
                break
            names += [name] * expr.numel()
            n += expr.numel()
        labels += names * stage.count
    return np.array(labels)[nlp.block.row_order]


def analyse(problem, static: bool, x0: np.ndarray | None) -> dict:
    """One phase solved by Ipopt from ``x0`` (None: the scheme's guess), and its optimum analysed."""
    from ocp.problem import _solver_options

    nlp = problem.nlp(static)
    numbers = problem.numbers(pseudo_static=static)
    p, lbx, ubx, lbg, ubg = (numbers[k] for k in ("p", "lbx", "ubx", "lbg", "ubg"))
    solver = nlp.solver(_solver_options(False, problem.ipopt), "conditioning")
    start = problem.initial_point(pseudo_static=static) if x0 is None else x0
    sol = solver(x0=start, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    x, lam_x, lam_g = (np.array(sol[k]).ravel() for k in ("x", "lam_x", "lam_g"))
    functions = nlp.block.options
    g, jac = functions["jac_g"](x, p)
    g, jac = np.array(g).ravel(), np.array(ca.DM(jac).full())
    hess = np.array(ca.DM(functions["hess_lag"](x, p, 1.0, lam_g)).full())
    hess = np.triu(hess) + np.triu(hess, 1).T

    free = lbx != ubx
    equality = lbg == ubg
    inequality = ~equality & ((np.abs(lam_g) > ACTIVE) | (np.abs(g - lbg) < ACTIVE) | (np.abs(g - ubg) < ACTIVE))
    bound = free & (np.abs(lam_x) > ACTIVE)
    rows = np.flatnonzero(equality | inequality)
    active = np.vstack([jac[rows][:, free], np.eye(x.size)[bound][:, free]])
    active /= np.linalg.norm(active, axis=1, keepdims=True)
    names = list(row_labels(nlp)[rows]) + ["variable bound"] * int(bound.sum())
    _, singular, vt = np.linalg.svd(active)
    rank = int((singular > DEPENDENT * singular.max()).sum())
    _, r, pivots = scipy.linalg.qr(active.T, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(r))
    dependent = Counter(names[i] for i in pivots[diagonal < DEPENDENT * diagonal.max()])
    null = vt[rank:].T
    reduced = np.linalg.eigvalsh(null.T @ hess[np.ix_(free, free)] @ null)
    iterations = stats["iterations"]
    regularised = np.array(iterations["regularization_size"]) > 0
    first_mu = np.isclose(np.array(iterations["mu"]), iterations["mu"][0])
    return {"x": x, "iterations": int(stats["iter_count"]), "status": stats["return_status"], "cost": float(sol["f"]),
            "corrected": int(regularised.sum()), "first_mu": int(first_mu.sum()),
            "free": int(free.sum()), "active": active.shape[0], "deficiency": active.shape[0] - rank,
            "inequalities": int(inequality.sum()), "bounds": int(bound.sum()),
            "dependent": dict(dependent), "min_eig": float(reduced.min(initial=np.inf)),
            "negative": int((reduced < -1e-8).sum()), "max_eig": float(reduced.max(initial=-np.inf)),
            "null": null.shape[1]}


def without_normal_row(task):
    """The task with its foot's margins less the first row, F_n >= 0 (implied by the others)."""
    from ocp.humanoid.tasks import FootConstraint

    class FourRowFoot(FootConstraint):
        def expression(self, at, p):
            return super().expression(at, p)[1:]

        def row_names(self, size):
            return [f"{self.name}[{k}]" for k in range(size)]

        def structure(self):
            return ("FourRowFoot", *super().structure()[1:])

    foot = next(c for c in task.constraints if isinstance(c, FootConstraint))
    four = FourRowFoot(foot=foot.foot, joint=foot.joint, name=foot.name, margin=foot.margin)
    return replace(task, constraints=tuple(four if c is foot else c for c in task.constraints))


def run(task, model) -> list[dict]:
    from ocp.problem import Problem

    problem = Problem(task, model)
    static = analyse(problem, True, None)
    dynamic = analyse(problem, False, static["x"])
    return [static, dynamic]


def main() -> int:
    import robot
    from ocp.humanoid import TASK_NAMES, humanoid_task

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--ablation", action="store_true", help="also solve without the foot's F_n >= 0 row")
    parser.add_argument("--write", action=argparse.BooleanOptionalAction, default=True)
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    table, ablation = [], []
    for name in args.tasks:
        task = humanoid_task(name, model=model)
        phases = run(task, model)
        for phase, got in zip(("PS", "D"), phases):
            dependent = ", ".join(f"{k} {v}" for k, v in sorted(got["dependent"].items())) or "none"
            table.append(f"| {name} | {phase} | {got['iterations']} | {got['corrected']} | {got['first_mu']} | "
                         f"{got['free']} | {got['active']} | {got['inequalities']} + {got['bounds']} | "
                         f"{got['deficiency']} ({dependent}) | {got['null']} | "
                         f"{got['min_eig']:.2g} | {got['negative']} | {got['max_eig']:.3g} |")
            print(table[-1], flush=True)
        if args.ablation:
            four = run(without_normal_row(task), model)
            ablation.append(f"| {name} | {phases[0]['iterations']} + {phases[1]['iterations']} | "
                            f"{phases[1]['cost']:.2f} | {four[0]['iterations']} + {four[1]['iterations']} | "
                            f"{four[1]['cost']:.2f} | {four[1]['deficiency']} |")
            print(ablation[-1], flush=True)
    lines = [
        "## Is the NLP well posed? The active set and the reduced Hessian at the optimum",
        "",
        f"`python benchmarks/conditioning.py{' --ablation' if args.ablation else ''}` on {date.today().isoformat()}; "
        f"{machine()}. Pinocchio, PS+D, augmented, minimal, N = 100; each phase solved by Ipopt as "
        "`Problem.solve` does and analysed at its optimum. Active: equality rows, inequality rows within "
        f"{ACTIVE:g} of a bound or with a multiplier above {ACTIVE:g}, variable bounds with a multiplier above "
        f"{ACTIVE:g} (the fixed end postures are removed by Ipopt, not in it). Rank deficiency: singular values of "
        f"the row-normalised active Jacobian below {DEPENDENT:g} of the largest, the dependent rows named by a "
        "pivoted QR. Reduced Hessian: the Lagrangian's Hessian on the active Jacobian's null space. Inertia "
        "corrections: iterations whose Hessian Ipopt regularised (a factorisation more each); first barrier: "
        "iterations at mu = 0.1, the globalisation from the straight-line guess. Active inequality rows and bounds: "
        "the barrier terms an interior point carries to the optimum (FATROP condenses them into its stages' "
        "Hessians).",
        "",
        "| task | phase | iterations | with an inertia correction | at the first barrier | free variables | "
        "active rows | of them inequality rows + bounds | rank deficiency (dependent rows) | null space | "
        "reduced Hessian: smallest eigenvalue | negative | largest |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        *table,
    ]
    if ablation:
        lines += [
            "",
            "Without the foot's first margin row (F_n >= 0, implied by the friction rows and by the tipping rows "
            "together; the one that makes the unloaded foot's rows dependent):",
            "",
            "| task | iterations PS + D, five rows | cost | four rows | cost | rank deficiency at the D optimum |",
            "| --- | --- | --- | --- | --- | --- |",
            *ablation,
        ]
    text = "\n".join(lines)
    print(text)
    if args.write:
        print(f"wrote {write_section('conditioning', text)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
