"""The four reference motions executed in MuJoCo with real feet: open loop, feedback on the plan,
re-planned (RTI, or Ipopt with ``--modes ipopt``); and a static posture's contact forces against the plan's contact law.

    python benchmarks/execution.py [--tasks NAME ...] [--margin M] [--friction MU] [--modes ...] [--plans DIR]
    python benchmarks/execution.py --timesteps 0.001 0.0005 ... [--tasks NAME ...] [--plans DIR]

Each task is planned at N = 200 (the closed loop's 25 ms period) with the feet's centre of
pressure ``--margin`` m inside the sole (0.02 by default; 0 is the thesis's foot constraint)
and, with ``--friction``, the ankle's force within a friction coefficient below the floor's (a
friction margin), then run on MuJoCo over T + 1 s. Prints the tables and writes them as BENCHMARKS.md's section
"execution". With ``--timesteps``, instead: the feedback on each plan run at each MuJoCo step,
to show where the executed motion stops depending on the step (section "execution-timestep").
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

import robot
from ocp import mpc, strategies
from ocp.engines.execute import Hold, execute
from ocp.engines.mujoco import FOOT_MARGIN, TIMESTEP, MujocoPlant
from ocp.humanoid.tasks import TASK_NAMES, humanoid_task, with_foot, with_foot_margin
from ocp.result import Result

sys.path.insert(0, str(Path(__file__).parent))
from sections import machine, write_section  # noqa: E402

MODES = ("open_loop", "feedback", "rti")  # the controllers of the README's table


def _failed(run) -> str:
    failure = run.validation["simulation"]["failure"]
    return "-" if failure is None else f"{failure['time']:.2f} s: {failure['what']}"


def _row(task, how, run):
    engine = run.validation["engine"]
    failed = _failed(run)
    times = run.validation.get("mpc") or {}
    replans = "-"
    if times and times.get("mode") == "ipopt":
        replans = (f"{1000 * times['p50']:.0f} / {1000 * times['p95']:.0f} ({times['failed']} of "
                   f"{len(times['periods'])} Ipopt re-plans failed)")
    elif times:
        steps = sum(r["solver"] == "rti" for r in times["periods"])
        bad = sum(times["fallbacks"].values())  # each failed QP took a fallback (README, "Closed loop")
        replans = f"{1000 * times['p50']:.0f} / {1000 * times['p95']:.0f} ({bad} of {steps} QPs failed)"
    return (f"| {task} | {how} | {'yes' if run.success else 'no'} | {failed} | "
            f"{math.degrees(engine['worst_tilt']):.2f} | {1000 * engine['worst_slip']:.1f} | {replans} |")


def static_table(model, timestep: float = TIMESTEP) -> list[str]:
    """Each lying posture held still 1.5 s: the supports' normal forces, law against MuJoCo."""
    lines = ["| posture | point | law F_n (N) | MuJoCo F_n (N) | MuJoCo F_t (N) |", "| --- | --- | --- | --- | --- |"]
    for name, end in (("supine_to_standing", "start"), ("prone_to_standing", "start")):
        task = humanoid_task(name)
        q = np.array(getattr(task, end))
        heights = np.array(model.points(q))[1]
        run = MujocoPlant(model, task, timestep=timestep).run(q, np.zeros(model.nq), Hold(model, task, q),
                                                              0.002, 1.5)
        held = run.forces[-100:].mean(axis=0)
        supports = {p: float(np.array(task.contact.forces(heights[model.point_index(p)], 0.0)).ravel()[1])
                    for p in task.contacts}
        # at rest the law's friction is zero: the sole carries the rest of the weight, straight up
        supports["sole"] = model.total_mass * 9.81 - sum(supports.values())
        for point, law in supports.items():
            k = model.point_index(point if point != "sole" else "ankle")
            lines.append(f"| {name.split('_')[0]} | {point} | {law:.0f} | {held[k, 1]:.0f} | {held[k, 0]:.0f} |")
    return lines


BEFORE = 0.1  # s: how long before a failure the forces are compared
LOADED = 50.0  # N: a support the plan loads this much should touch MuJoCo's floor


def at_failure(name, plan, run) -> list[str]:
    """Rows of a failed run, BEFORE s before its failure: each planned support's height and
    normal force in the plan against MuJoCo's, and the ankle torque planned and executed."""
    failure = run.validation["simulation"]["failure"]
    if failure is None:
        return []
    t = max(failure["time"] - BEFORE, 0.0)
    j = min(int(t / (plan.t[1] - plan.t[0])), len(plan.u) - 1)  # the plan's interval
    i = min(int(np.searchsorted(run.t, t)), len(run.u) - 1)  # MuJoCo's output step
    names = list(plan.point_names)
    supports = [(p, float(plan.points[j][1][names.index(p)]), plan.forces[j, names.index(p), 1],
                 run.forces[i, names.index(p), 1]) for p in plan.definition.contacts]
    supports.append(("sole", 0.0, plan.base_reaction[j, 1], run.base_reaction[i, 1]))
    return [f"| {name} | {t:.2f} | {point} | {1000 * height:.1f} | {planned:.0f} | {executed:.0f} | "
            f"{plan.u[j, 0]:.1f} | {run.u[i, 0]:.1f} |" for point, height, planned, executed in supports]


def plan_for(name, model, margin, friction, plans):
    """The task's plan at N = 200 under the foot's margins (kept in ``plans`` if given), and
    the task re-plans use (the whole sole)."""
    base = humanoid_task(name).with_options(N=200)
    task = with_foot_margin(base, margin)
    mu = "" if friction is None else f"_mu_{friction:g}"
    if mu:
        task = with_foot(task, mu=friction)
    kept = plans / f"{name}_margin_{margin:g}{mu}" if plans else None
    if kept and (kept / "result.json").is_file() and Result.load(kept).definition == task:
        plan = Result.load(kept)
    else:
        plan = strategies.solve(task, model=model, fidelity=False)
        if kept:
            plan.save(kept)
    print(plan.summary(), flush=True)
    return plan, base


def timestep_table(args, model) -> str:
    """Feedback on each plan at each MuJoCo step: the executed motion against the step."""
    lines = [f"## MuJoCo's time step (`python benchmarks/execution.py --timesteps ...`, {time.strftime('%Y-%m-%d')})",
             "", f"{machine()}. Each task planned at N = 200 with the feet's centre of pressure {args.margin:g} m "
             "inside the sole, run on MuJoCo over T + 1 s with feedback on the plan, at each time step (the "
             f"plant's default: {1000 * TIMESTEP:g} ms). Sole off the floor: the share of the plan's T "
             "(2 ms samples) in which neither sole sphere touches; supports off: the share of the samples "
             f"in which a support the plan loads with more than {LOADED:g} N carries nothing in MuJoCo (it bounces, or has not reached the floor); "
             "MuJoCo (s): the run's wall time, "
             "controller included.", "",
             "| task | step (ms) | reaches the goal | failure | worst tilt (deg) | worst slip (mm) | sole off the floor (%) "
             "| supports off (%) | MuJoCo (s) |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in args.tasks:
        plan, _ = plan_for(name, model, args.margin, args.friction, args.plans)
        for step in args.timesteps:
            run = execute(plan, model, engine="mujoco", controller="feedback", settle=1.0, timestep=step)
            sim, engine = run.validation["simulation"], run.validation["engine"]
            sole = np.asarray(run.series["sole"])
            t = np.asarray(run.t[:-1])  # each output step's start, where its forces were read
            during = t <= plan.t[-1]
            off = float(np.mean(sole[during][:, [1, 3]].sum(axis=1) <= 0.0))
            # the other supports: samples where the plan's carries LOADED N and MuJoCo's nothing
            k = [list(plan.point_names).index(p) for p in plan.definition.contacts]
            interval = np.minimum((t[during] / (plan.t[1] - plan.t[0])).astype(int), len(plan.u) - 1)
            loaded = plan.forces[interval][:, k, 1] > LOADED
            bounce = float(np.mean(run.forces[during][:, k, 1][loaded] <= 0.0)) if loaded.any() else 0.0
            lines.append(f"| {name} | {1000 * step:g} | {'yes' if run.success else 'no'} | {_failed(run)} | "
                         f"{math.degrees(engine['worst_tilt']):.2f} | {1000 * engine['worst_slip']:.1f} | "
                         f"{100 * off:.1f} | {100 * bounce:.1f} | {sim['wall_time']:.1f} |")
            print(lines[-1], flush=True)
    for step in args.timesteps:
        lines += ["", f"Static postures held still at a {1000 * step:g} ms step (as in \"Plans executed in MuJoCo\"):", ""]
        lines += static_table(model, step)
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    parser.add_argument("--margin", type=float, default=FOOT_MARGIN)
    parser.add_argument("--friction", type=float, default=None,
                        help="the planned foot's friction coefficient (default: the floor's, the thesis's mu)")
    parser.add_argument("--modes", nargs="+", default=list(MODES), choices=[*MODES, "ipopt"],
                        help="open_loop, feedback (a PD on the plan), rti (one SQP step per period), ipopt (a "
                             "full re-solve per period, stopped at 100 iterations); default: the first three")
    parser.add_argument("--plans", type=Path, default=None,
                        help="a folder to keep the plans in and take them from on the next run")
    parser.add_argument("--timesteps", nargs="+", type=float, default=None,
                        help="instead of the controllers' table: feedback on each plan at each of these MuJoCo steps (s)")
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    if args.timesteps:
        text = timestep_table(args, model)
        print(text)
        print(f"wrote {write_section('execution-timestep', text)}")
        return
    static = static_table(model)  # first: the quick part fails before the long one
    print("\n".join(static), flush=True)
    lines = [f"## Plans executed in MuJoCo with real feet (`python benchmarks/execution.py`, {time.strftime('%Y-%m-%d')})",
             "", f"{machine()}. Each task planned at N = 200 with the feet's centre of pressure {args.margin:g} m "
             "inside the sole"
             + (f" and the ankle's force within a friction coefficient of {args.friction:g} (the floor's: 1)"
                if args.friction is not None else "")
             + ", run on MuJoCo (a foot free in the plane) over T + 1 s: the plan's torques (open "
             "loop), plus a PD on the plan (feedback), re-planned every 25 ms from MuJoCo's joints by one SQP step "
             "on the whole sole (rti; a failed QP takes the fallbacks of `getup mpc`, the shifted previous plan "
             "last)" + (" or by Ipopt from the shifted previous re-plan (ipopt: at most 100 iterations, a failed "
                        "re-plan ends the run)" if "ipopt" in args.modes else "")
             + ". A run reaches the goal with every joint within 2 deg, rates under 0.05 rad/s, the "
             "foot within 1 deg of flat and 5 mm of where it started.", "",
             "| task | controller | reaches the goal | failure | worst tilt (deg) | worst slip (mm) | re-plan p50 / p95 (ms), failed QPs |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    diagnosis = ["", f"Where feedback fails, {BEFORE:g} s before: each planned support's height and normal force, planned "
              "and in MuJoCo, and the ankle torque (the sole's height is the ankle's):", "",
              "| task | t (s) | support | planned height (mm) | planned F_n (N) | MuJoCo F_n (N) | planned ankle "
              "torque (N m) | MuJoCo ankle torque (N m) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    uses = ["", "How the plans use the foot (the removed foot of §3.6, the plan's base reaction and ankle torque):", "",
            "| task | largest planned \\|F_t\\| / F_n | planned centre of pressure (m, toe < 0) | smallest F_n (N) |",
            "| --- | --- | --- | --- |"]
    for name in args.tasks:
        plan, base = plan_for(name, model, args.margin, args.friction, args.plans)
        force = plan.base_reaction
        cop = plan.u[:, 0] / force[:, 1]
        uses.append(f"| {name} | {np.max(np.abs(force[:, 0]) / force[:, 1]):.3f} | {cop.min():.3f} to {cop.max():.3f} | "
                    f"{force[:, 1].min():.0f} |")
        for how in args.modes:
            if how in mpc.MODES:
                run = mpc.closed_loop(plan, model, engine="mujoco", mode=how, open_loop=False,
                                      replan_task=base)["closed_loop"]  # re-plans on the whole sole
            else:
                run = execute(plan, model, engine="mujoco", controller=how, settle=1.0)
            lines.append(_row(name, how.replace("_", " "), run))
            print(lines[-1], flush=True)
            if how == "feedback":
                diagnosis += at_failure(name, plan, run)
    lines += (diagnosis if len(diagnosis) > 5 else []) + uses + ["", "Static postures held still (the plan's static torques and a PD), the last 0.2 s of 1.5 s:", ""]
    lines += static
    text = "\n".join(lines) + "\n"
    print(text)
    # the default margin's run is the section the README quotes; any other margin's is a section of its own
    name = "execution" if args.margin == FOOT_MARGIN else f"execution-margin-{args.margin:g}"
    name += "" if args.friction is None else f"-friction-{args.friction:g}"
    name += "-ipopt" if "ipopt" in args.modes else ""  # a run with Ipopt's re-plans is kept beside the README's
    print(f"wrote {write_section(name, text)}")


if __name__ == "__main__":
    main()
