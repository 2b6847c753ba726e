"""``getup plan START GOAL --out DIR``: a motion between two postures over a roadmap (:mod:`ocp.planner`)."""

from __future__ import annotations

import argparse
import math
import sys

from ocp.cli.common import DID_NOT_CONVERGE, _folder, _nonnegative_int, _positive_float, _positive_int, _writing
from ocp.storage import OUTPUT_FILES, staged

#: What DIR holds besides a Result's files: the roadmap's figures (the roadmap itself is DIR/roadmap
#: unless --roadmap puts it elsewhere).
PLAN_FIGURES = ("roadmap.png", "best_cost.png")


def add_parser(sub) -> None:
    from ocp.planner.search import BATCH

    plan = sub.add_parser("plan", help="plan a motion between two postures over a roadmap of postures held still")
    for end in ("start", "goal"):
        plan.add_argument(end, help=f"the {end}: a posture's name (the humanoid's: see `getup report`) or "
                                    "comma-separated joint angles in degrees (metres for a prismatic joint)")
    plan.add_argument("--out", type=_folder, required=True,
                      help="output folder: the Result with its figures and animation, roadmap.png, best_cost.png "
                           "and the roadmap (DIR/roadmap unless --roadmap)")
    plan.add_argument("--task", default=None,
                      help="the task whose robot, contacts, costs and constraints the motion has: a built-in task's "
                           "name or a .toml task file (default: the humanoid with every point allowed to touch the "
                           "ground and supine_to_standing's weights)")
    plan.add_argument("--budget", type=_positive_float, default=60.0, metavar="SECONDS",
                      help="time for the whole search (default 60)")
    plan.add_argument("--roadmap", type=_folder, default=None, metavar="DIR",
                      help="a roadmap folder to reuse and grow (made if missing; default DIR/roadmap under --out)")
    plan.add_argument("--workers", type=_nonnegative_int, default=None,
                      help="local Dask workers solving the edges (default: one per core; 0: in this process)")
    plan.add_argument("--scheduler", default=None, metavar="ADDRESS", help="a running Dask scheduler instead")
    plan.add_argument("--seed", type=_nonnegative_int, default=0, help="the sampler's seed (default 0)")
    plan.add_argument("--batch", type=_positive_int, default=BATCH,
                      help=f"postures sampled per round (default {BATCH})")
    plan.add_argument("--no-figures", dest="figures", action="store_false", help="write only the Result and roadmap")
    plan.add_argument("--quiet", action="store_true", help="no progress bar")
    plan.set_defaults(run=run, output_of=lambda args: args.out)


def parse_posture(text: str, nq: int | None = None, kinds=None):
    """A posture's name (returned as it is) or comma-separated joint angles in degrees (metres
    for a prismatic joint of ``kinds``), returned in rad (m)."""
    items = [x.strip() for x in text.split(",")]
    try:
        values = [float(x) for x in items]
    except ValueError:
        if len(items) == 1 and items[0].isidentifier():
            return items[0]
        raise ValueError(f"posture {text!r} is neither a posture's name nor comma-separated numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"posture {text!r} holds a value that is not finite")
    if nq is not None and len(values) != nq:
        raise ValueError(f"posture {text!r} has {len(values)} joint values, the robot has {nq} joints")
    kinds = kinds or ("revolute",) * len(values)
    return tuple(v if k == "prismatic" else math.radians(v) for v, k in zip(values, kinds))


def resolve(args) -> tuple:
    """(task, model, start, goal) of the command line: names resolved on the humanoid."""
    import robot
    from ocp import catalog
    from ocp.humanoid import foot_of, planning_task, posture

    if args.task is None:
        model = robot.humanoid()
        ends = [parse_posture(e, model.nq) for e in (args.start, args.goal)]
        task = planning_task(*ends, model=model)
        return task, model, task.start, task.goal
    task, model = catalog.resolve(args.task)
    ends = [parse_posture(e, model.nq, model.joint_kinds) for e in (args.start, args.goal)]
    for e in ends:
        if isinstance(e, str) and catalog.kind(args.task) == "file":
            raise ValueError(f"posture names are the humanoid's; give {model.name}'s {e!r} as {model.nq} "
                             "comma-separated joint angles in degrees")
    ends = [posture(e, model, task.contact, foot_of(task)) if isinstance(e, str) else e for e in ends]
    return task, model, ends[0], ends[1]


def run(args: argparse.Namespace) -> int:
    from ocp import catalog
    from ocp.planner import plan

    task, model, start, goal = resolve(args)  # bad input is named before --out is touched
    roadmap = args.roadmap if args.roadmap is not None else args.out / "roadmap"
    with staged(args.out, replaces=OUTPUT_FILES | set(PLAN_FIGURES)) as stage:
        result = plan(task, start, goal, model=model, budget=args.budget, roadmap=roadmap, workers=args.workers,
                      scheduler=args.scheduler, seed=args.seed, batch=args.batch, progress=not args.quiet)
        if args.task is not None:
            catalog.remember(result, args.task)  # `getup check` and `plot` rebuild a task file's robot from it
        with _writing(stage):
            result.save(stage)
            if args.figures:
                from viz import write_outputs
                from viz.roadmap import write_plan_figures

                figures = write_outputs(result, stage) + write_plan_figures(result, result.roadmap, stage)
    print(result.summary())
    info = result.validation["planner"]
    print(f"planner: {info['postures']} postures, {info['edges_found']} of {info['edges_tried']} edges found; "
          f"{len(info['curve'])} improvements, the best from {info['curve'][-1]['source'] if info['curve'] else '-'}")
    kinds = model.joint_kinds or ("revolute",) * model.nq
    for end in ("start", "goal"):
        moved = info[f"{end}_moved"]
        if max(map(abs, moved)) > 1e-9:  # the end given could not be held still
            shown = ", ".join(f"{x:+.3g} m" if k == "prismatic" else f"{math.degrees(x):+.3g} deg"
                              for x, k in zip(moved, kinds))
            print(f"the {end} was moved onto the nearest posture held still: {shown}")
    print(f"wrote {args.out / 'result.npz'}, {args.out / 'result.json'} and the roadmap in {roadmap}")
    if args.figures:
        print(f"wrote {', '.join(p.name for p in figures)} into {args.out}")
    if not result.success:
        print(f"getup plan: no validated motion from {args.start} to {args.goal}: {result.failure}", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
