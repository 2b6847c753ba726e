"""``getup execute DIR --engine mujoco --out OUT``: a saved plan replayed open loop and with feedback."""

from __future__ import annotations

import argparse
import math
import sys

from ocp.cli.common import DID_NOT_CONVERGE, _folder, _writing

EXECUTE_OUTPUTS = frozenset({"open_loop", "feedback", "tracking.png", "foot.png", "contact_forces.png",
                             "animation.html"})


def add_parser(sub) -> None:
    from ocp.engines import ENGINES, FREQUENCY
    from ocp.engines.execute import CONTROLLERS
    from ocp.mpc.replan import SETTLE

    parser = sub.add_parser("execute", help="replay a saved plan on a plant (MuJoCo: real feet), open loop and with "
                                            "feedback on the plan")
    parser.add_argument("result", type=_folder, help="folder of a successful plan (`getup solve` or `getup mpc`'s plan/)")
    parser.add_argument("--engine", choices=ENGINES, default="mujoco",
                        help="mujoco: MuJoCo with a foot free in the plane; simulator: the plan's own model and "
                             "contact law (default mujoco)")
    parser.add_argument("--controller", choices=(*CONTROLLERS, "both"), default="both",
                        help="open_loop: the plan's torques; feedback: plus a PD on the plan's joints (default both)")
    parser.add_argument("--push", default=None, metavar="LINK,FX,FY,T0,DT",
                        help="a force (FX, FY in N) at a link's centre of mass from T0 for DT seconds")
    parser.add_argument("--settle", type=float, default=SETTLE, help=f"s to go on after the plan's end (default {SETTLE:g})")
    parser.add_argument("--servo-hz", default=None, metavar="HZ[,HZ...]",
                        help=f"the feedback's servo frequency, one for every joint or one per joint, ankle first "
                             f"(default {FREQUENCY / (2 * math.pi):g})")
    parser.add_argument("--contact-timeconst", type=float, default=None, metavar="S",
                        help="MuJoCo: the time constant of every point's contact but the sole's, larger is softer "
                             "(default: the sole's)")
    parser.add_argument("--out", type=_folder, required=True,
                        help="output folder: open_loop/, feedback/ (saved Results), figures, animation.html; they are "
                             "replaced together once everything is written, your own files in it are kept")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="write only the Results")
    parser.set_defaults(run=run, output_of=lambda args: args.out)


def servo_frequency(text: str | None, nq: int):
    """``--servo-hz``'s value in rad/s: the default servo's for None, one number or ``nq`` of them."""
    from ocp.engines import FREQUENCY, check_servo

    if text is None:
        return FREQUENCY
    try:
        hz = [float(value) for value in text.split(",")]
    except ValueError:
        raise ValueError(f"--servo-hz takes numbers separated by commas, got {text!r}") from None
    if len(hz) not in (1, nq):
        raise ValueError(f"--servo-hz takes one frequency or {nq}, one per joint, got {len(hz)}")
    try:
        return check_servo(2 * math.pi * hz[0] if len(hz) == 1 else [2 * math.pi * f for f in hz], 1.0, nq)
    except ValueError:
        raise ValueError(f"--servo-hz must be positive numbers of Hz, got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    from ocp import catalog
    from ocp.engines.execute import CONTROLLERS, execute
    from ocp.fidelity.simulate import link_index, parse_push
    from ocp.mpc import summary
    from ocp.result import Result
    from ocp.storage import staged

    plan = Result.load(args.result)
    if not plan.success:
        raise ValueError(f"{args.result} holds a plan that did not succeed ({plan.failure}): nothing to execute")
    model = catalog.model_of(plan)
    push = None if args.push is None else parse_push(args.push)
    if push is not None:
        try:
            link_index(model, push.link)
        except ValueError as err:
            raise ValueError(f"--push {push.link}: {err}") from None
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise ValueError(f"--settle must be a non-negative number of seconds, got {args.settle}")
    frequency = servo_frequency(args.servo_hz, model.nq)
    if args.contact_timeconst is not None and args.engine != "mujoco":
        raise ValueError("--contact-timeconst is MuJoCo's: the simulator's contacts are the plan's law")
    options = {} if args.contact_timeconst is None else {"contact_timeconst": args.contact_timeconst}
    controllers = CONTROLLERS if args.controller == "both" else (args.controller,)
    with staged(args.out, replaces=EXECUTE_OUTPUTS) as stage:  # checked and locked before any work
        runs = {}
        for controller in controllers:
            runs[controller] = execute(plan, model, engine=args.engine, controller=controller, push=push,
                                       settle=args.settle, log=lambda line: print(line, flush=True),
                                       frequency=frequency, **options)
            catalog.remember(runs[controller], plan.options.get(catalog.TASK_FILE) or plan.task)
            print(f"{controller}: {summary(runs[controller])}", flush=True)
        with _writing(stage):
            for name, result in runs.items():
                result.save(stage / name)  # a failed run is written too, marked FAILED
            if args.figures:
                from viz.execution import write_execution

                write_execution(plan, runs, stage)
    print(f"wrote {', '.join(str(args.out / name) for name in runs)}"
          + (f", tracking.png, foot.png, contact_forces.png and animation.html into {args.out}" if args.figures else ""))
    best = runs.get("feedback") or runs[controllers[0]]
    if not best.success:
        print(f"getup execute: the {controllers[-1].replace('_', ' ')} run did not reach the goal: {best.failure}",
              file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
