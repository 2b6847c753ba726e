"""``getup solve TASK --out DIR``: solve a task and write its Result, figures and animation."""

from __future__ import annotations

import argparse
import sys

from ocp.cli.common import (DID_NOT_CONVERGE, TASK_HELP, _coarse, _folder, _positive_float, _positive_int, _writing,
                            defaults_of, with_foot_margin)
from ocp.contacts import FORMULATIONS
from ocp.formulation import INACTIVE_POLICIES, pseudo_static_default
from ocp.problem import SOLVERS
from ocp.storage import staged
from ocp.tasks import Task
from ocp.transcriptions import TRANSCRIPTIONS, MultipleShooting
from ocp.transcriptions.multiple_shooting import MAX_STEP
from robot import BACKENDS, DEFAULT_BACKEND


def _start_scheme(text: str):
    """--start-scheme: a scheme's name, auto, or none."""
    if text in ("auto", "none"):
        return None if text == "none" else text
    if text not in TRANSCRIPTIONS:
        raise argparse.ArgumentTypeError(f"unknown scheme {text!r}; choose auto, none or one of "
                                         f"{', '.join(TRANSCRIPTIONS)}")
    return text


def _split_tol(text: str):
    """--split-tol: an angle in rad, or none."""
    return "none" if text == "none" else _positive_float(text)


def add_parser(sub) -> None:
    from ocp.strategies import one_call

    defaults = defaults_of(one_call.solve)
    solve = sub.add_parser("solve", help="solve a task and write its Result")
    solve.add_argument("task", help=TASK_HELP)
    solve.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                       help=f"the dynamics: {', '.join(BACKENDS)} (default {DEFAULT_BACKEND}; a task file's robot "
                            "runs on pinocchio)")
    solve.add_argument("--contacts", choices=tuple(FORMULATIONS), default=defaults["contacts"],
                       help=f"how the contact forces enter the NLP (default {defaults['contacts']})")
    solve.add_argument("--inactive", choices=INACTIVE_POLICIES, default=defaults["inactive"],
                       help="non-active points: ignore (M1), give them forces (M2) or keep them above ground (M3) "
                            f"(default {defaults['inactive']})")
    mode = solve.add_mutually_exclusive_group()
    mode.add_argument("--pseudo-static", dest="pseudo_static", action="store_true", default=None,
                      help="solve without inertia first, then the full dynamics (PS+D; the default when every joint "
                           "has a motor)")
    mode.add_argument("--direct", dest="pseudo_static", action="store_false",
                      help="solve the full dynamics directly (D; the default when a joint has none, as the acrobot's "
                           "shoulder)")
    solve.add_argument("--warm-start", action="store_true",
                       help="start the dynamic stage from the pseudo-static multipliers too")
    solve.add_argument("--N", type=_positive_int, default=None,
                       help=f"collocation intervals (default: the task's; {Task.N} for a built-in task)")
    solve.add_argument("--T", type=_positive_float, default=None,
                       help=f"horizon in seconds (default: the task's; {Task.T:g} for a built-in task)")
    solve.add_argument("--no-compile", action="store_true",
                       help="evaluate derivatives in casadi's VM instead of compiled C")
    solve.add_argument("--transcription", choices=tuple(TRANSCRIPTIONS), default=defaults["transcription"],
                       help=f"the scheme: {', '.join(TRANSCRIPTIONS)} (default {defaults['transcription']})")
    solve.add_argument("--integrator", choices=tuple(MAX_STEP), default=None,
                       help="multiple_shooting: the integrator on each interval, explicit rk4 or implicit radau "
                            f"(Radau IIA, 3 stages) (default {MultipleShooting().integrator})")
    solve.add_argument("--substeps", type=_positive_int, default=None,
                       help="multiple_shooting: integrator steps per interval (default: steps of at most "
                            + ", ".join(f"{1000 * step:g} ms for {name}" for name, step in MAX_STEP.items()) + ")")
    solve.add_argument("--split-tol", type=_split_tol, default=None, metavar="TOL",
                       help="multiple_shooting with radau: halve each interval whose steps re-integrate the "
                            "midpoint rule's solution that starts the shooting further than TOL rad from CVODES; "
                            f"none: never (default {MultipleShooting().split_tol:g})")
    solve.add_argument("--solver", choices=SOLVERS, default=defaults["solver"],
                       help="the NLP solver: ipopt (MUMPS on the whole KKT matrix) or fatrop (a Riccati recursion "
                            "over the stages, for midpoint, multibody and multiple_shooting; converges on fewer "
                            f"tasks, see the README) (default {defaults['solver']})")
    solve.add_argument("--refine", type=_positive_float, default=None, metavar="TOL",
                       help="refine the grid until every interval re-integrates within TOL rad")
    solve.add_argument("--max-intervals", type=_positive_int, default=defaults["max_intervals"],
                       help=f"most intervals refinement may use (default {defaults['max_intervals']})")
    solve.add_argument("--coarse", type=_coarse, default=defaults["coarse"], metavar="N",
                       help="solve on N intervals first and start the full dynamics from it; none: never "
                            f"(default {defaults['coarse']}: a tenth of the intervals on a long grid, see ocp.solve)")
    solve.add_argument("--start-scheme", type=_start_scheme, default=defaults["start_scheme"], metavar="SCHEME",
                       help="solve with SCHEME first (PS+D) and start the full dynamics from it; none: never "
                            f"(default {defaults['start_scheme']}: the midpoint rule for multiple_shooting, see "
                            "ocp.solve)")
    solve.add_argument("--no-fidelity", dest="fidelity", action="store_false",
                       help="skip re-integrating the intervals with CVODES")
    verbosity = solve.add_mutually_exclusive_group()
    verbosity.add_argument("--verbose", dest="verbose", action="store_true", default=None,
                           help="print Ipopt's iterations")
    verbosity.add_argument("--quiet", dest="verbose", action="store_false", help="print only the summary")
    solve.add_argument("--out", type=_folder, required=True,
                       help="output folder; its outputs are replaced together once everything is written, "
                            "your own files in it are kept")
    solve.add_argument("--foot-margin", type=float, default=None, metavar="M",
                       help="m: keep the feet's centre of pressure this far inside the sole's ends, for a plan "
                            "that a real foot executes (getup execute --engine mujoco; default 0, the thesis's "
                            "removed foot; a task with the humanoid's feet only)")
    solve.add_argument("--no-figures", dest="figures", action="store_false",
                       help="write only the Result, not its figures and animation")
    solve.set_defaults(run=run, output_of=lambda args: args.out)


def run(args: argparse.Namespace) -> int:
    from ocp import catalog, strategies
    from ocp.transcriptions import transcription

    options = {k: v for k, v in (("substeps", args.substeps), ("integrator", args.integrator),
                                 ("split_tol", args.split_tol)) if v is not None}
    if options and args.transcription != "multiple_shooting":
        raise ValueError(f"--{next(iter(options)).replace('_', '-')} applies to --transcription multiple_shooting, "
                         f"not {args.transcription}")
    if options.get("split_tol") == "none":
        options["split_tol"] = None
    scheme = transcription(args.transcription, **options)
    task, model = catalog.resolve(args.task, backend=args.backend)  # a bad task is named before --out is touched
    if args.foot_margin is not None:
        task = with_foot_margin(task, args.foot_margin, given=True)
    pseudo_static = pseudo_static_default(task, model) if args.pseudo_static is None else args.pseudo_static
    verbose = sys.stdout.isatty() if args.verbose is None else args.verbose
    out = args.out
    # --out is checked and locked before the solve, so that nothing is solved only to be lost;
    # the old folder stays as it was until everything new is written.
    with staged(out) as stage:
        result = strategies.solve(
            task, model=model, backend=args.backend, contacts=args.contacts, inactive=args.inactive,
            pseudo_static=pseudo_static, N=args.N, T=args.T, verbose=verbose,
            warm_start=args.warm_start, compiled=not args.no_compile, transcription=scheme,
            refine=args.refine, max_intervals=args.max_intervals, fidelity=args.fidelity, coarse=args.coarse,
            start_scheme=args.start_scheme,
            solver=args.solver,
        )
        catalog.remember(result, args.task)  # `getup check` and `plot` rebuild a task file's robot from it
        with _writing(stage):
            result.save(stage)  # a failed solve is written too: its figures and page say FAILED
            if args.figures:
                from viz import write_outputs

                figures = write_outputs(result, stage)
    print(result.summary())
    print(f"wrote {out / 'result.npz'} and {out / 'result.json'}")
    if args.figures:
        print(f"wrote {', '.join(p.name for p in figures)} into {out}")
    if not result.success:
        print(f"getup solve: {args.task} did not converge: {result.failure}", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0
