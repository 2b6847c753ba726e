"""Solve a task with Ipopt: direct (D) or pseudo-static first (PS+D, Table 5.3)."""

from __future__ import annotations

import time
from dataclasses import asdict

import casadi as ca
import numpy as np

import robot
from ocp import transcription as tr
from ocp.result import Phase, Result
from ocp.tasks import ContactModel, Task, Weights, humanoid_task

#: Ipopt settings used unless overridden: exact Hessian, MUMPS (the casadi wheel has no HSL).
IPOPT_DEFAULTS = {
    "linear_solver": "mumps",
    "max_iter": 3000,
    "tol": 1e-8,
    "mu_strategy": "monotone",  # measured: fewer and cheaper iterations than "adaptive" here
}

#: Extra Ipopt settings for the dynamic stage when it starts from the pseudo-static primal and
#: dual solution (the thesis's future-work item of Chapter 6): keep the start, small barrier.
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}

DEFECT_TOL = 1e-6  # largest equality residual a valid solution may keep
MARGIN_TOL = 1e-6  # largest violation of an inequality a valid solution may keep


def solve(
    task: str | Task,
    backend: str = "closed_form",
    contacts: str = "augmented",
    inactive: str = "minimal",
    pseudo_static: bool = True,
    N: int | None = None,
    T: float | None = None,
    weights: Weights | None = None,
    contact: ContactModel | None = None,
    model: robot.Model | None = None,
    verbose: bool = False,
    ipopt: dict | None = None,
    compiled: bool = True,
    parallel: int = 1,
    warm_start: bool = False,
    **task_changes,
) -> Result:
    """Solve ``task`` (a benchmark name or a :class:`~ocp.tasks.Task`) and return a Result.

    Parameters
    ----------
    backend
        Dynamics backend of the humanoid, ignored when ``model`` is given.
    contacts
        ``"embedded"`` (forces inside the equations of motion) or ``"augmented"`` (forces as NLP
        variables tied to the contact model, Section 5.2.2).
    inactive
        Non-active points: ``"minimal"`` ignores them (M1), ``"all"`` gives every point a contact
        force (M2), ``"guard"`` keeps them above the ground (M3), Section 5.3.
    pseudo_static
        Solve first without inertial terms and warm-start the full dynamics from it (PS+D).
    N, T
        Intervals and horizon (s), overriding the task's.
    weights, contact
        Cost weights and smooth-contact parameters (kappa, xdot_ref, F0, mu), overriding the task's.
    model
        A :class:`robot.Model` to use instead of the humanoid.
    verbose
        Print Ipopt's iteration log (iteration, objective, constraint violation).
    ipopt
        Extra Ipopt options.
    compiled
        Generate C for the per-interval derivatives and compile it once (cached); otherwise
        evaluate them in casadi's virtual machine.
    parallel
        Threads evaluating the intervals (casadi's map with "thread").
    warm_start
        Start the dynamic stage of PS+D from the pseudo-static multipliers as well as its primal
        solution, with a small initial barrier parameter; the thesis starts from the primal only.
    task_changes
        Other task fields to override, e.g. ``q_lower=...``.
    """
    if isinstance(task, str):
        task = humanoid_task(task)
    changes = dict(task_changes)
    for name, value in (("N", N), ("T", T), ("weights", weights), ("contact", contact)):
        if value is not None:
            changes[name] = value
    if changes:
        task = task.with_options(**changes)
    model = model or robot.humanoid(backend)
    options = {"contacts": contacts, "inactive": inactive, "pseudo_static": pseudo_static, "warm_start": warm_start,
               "N": task.N, "T": task.T, "ipopt": dict(ipopt or {}),
               "foot": asdict(task.foot) if task.foot is not None else None,
               "urdf": str(model.urdf_path) if model.urdf_path is not None else None}

    phases, x, duals = [], None, None
    stages = [("pseudo_static", True), ("dynamic", False)] if pseudo_static else [("dynamic", False)]
    for name, static in stages:
        t0 = time.perf_counter()
        nlp = tr.build(model, task, contacts, inactive, pseudo_static=static, compiled=compiled,
                       parallel=parallel, log=print if verbose else None)
        extra = {**WARM_START, **(ipopt or {})} if duals is not None else ipopt
        solver = ca.nlpsol(f"{task.name}_{name}", "ipopt", nlp.block.problem,
                           {**_solver_options(verbose, extra), **nlp.block.options})
        build_time = time.perf_counter() - t0
        if verbose:
            print(f"== {task.name}: {name.replace('_', '-')} stage, {nlp.layout.n_variables} variables, "
                  f"{nlp.lbg.size} constraints (built in {build_time:.1f} s) ==", flush=True)
        x0 = nlp.initial_guess() if x is None else x
        t1 = time.perf_counter()
        sol = solver(x0=x0, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg, **(duals or {}))
        wall_time = time.perf_counter() - t1
        stats = solver.stats()
        x = np.array(sol["x"]).ravel()
        if warm_start:
            duals = {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
        phases.append(Phase(
            name=name,
            status=stats["return_status"],
            success=bool(stats["success"]),
            iterations=int(stats["iter_count"]),
            wall_time=wall_time,
            build_time=build_time,
            timings={k: float(v) for k, v in stats.items() if k.startswith("t_wall_")},
        ))
        if not phases[-1].success:
            break  # a failed stage is reported, never used to warm-start the next
    return _result(model, task, nlp, x, phases, options)


def _solver_options(verbose: bool, ipopt: dict | None) -> dict:
    opts = dict(IPOPT_DEFAULTS)
    opts["print_level"] = 5 if verbose else 0
    opts["sb"] = "yes"  # no banner
    opts.update(ipopt or {})
    return {"ipopt": opts, "print_time": False, "error_on_fail": False}


def _result(model, task: Task, nlp: tr.NLP, x: np.ndarray, phases, options) -> Result:
    lay = nlp.layout
    blocks = lay.unpack(x)
    q, v, u = blocks["q"], blocks["v"], blocks["u"]
    out = nlp.readout(x)
    per_point = np.zeros((task.N, model.n_points, 2))
    forces = blocks["f"] if lay.augmented else out["contact"]
    for j, k in enumerate(lay.force_points):
        per_point[:, k] = forces[:, j]
    points = np.array(model.points.map(task.N + 1)(q.T)).reshape(2, model.n_points, task.N + 1, order="F")
    points = points.transpose(2, 0, 1)
    costs = {
        "L_u": float(out["cost"][:, 0].sum()), "L_qd": float(out["node_cost"][:, 0].sum()),
        "L_qdd": float(out["cost"][:, 1].sum()), "L_yH": float(out["node_cost"][:, 1].sum()),
    }
    equalities = [out[k] for k in ("dynamics", "kinematics", "force_model") if k in out]
    max_defect = max(float(np.max(np.abs(e), initial=0.0)) for e in equalities)
    foot = out.get("foot", np.zeros((task.N, 0)))
    min_foot = float(np.min(foot)) if foot.size else np.inf
    guard = out["guard"][1:-1]
    min_guard = float(np.min(guard)) if guard.size else np.inf
    heights = points[:, 1, :] if task.ground else np.zeros_like(points[:, 1, :])
    penetration = float(max(0.0, -np.min(heights[:, list(lay.active)], initial=0.0)))
    inactive_penetration = float(max(0.0, -np.min(heights[:, list(lay.others)], initial=0.0)))
    # Ipopt relaxes bounds by bound_relax_factor (1e-8, relative) while it iterates.
    slack = 1e-7 * (1 + np.abs(nlp.lbx[np.isfinite(nlp.lbx)]).max(initial=0))
    bounds_ok = bool(np.all(x >= nlp.lbx - slack) and np.all(x <= nlp.ubx + slack))
    validation = {
        "max_defect": max_defect,
        "min_foot_margin": min_foot,
        "min_guard_height": min_guard,
        "max_penetration": penetration,
        "max_inactive_penetration": inactive_penetration,
        "bounds_ok": bounds_ok,
    }
    validation["ok"] = bool(max_defect < DEFECT_TOL and min_foot > -MARGIN_TOL and min_guard > -MARGIN_TOL and bounds_ok)
    return Result(
        task=task.name,
        backend=model.backend,
        options=options,
        point_names=tuple(model.point_names),
        active=tuple(task.contacts),
        t=np.linspace(0.0, task.T, task.N + 1),
        q=q, v=v, u=u,
        forces=per_point,
        hinge=out["hinge"],
        foot_margins=foot,
        points=points,
        costs=costs,
        phases=phases,
        validation=validation,
    )
