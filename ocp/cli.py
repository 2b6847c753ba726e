"""The ``getup`` command line: list tasks, solve them, report on the dynamics backends.

Exit codes (README, "Exit codes"): 0 success, 1 the solve did not converge (its Result is still
written, marked FAILED), 2 bad input, 3 the output could not be written, 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from pathlib import Path

from ocp.storage import FIGURE_FILES, RESULT_FILES, OutputError, staged
from robot import BACKENDS, DEFAULT_BACKEND

DID_NOT_CONVERGE, BAD_INPUT, CANNOT_WRITE, INTERRUPTED = 1, 2, 3, 130


def _integer(text: str, least: int, what: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
    return value


def _positive_int(text: str) -> int:
    return _integer(text, 1, "a positive integer")


def _nonnegative_int(text: str) -> int:
    return _integer(text, 0, "a non-negative integer")


def _folder(text: str) -> Path:
    if not text.strip():  # Path("") is the current folder: never what was meant
        raise argparse.ArgumentTypeError("must name a folder, got ''")
    return Path(text)


def _coarse(text: str):
    """--coarse: a number of intervals, 0 for none, or auto."""
    if text == "auto":
        return text
    value = _nonnegative_int(text)
    return value or None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _report(args: argparse.Namespace) -> int:
    from robot.report import dynamics_report

    print(dynamics_report(states=args.states, seed=args.seed))
    return 0


def _weight(value) -> str:
    return f"({', '.join(f'{x:g}' for x in value)})" if isinstance(value, tuple) else f"{value:g}"


def _tasks(args: argparse.Namespace) -> int:
    from ocp.humanoid import BENCHMARKS

    for name, (start, goal, contacts, w) in BENCHMARKS.items():
        # Under the cost terms' names, which solve(weights=...) and `getup sweep --grid` take.
        weights = ", ".join(f"{term} {_weight(value)}" for term, value in w.as_mapping().items())
        print(f"{name:<20s} {start} -> {goal}; contacts {', '.join(contacts)}; weights {weights}")
    return 0


def _solve(args: argparse.Namespace) -> int:
    from ocp.solver import solve
    from ocp.humanoid import TASK_NAMES

    from ocp.transcriptions import transcription

    if args.task not in TASK_NAMES:
        raise ValueError(f"unknown task {args.task!r}; `getup tasks` lists them: {', '.join(TASK_NAMES)}")
    if args.substeps is not None and args.transcription != "multiple_shooting":
        raise ValueError(f"--substeps applies to --transcription multiple_shooting, not {args.transcription}")
    scheme = transcription(args.transcription, **({} if args.substeps is None else {"substeps": args.substeps}))
    # (an unknown scheme is named before the output folder is touched)
    verbose = sys.stdout.isatty() if args.verbose is None else args.verbose
    out = args.out
    # --out is checked and locked before the solve, so that nothing is solved only to be lost;
    # the old folder stays as it was until everything new is written.
    with staged(out) as stage:
        result = solve(
            args.task, backend=args.backend, contacts=args.contacts, inactive=args.inactive,
            pseudo_static=args.pseudo_static, N=args.N, T=args.T, verbose=verbose,
            warm_start=args.warm_start, compiled=not args.no_compile, transcription=scheme,
            refine=args.refine, max_intervals=args.max_intervals, fidelity=args.fidelity, coarse=args.coarse,
        )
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


def _plot(args: argparse.Namespace) -> int:
    from ocp.result import Result
    from viz import write_outputs

    out = args.out or args.result
    result = Result.load(args.result)  # a missing or corrupt Result is reported before anything is written
    into_own = _identity(out) == _identity(args.result)
    with staged(out, replaces=FIGURE_FILES) as stage:
        if into_own:
            result = Result.load(out)  # again, under the lock: the figures match the Result beside them
        elif any((out / name).exists() for name in RESULT_FILES):
            raise ValueError(f"{out} holds another saved Result, which these figures would not match; "
                             "plot into another folder or into the Result's own")
        with _writing(stage):
            paths = write_outputs(result, stage)
    for path in paths:
        print(f"wrote {out / path.name}")
    return 0


@contextlib.contextmanager
def _writing(stage: Path):
    """Any OSError while writing into the staging folder is an OutputError (exit 3); staged()
    then names the files under --out as the user gave it."""
    try:
        yield
    except OSError as err:
        raise OutputError.from_oserror(err.filename or stage, err) from None


def _output_of(args: argparse.Namespace) -> Path | None:
    """The folder a command writes into, if any."""
    if args.command == "solve":
        return args.out
    if args.command == "plot":
        return args.out or args.result
    if args.command == "mpc":
        return args.out
    return None


def _identity(path) -> tuple[int, int] | None:
    """Which folder is at ``path`` now (None if none): tells whether an interrupted run replaced it."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _check(args: argparse.Namespace) -> int:
    from ocp import fidelity
    from ocp.result import Result

    result = Result.load(args.result)
    report = fidelity.check(result)
    print(f"{result.task}: {fidelity.summary(report)}")
    if args.tol is not None and not report["max_angle_error"] <= args.tol:
        print(f"getup check: an interval's angle error is above {args.tol:g} rad", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0


def _show(args: argparse.Namespace) -> int:
    import time

    from ocp.result import Result
    from viz.animation import show

    result = Result.load(args.result)
    show(result, open_browser=args.open)
    print(f"playing {result.task}; serving for {args.seconds:g} s (Ctrl-C to stop)")
    try:
        time.sleep(args.seconds)
    except KeyboardInterrupt:
        pass
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from ocp.sweeps import parse_grid, sweep

    grid = parse_grid(args.grid)  # an unknown name or a bad value is named before anything starts
    try:
        rows = sweep(args.task, grid, out=args.out, scheduler=args.scheduler, workers=args.workers,
                     resume=args.resume)
    except KeyboardInterrupt:
        print(f"getup sweep: the finished runs are kept in {args.out}; --resume continues the sweep", file=sys.stderr)
        raise
    failed = [r for r in rows if not r.get("success")]
    print(f"wrote {len(rows)} rows to {args.out / 'runs.csv'} ({len(rows) - len(failed)} succeeded, "
          f"{len(failed)} failed) and their Results under {args.out / 'runs'}")
    if failed:
        print(f"getup sweep: {len(failed)} run(s) failed: " + "; ".join(
            f"{r['run']} {r.get('failure') or r.get('status')}" for r in failed[:5]), file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0


MPC_OUTPUTS = frozenset({"plan", "closed_loop", "open_loop", "tracking.png", "resolve_times.png", "animation.html"})


def _mpc(args: argparse.Namespace) -> int:
    from ocp.humanoid import TASK_NAMES, humanoid_task
    from ocp.simulate import link_index, parse_push

    if args.task not in TASK_NAMES:
        raise ValueError(f"unknown task {args.task!r}; `getup tasks` lists them: {', '.join(TASK_NAMES)}")
    import robot

    model = robot.humanoid(args.backend)
    push = None if args.push is None else parse_push(args.push)
    if push is not None:
        link_index(model, push.link)  # an unknown link is named before anything is solved
    task = humanoid_task(args.task).with_options(N=args.N, **({} if args.T is None else {"T": args.T}))
    if args.horizon is not None and args.horizon > task.N:
        raise ValueError(f"--horizon {args.horizon} is longer than the task's {task.N} intervals")
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise ValueError(f"--settle must be a non-negative number of seconds, got {args.settle}")
    from ocp import mpc

    damping = args.damping or mpc.DAMPING
    if args.mode == "rti":
        try:
            mpc.rti_qpsol(args.qpsol, args.hessian, damping)
        except ValueError as e:
            raise ValueError(f"--{e}") from None
    if push is not None and push.start >= task.T + args.settle:
        raise ValueError(f"--push starts at {push.start:g} s, after the run ends ({task.T + args.settle:g} s)")
    out = args.out
    with staged(out, replaces=MPC_OUTPUTS) as stage:  # checked and locked before any work
        from ocp.problem import Problem

        print(f"planning {args.task} (N = {task.N}, T = {task.T:g} s) ...", flush=True)
        plan = Problem(task, model=model).solve(fidelity=False)
        print(plan.summary(), flush=True)
        if not plan.success:
            with _writing(stage):
                plan.save(stage / "plan")
            print(f"getup mpc: the plan of {args.task} did not converge: {plan.failure}", file=sys.stderr)
            return DID_NOT_CONVERGE
        runs = mpc.closed_loop(plan, model, push=push, horizon=args.horizon, settle=args.settle, mode=args.mode,
                               qpsol=args.qpsol, hessian=args.hessian, damping=damping,
                               log=lambda line: print(line, flush=True))
        with _writing(stage):
            plan.save(stage / "plan")
            for name, result in runs.items():
                result.save(stage / name)  # a failed run is written too, marked FAILED
            if args.figures:
                from viz.closed_loop import export_html, write_figures

                write_figures(plan, runs["closed_loop"], runs["open_loop"], stage)
                export_html(runs["closed_loop"], plan, stage / "animation.html")
    for name, result in runs.items():
        print(f"{name}: {mpc.summary(result)}")
    print(f"wrote {out / 'plan'}, {out / 'closed_loop'} and {out / 'open_loop'}"
          + (f", tracking.png, resolve_times.png and animation.html into {out}" if args.figures else ""))
    if not runs["closed_loop"].success:
        print(f"getup mpc: the closed loop did not stand up: {runs['closed_loop'].failure}", file=sys.stderr)
        return DID_NOT_CONVERGE
    return 0


class _Parser(argparse.ArgumentParser):
    """Bad arguments get one line that names them (argparse would print the whole usage first)."""

    def error(self, message):
        self.exit(BAD_INPUT, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def main(argv: list[str] | None = None) -> int:
    parser = _Parser(prog="getup", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    report = sub.add_parser("report", help="compare the two dynamics backends and print their casadi graph sizes")
    report.add_argument("--states", type=_positive_int, default=100, help="random states to compare (default 100)")
    report.add_argument("--seed", type=_nonnegative_int, default=0, help="seed of the random states (default 0)")
    report.set_defaults(run=_report)

    tasks = sub.add_parser("tasks", help="list the benchmark tasks")
    tasks.set_defaults(run=_tasks)

    solve = sub.add_parser("solve", help="solve a task and write its Result")
    solve.add_argument("task", help="task name (see `getup tasks`)")
    solve.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                       help=f"the dynamics: {', '.join(BACKENDS)} (default {DEFAULT_BACKEND})")
    solve.add_argument("--contacts", choices=("embedded", "augmented"), default="augmented")
    solve.add_argument("--inactive", choices=("minimal", "all", "guard"), default="minimal",
                       help="non-active points: ignore (M1), give them forces (M2) or keep them above ground (M3)")
    mode = solve.add_mutually_exclusive_group()
    mode.add_argument("--pseudo-static", dest="pseudo_static", action="store_true", default=True,
                      help="solve without inertia first, then the full dynamics (PS+D, default)")
    mode.add_argument("--direct", dest="pseudo_static", action="store_false", help="solve the full dynamics directly (D)")
    solve.add_argument("--warm-start", action="store_true", help="start the dynamic stage from the pseudo-static multipliers too")
    solve.add_argument("--N", type=_positive_int, default=None, help="collocation intervals (default 100)")
    solve.add_argument("--T", type=_positive_float, default=None, help="horizon in seconds (default 5)")
    solve.add_argument("--no-compile", action="store_true", help="evaluate derivatives in casadi's VM instead of compiled C")
    solve.add_argument("--transcription", default="midpoint",
                       help="the scheme: midpoint (default), hermite_simpson, multibody, multiple_shooting")
    solve.add_argument("--substeps", type=_positive_int, default=None,
                       help="multiple_shooting: RK4 steps per interval (default: steps of at most 0.8 ms)")
    solve.add_argument("--refine", type=_positive_float, default=None, metavar="TOL",
                       help="refine the grid until every interval re-integrates within TOL rad")
    solve.add_argument("--max-intervals", type=_positive_int, default=1000, help="most intervals refinement may use")
    solve.add_argument("--coarse", type=_coarse, default="auto", metavar="N",
                       help="solve on N intervals first and start the full dynamics from it; 0: never "
                            "(default: N / 10 above 1000 intervals)")
    solve.add_argument("--no-fidelity", dest="fidelity", action="store_false",
                       help="skip re-integrating the intervals with CVODES")
    verbosity = solve.add_mutually_exclusive_group()
    verbosity.add_argument("--verbose", dest="verbose", action="store_true", default=None, help="print Ipopt's iterations")
    verbosity.add_argument("--quiet", dest="verbose", action="store_false", help="print only the summary")
    solve.add_argument("--out", type=_folder, required=True,
                       help="output folder; its outputs are replaced together once everything is written, "
                            "your own files in it are kept")
    solve.add_argument("--no-figures", dest="figures", action="store_false",
                       help="write only the Result, not its figures and animation")
    solve.set_defaults(run=_solve)

    plot = sub.add_parser("plot", help="write the figures and the offline animation of a saved Result")
    plot.add_argument("result", type=_folder, help="folder written by `getup solve`")
    plot.add_argument("--out", type=_folder, default=None, help="output folder (default: the Result's)")
    plot.set_defaults(run=_plot)

    check = sub.add_parser("check", help="re-integrate a saved Result's intervals and print how far the dynamics drift")
    check.add_argument("result", type=_folder, help="folder written by `getup solve`")
    check.add_argument("--tol", type=_positive_float, default=None, help="exit 1 if an interval's angle error is above TOL rad")
    check.set_defaults(run=_check)

    show = sub.add_parser("show", help="play a saved Result in a live meshcat viewer")
    show.add_argument("result", type=_folder, help="folder written by `getup solve`")
    show.add_argument("--open", action="store_true", help="open the viewer in a browser")
    show.add_argument("--seconds", type=_positive_float, default=3600.0, help="how long to serve (default 3600)")
    show.set_defaults(run=_show)

    sweep = sub.add_parser("sweep", help="solve a task over a grid of settings on Dask and write a table of runs")
    sweep.add_argument("task", help="task name (see `getup tasks`)")
    sweep.add_argument("--grid", action="append", required=True, metavar="NAME=V1,V2,...",
                       help="values of one setting (repeat for more; one value fixes it): a weight (L_u a factor "
                            "on W_u, L_qd, L_qdd, L_yH), F0, kappa, mu, xdot_ref, foot.a01, foot.a02, foot.mu, T, N, "
                            "backend, transcription, contacts, inactive, mode (PS+D or D), max_iter")
    sweep.add_argument("--out", type=_folder, required=True, help="the sweep's folder: runs.csv and runs/<id>/")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a running Dask scheduler (tcp://host:port); default: a local cluster")
    sweep.add_argument("--workers", type=_positive_int, default=None,
                       help="local cluster: single-threaded workers (default: one per core)")
    sweep.add_argument("--resume", action="store_true", help="continue the sweep in --out, skipping finished runs")
    sweep.set_defaults(run=_sweep)

    mpc = sub.add_parser("mpc", help="simulate a plan pushed, re-planned every period and replayed open loop")
    mpc.add_argument("task", help="task name (see `getup tasks`)")
    mpc.add_argument("--push", default=None, metavar="LINK,FX,FY,T0,DT",
                     help="a force (FX, FY in N) at a link's centre of mass (shank, thigh, trunk, upper_arm, forearm) "
                          "from T0 for DT seconds")
    mpc.add_argument("--out", type=_folder, required=True,
                     help="output folder: plan/, closed_loop/, open_loop/ (saved Results), figures, animation.html; "
                          "they are replaced together once everything is written, your own files in it are kept")
    mpc.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                     help=f"the dynamics: {', '.join(BACKENDS)} (default {DEFAULT_BACKEND})")
    mpc.add_argument("--N", type=_positive_int, default=200,
                     help="intervals of the plan (default 200: the re-plan's period is T / N)")
    mpc.add_argument("--T", type=_positive_float, default=None, help="horizon of the task, s (default 5)")
    mpc.add_argument("--horizon", type=_positive_int, default=None,
                     help="intervals of each re-plan (default: the task's remaining ones)")
    mpc.add_argument("--settle", type=float, default=1.0, help="s to go on after the task's end (default 1)")
    mpc.add_argument("--mode", choices=("ipopt", "rti"), default="ipopt",
                     help="ipopt: a full re-solve every period; rti: one SQP step per period (default ipopt)")
    mpc.add_argument("--hessian", choices=("cost", "exact"), default="cost",
                     help="the rti mode's Hessian: the cost's, damped (default), or the exact Lagrangian's")
    mpc.add_argument("--damping", type=_positive_float, default=None,
                     help="the cost Hessian's damping on the states and torques (default ocp.mpc.DAMPING)")
    mpc.add_argument("--qpsol", default=None,
                     help="the rti mode's QP solver, a casadi conic (default hpipm on the cost Hessian, proxqp on the exact)")
    mpc.add_argument("--no-figures", dest="figures", action="store_false", help="write only the Results")
    mpc.set_defaults(run=_mpc)

    args = parser.parse_args(argv)  # argument errors exit 2 here, naming the argument
    out = _output_of(args)
    before = _identity(out) if out else None
    try:
        return args.run(args)
    except KeyboardInterrupt:
        where = ""
        if out:
            where = f"; {out} left as it was" if _identity(out) == before else f" after {out} was written"
        print(f"getup {args.command}: interrupted{where}", file=sys.stderr)
        return INTERRUPTED
    except OutputError as err:
        print(f"getup {args.command}: could not write output: {err}", file=sys.stderr)
        return CANNOT_WRITE
    except (ValueError, FileNotFoundError, ImportError, RuntimeError) as err:
        print(f"getup {args.command}: error: {err}", file=sys.stderr)
        return BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
