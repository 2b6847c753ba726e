"""Re-plan times of the closed loop (issue 10): supine to standing pushed on the trunk.

Plans the task (Pinocchio, PS+D, augmented, minimal, N intervals), then simulates it pushed and
re-planned every period by :func:`ocp.mpc.closed_loop` for each horizon, and prints and writes
(BENCHMARKS.md, section "mpc") the p50, p95 and largest re-plan wall time, the iterations, and
how each run ended, with the open loop's end.

    python benchmarks/mpc.py [--N 200] [--horizons 40,full] [--modes ipopt,rti] [--hessians cost,exact]
                             [--cost-qpsols hpipm,osqp] [--dampings 0.1] [--hpipm-modes robust,speed_abs]
                             [--push trunk,-80,0,2.5,0.2]

Modes: ``ipopt`` re-solves fully every period; ``rti`` takes one SQP step per period (its
first period is an Ipopt solve, not counted in its times; the QP's own share is reported),
once per Hessian of ``--hessians`` (the exact one with ProxQP; the cost Hessian once per QP
solver of ``--cost-qpsols`` and damping of ``--dampings``, and with HPIPM once per mode of
``--hpipm-modes``). A QP that fails is replaced by the RTI's fallbacks (ocp.mpc.FALLBACKS),
counted in the table.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from datetime import date

import numpy as np

import robot
from ocp import mpc
from ocp.humanoid import humanoid_task
from ocp.problem import Problem
from ocp.fidelity.simulate import parse_push
from ocp.mpc.stagewise import SOLVER_OPTIONS

sys.path.insert(0, os.path.dirname(__file__))
from sections import machine, write_section  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--N", type=int, default=200)
    parser.add_argument("--horizons", default="40,full", help="comma-separated intervals, or full (the remainder)")
    parser.add_argument("--modes", default="ipopt,rti", help="comma-separated: ipopt, rti")
    parser.add_argument("--hessians", default="cost,exact", help="comma-separated, for rti: cost, exact")
    parser.add_argument("--cost-qpsols", default=mpc.QPSOL["cost"], help="comma-separated, for the cost Hessian")
    parser.add_argument("--dampings", default=str(mpc.DAMPING), help="comma-separated, for the cost Hessian")
    parser.add_argument("--hpipm-modes", default=SOLVER_OPTIONS["mode"], help="comma-separated HPIPM modes")
    parser.add_argument("--push", default="trunk,-80,0,2.5,0.2")
    args = parser.parse_args()
    push = parse_push(args.push)
    horizons = [None if h == "full" else int(h) for h in args.horizons.split(",")]
    modes = args.modes.split(",")
    for mode in modes:
        if mode not in mpc.MODES:
            parser.error(f"--modes: unknown mode {mode!r} (one of {', '.join(mpc.MODES)})")
    hessians = args.hessians.split(",")
    for hessian in hessians:
        if hessian not in mpc.HESSIANS:
            parser.error(f"--hessians: unknown Hessian {hessian!r} (one of {', '.join(mpc.HESSIANS)})")
    try:
        dampings = [float(d) for d in args.dampings.split(",")]
    except ValueError:
        parser.error(f"--dampings: not numbers: {args.dampings!r}")
    qpsols = args.cost_qpsols.split(",")
    settings = [(mode, h, qp, d, hm) for mode in modes for h in (hessians if mode == "rti" else [None])
                for qp in (qpsols if h == "cost" else [None]) for d in (dampings if h == "cost" else [None])
                for hm in (args.hpipm_modes.split(",") if qp == "hpipm" else [None])]

    model = robot.humanoid("pinocchio")
    plan = Problem(humanoid_task("supine_to_standing").with_options(N=args.N), model).solve()
    if not plan.success:
        print(f"the plan failed: {plan.failure}", file=sys.stderr)
        return 1
    load = os.getloadavg()[0]
    rows, opened = [], None
    for mode, hessian, qpsol, damping, hpipm_mode in settings:
        options = {**SOLVER_OPTIONS, "mode": hpipm_mode} if hpipm_mode else None
        for horizon in horizons:
            t0 = time.perf_counter()
            runs = mpc.closed_loop(plan, model, push=push, horizon=horizon, open_loop=opened is None, mode=mode,
                                   hessian=hessian or "cost", qpsol=qpsol, damping=damping or mpc.DAMPING,
                                   qpsol_options=options,
                                   log=lambda line: print(line, flush=True) if not line.startswith("period") or
                                   line.split()[1].endswith("0") else None)
            opened = opened or runs.get("open_loop")
            closed = runs["closed_loop"]
            m = closed.validation["mpc"]
            timed = [p for p in m["periods"] if mode == "ipopt" or p["solver"] == "rti"]
            its = [p["iterations"] for p in timed] or [0]
            label = (mode if mode == "ipopt" else f"rti, exact Hessian ({m['qpsol']})" if hessian == "exact" else
                     f"rti, cost Hessian damped by {damping:g} ({m['qpsol']}"
                     f"{f', {hpipm_mode}' if hpipm_mode else ''})")
            rows.append((label, horizon, closed, m, its, timed, time.perf_counter() - t0))
    lines = [
        "## Closed loop: re-plan times",
        "",
        f"`python benchmarks/mpc.py --N {args.N} --horizons {args.horizons} --modes {args.modes} --hessians "
        f"{args.hessians} --cost-qpsols {args.cost_qpsols} --dampings {args.dampings} --hpipm-modes {args.hpipm_modes} "
        f"--push {args.push}` on "
        f"{date.today()}; "
        f"{machine()}; load average {load:.1f} when it started (the machine is shared: times are wall times).",
        f"supine → standing planned at N = {args.N} (a re-plan every {1000 * plan.t[-1] / args.N:.0f} ms), pushed "
        f"{push.describe()}, simulated for T + 1 s. ipopt: every period one Ipopt re-solve warm-started from the "
        f"shifted previous solution (primal and dual). rti: every period one SQP step from it, one QP (its first "
        f"period's Ipopt solve is not counted): on the cost's Hessian damped on the states and torques (the "
        f"default damping is {mpc.DAMPING:g}), or on the exact Lagrangian Hessian; \"QP\" is the QP solver's share (with HPIPM, the stage-wise "
        f"reduction included); HPIPM in its `robust` mode (the default) or `speed_abs`. A failed QP is replaced by "
        f"the RTI's fallbacks ({', '.join(mpc.FALLBACKS)}), counted in the table.",
        "",
        "| mode | horizon | p50 (ms) | p95 (ms) | max (ms) | QP p50 (ms) | iterations p50 / max | re-plans | "
        "failed QPs replaced by | end of the run |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for mode, horizon, closed, m, its, timed, _ in rows:
        label = "the remainder (N intervals)" if horizon is None else f"{horizon} intervals ({horizon * plan.t[-1] / args.N:g} s)"
        qp = [p["qp_time"] for p in timed if "qp_time" in p]
        taken = ", ".join(f"{n} {name}" for name, n in m.get("fallbacks", {}).items() if n) or \
            ("none" if "fallbacks" in m else "-")
        lines.append(f"| {mode} | {label} | {1000 * m['p50']:.1f} | {1000 * m['p95']:.1f} | {1000 * m['max']:.1f} | "
                     f"{f'{1000 * np.median(qp):.1f}' if qp else '-'} | {int(np.median(its))} / {max(its)} | "
                     f"{len(m['periods'])} | {taken} | {mpc.summary(closed).split(';')[0]} |")
    sim = opened.validation["simulation"]
    fail = sim["failure"]
    lines += ["", "The open loop (the plan's torques replayed under the same push): "
                  + (f"fails at t = {fail['time']:.2f} s ({fail['what']})." if fail else
                     f"ends {math.degrees(max(sim['final_angle_errors'])):.1f} deg from the goal.")]
    text = "\n".join(lines)
    print(text)
    write_section("mpc", text)
    return 0 if all(r[2].success for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
