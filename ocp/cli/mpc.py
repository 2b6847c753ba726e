"""``getup mpc TASK --out DIR``: a plan simulated pushed, re-planned every period and replayed open loop."""

from __future__ import annotations

import argparse
import math
import sys

from ocp import mpc
from ocp.cli.common import (DID_NOT_CONVERGE, TASK_HELP, _folder, _positive_float, _positive_int, _writing,
                            defaults_of, with_foot_margin)
from ocp.engines import ENGINES
from ocp.engines.mujoco import FOOT_MARGIN
from ocp.formulation import pseudo_static_default
from ocp.storage import staged
from robot import BACKENDS, DEFAULT_BACKEND, HumanoidParams

MPC_OUTPUTS = frozenset({"plan", "closed_loop", "open_loop", "tracking.png", "resolve_times.png", "animation.html",
                         "foot.png", "contact_forces.png"})
#: Intervals of a built-in task's plan: its re-plan period is T / N (25 ms over 5 s).
BUILTIN_INTERVALS = 200


def add_parser(sub) -> None:
    defaults = defaults_of(mpc.closed_loop)
    parser = sub.add_parser("mpc", help="simulate a plan pushed, re-planned every period and replayed open loop")
    parser.add_argument("task", help=TASK_HELP)
    parser.add_argument("--push", default=None, metavar="LINK,FX,FY,T0,DT",
                        help="a force (FX, FY in N) at a link's centre of mass from T0 for DT seconds; the humanoid's "
                             f"links: {', '.join(HumanoidParams().link_names)}, a task file's: its URDF's")
    parser.add_argument("--out", type=_folder, required=True,
                        help="output folder: plan/, closed_loop/, open_loop/ (saved Results), figures, animation.html; "
                             "they are replaced together once everything is written, your own files in it are kept")
    parser.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                        help=f"the dynamics: {', '.join(BACKENDS)} (default {DEFAULT_BACKEND}; a task file's robot "
                             "runs on pinocchio)")
    parser.add_argument("--N", type=_positive_int, default=None,
                        help=f"intervals of the plan, the re-plan's period being T / N (default {BUILTIN_INTERVALS} "
                             "for a built-in task, a task file's own)")
    parser.add_argument("--T", type=_positive_float, default=None, help="horizon of the task, s (default: the task's)")
    parser.add_argument("--horizon", type=_positive_int, default=None,
                        help="intervals of each re-plan (default: the task's remaining ones)")
    parser.add_argument("--settle", type=float, default=defaults["settle"],
                        help=f"s to go on after the task's end (default {defaults['settle']:g})")
    parser.add_argument("--mode", choices=mpc.MODES, default=defaults["mode"],
                        help=f"ipopt: a full re-solve every period; rti: one SQP step per period "
                             f"(default {defaults['mode']})")
    parser.add_argument("--hessian", choices=mpc.HESSIANS, default=defaults["hessian"],
                        help="the rti mode's Hessian: the cost's, damped, or the exact Lagrangian's "
                             f"(default {defaults['hessian']})")
    parser.add_argument("--damping", type=_positive_float, default=defaults["damping"],
                        help=f"the cost Hessian's damping on the states and torques (default {defaults['damping']:g})")
    parser.add_argument("--qpsol", default=None,
                        help="the rti mode's QP solver, a casadi conic (default "
                             + ", ".join(f"{solver} on the {hessian} Hessian" for hessian, solver in mpc.QPSOL.items())
                             + ")")
    parser.add_argument("--engine", choices=ENGINES, default="simulator",
                        help="the plant: simulator (the plan's model and contact law, the feet held by their "
                             "margins) or mujoco (MuJoCo, a foot free in the plane, measured joints) (default simulator)")
    parser.add_argument("--foot-margin", type=float, default=None, metavar="M",
                        help="m: the plan keeps the feet's centre of pressure this far inside the sole's ends "
                             f"(default {FOOT_MARGIN:g} with --engine mujoco, 0 on the simulator; a task "
                             "with the humanoid's feet only); the re-plans keep the task's own margin, the room "
                             "the plan leaves")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="write only the Results")
    parser.set_defaults(run=run, output_of=lambda args: args.out)


def run(args: argparse.Namespace) -> int:
    from ocp import catalog, strategies
    from ocp.fidelity.simulate import link_index, parse_push

    push = None if args.push is None else parse_push(args.push)
    task, model = catalog.resolve(args.task, backend=args.backend)
    if push is not None:
        try:
            link_index(model, push.link)  # an unknown link is named before anything is solved
        except ValueError as err:
            raise ValueError(f"--push {push.link}: {err}") from None
    N = args.N or (BUILTIN_INTERVALS if catalog.kind(args.task) == "builtin" else task.N)
    task = task.with_options(N=N, **({} if args.T is None else {"T": args.T}))
    margin = args.foot_margin if args.foot_margin is not None else (FOOT_MARGIN if args.engine == "mujoco" else 0.0)
    # the margin tightens the plan only: the re-plans use the room it keeps (Replanner's task)
    replan_task, task = task, with_foot_margin(task, margin, given=args.foot_margin is not None)
    if args.horizon is not None and args.horizon > task.N:
        raise ValueError(f"--horizon {args.horizon} is longer than the task's {task.N} intervals")
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise ValueError(f"--settle must be a non-negative number of seconds, got {args.settle}")
    if args.mode == "rti":
        try:
            mpc.rti_qpsol(args.qpsol, args.hessian, args.damping)
        except ValueError as e:
            raise ValueError(f"--{e}") from None
    if push is not None and push.start >= task.T + args.settle:
        raise ValueError(f"--push starts at {push.start:g} s, after the run ends ({task.T + args.settle:g} s)")
    out = args.out
    with staged(out, replaces=MPC_OUTPUTS) as stage:  # checked and locked before any work
        print(f"planning {task.name} (N = {task.N}, T = {task.T:g} s) ...", flush=True)
        plan = strategies.solve(task, model=model, fidelity=False, pseudo_static=pseudo_static_default(task, model))
        catalog.remember(plan, args.task)
        print(plan.summary(), flush=True)
        if not plan.success:
            with _writing(stage):
                plan.save(stage / "plan")
            print(f"getup mpc: the plan of {task.name} did not converge: {plan.failure}", file=sys.stderr)
            return DID_NOT_CONVERGE
        runs = mpc.closed_loop(plan, model, push=push, horizon=args.horizon, settle=args.settle, mode=args.mode,
                               qpsol=args.qpsol, hessian=args.hessian, damping=args.damping, engine=args.engine,
                               replan_task=replan_task, log=lambda line: print(line, flush=True))
        with _writing(stage):
            plan.save(stage / "plan")
            for name, result in runs.items():
                catalog.remember(result, args.task)
                result.save(stage / name)  # a failed run is written too, marked FAILED
            if args.figures:
                from viz.closed_loop import export_html, write_figures

                write_figures(plan, runs["closed_loop"], runs["open_loop"], stage)
                export_html(runs["closed_loop"], plan, stage / "animation.html")
                if args.engine == "mujoco":
                    from viz.execution import write_engine_figures

                    write_engine_figures(plan, runs["closed_loop"], stage)
    for name, result in runs.items():
        print(f"{name}: {mpc.summary(result)}")
    print(f"wrote {out / 'plan'}, {out / 'closed_loop'} and {out / 'open_loop'}"
          + (f", tracking.png, resolve_times.png{', foot.png, contact_forces.png' if args.engine == 'mujoco' else ''}"
             f" and animation.html into {out}" if args.figures else ""))
    if not runs["closed_loop"].success:
        print(f"getup mpc: the closed loop did not reach the goal: {runs['closed_loop'].failure}", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
