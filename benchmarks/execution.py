"""The four reference motions executed in MuJoCo with real feet: open loop, feedback on the plan,
re-planned (RTI, or Ipopt with ``--modes ipopt``); and a static posture's contact forces against the plan's contact law.

    python benchmarks/execution.py [--tasks NAME ...] [--margin M] [--friction MU] [--modes ...] [--plans DIR]
    python benchmarks/execution.py --timesteps 0.001 0.0005 ... [--tasks NAME ...] [--plans DIR]
    python benchmarks/execution.py --servo-study [--tasks NAME ...] [--plans DIR]

Each task is planned at N = 200 (the closed loop's 25 ms period) with the feet's centre of
pressure ``--margin`` m inside the sole (0.02 by default; 0 is the thesis's foot constraint)
and, with ``--friction``, the ankle's force within a friction coefficient below the floor's (a
friction margin), then run on MuJoCo over T + 1 s. Prints the tables and writes them as BENCHMARKS.md's section
"execution". With ``--timesteps``, instead: the feedback on each plan run at each MuJoCo step,
to show where the executed motion stops depending on the step (section "execution-timestep").
With ``--servo-study``: the feedback on each plan with stiffer servos on the arms, softer contacts
at the points, and (lying-down tasks) a plan under a contact law that carries almost nothing from
a distance, to show what makes the lying-down tasks tip (section "execution-servo").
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
from ocp.engines.mujoco import FOOT_MARGIN, SOLREF, TIMESTEP, MujocoPlant
from ocp.humanoid.tasks import TASK_NAMES, humanoid_task, with_foot, with_foot_margin
from ocp.result import Result
from robot.contact import ContactModel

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


def plan_for(name, model, margin, friction, plans, contact=None):
    """The task's plan at N = 200 under the foot's margins and ``contact`` (a ContactModel; the
    thesis's by default), kept in ``plans`` if given, and the task re-plans use (the whole sole)."""
    base = humanoid_task(name, contact=contact).with_options(N=200)
    task = with_foot_margin(base, margin)
    mu = "" if friction is None else f"_mu_{friction:g}"
    if mu:
        task = with_foot(task, mu=friction)
    law = "" if contact is None else f"_law_{contact.F0:g}_{contact.kappa:g}"
    kept = plans / f"{name}_margin_{margin:g}{mu}{law}" if plans else None
    if kept and (kept / "result.json").is_file() and Result.load(kept).definition == task:
        plan = Result.load(kept)
    else:
        plan = strategies.solve(task, model=model, fidelity=False)
        if kept:
            plan.save(kept)
    print(plan.summary(), flush=True)
    return plan, base


def supports(plan) -> list[int]:
    """The indices of the plan's active contact points among its points."""
    return [list(plan.point_names).index(p) for p in plan.definition.contacts]


def supports_off(plan, run) -> float:
    """The share of the plan's samples in which a support the plan loads with more than LOADED N
    carries nothing in ``run`` (it bounces, or has not reached the floor)."""
    t = np.asarray(run.t[:-1])  # each output step's start, where its forces were read
    during = t <= plan.t[-1]
    k = supports(plan)
    interval = np.minimum((t[during] / (plan.t[1] - plan.t[0])).astype(int), len(plan.u) - 1)
    loaded = plan.forces[interval][:, k, 1] > LOADED
    return float(np.mean(run.forces[during][:, k, 1][loaded] <= 0.0)) if loaded.any() else 0.0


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
            bounce = supports_off(plan, run)
            lines.append(f"| {name} | {1000 * step:g} | {'yes' if run.success else 'no'} | {_failed(run)} | "
                         f"{math.degrees(engine['worst_tilt']):.2f} | {1000 * engine['worst_slip']:.1f} | "
                         f"{100 * off:.1f} | {100 * bounce:.1f} | {sim['wall_time']:.1f} |")
            print(lines[-1], flush=True)
    for step in args.timesteps:
        lines += ["", f"Static postures held still at a {1000 * step:g} ms step (as in \"Plans executed in MuJoCo\"):", ""]
        lines += static_table(model, step)
    return "\n".join(lines) + "\n"


ARMS_HZ = (2.0, 4.0, 8.0, 12.0)  # Hz: the shoulder's and elbow's servo in the study; the other joints keep 2 Hz
POINT_TIMECONSTS = (SOLREF[0], 0.02)  # s: the points' contact time constant in the study (the sole keeps 5 ms)
#: A contact law of short range (23 N at 5 mm above the ground, against the thesis's law's 288 N):
#: the plan's supports lean on the ground from a distance hardly at all.
SHORT = ContactModel(F0=100.0)
HOVER = 0.005  # m: a support this far above the ground that the plan loads leans on it from a distance


def servo_table(args, model) -> str:
    """Feedback on each plan with the arms' servo stiffer, the points' contacts softer and (the
    lying-down tasks) a plan under :data:`SHORT`: which of them tip, slide or reach the goal."""
    lines = [f"## What makes the lying-down tasks tip (`python benchmarks/execution.py --servo-study`, "
             f"{time.strftime('%Y-%m-%d')})", "",
             f"{machine()}. Each task planned at N = 200 with the feet's centre of pressure {args.margin:g} m inside the "
             "sole, under the thesis's contact law or (the lying-down tasks) one of shorter range "
             f"(F0 = {SHORT.F0:g} N, kappa = {SHORT.kappa:g} N/m; MuJoCo's points then touch where it carries "
             "288 N, as under the thesis's), run on MuJoCo over T + 1 s with feedback on the plan: the servo at 2 Hz "
             "on the ankle, knee and hip and at the given frequency on the shoulder and elbow, the points' contacts "
             f"(not the sole's) with the given time constant (the default: {1000 * SOLREF[0]:g} ms). Plan leans from "
             f"afar: the largest force the plan puts on a support {1000 * HOVER:g} mm or more above the ground. Largest "
             "support force: the largest normal force MuJoCo found at a support other than the sole; supports off: "
             f"the share of the samples in which a support the plan loads with more than {LOADED:g} N carries nothing "
             "in MuJoCo. A run reaches the goal with every joint within 2 deg, rates under 0.05 rad/s, the foot "
             "within 1 deg of flat and 5 mm of where it started (final slip).", "",
             "| task | contact law | plan leans from afar (N) | shoulder, elbow servo (Hz) | points' time constant (ms) "
             "| reaches the goal | failure | final joint error (deg) | worst tilt (deg) | worst / final slip (mm) "
             "| largest support force (N) | supports off (%) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    notes = []
    for name in args.tasks:
        laws = [None] + ([SHORT] if name.startswith("standing_to") else [])
        for contact in laws:
            plan, _ = plan_for(name, model, args.margin, args.friction, args.plans, contact=contact)
            k = supports(plan)
            heights = np.array([plan.points[j][1][k] for j in range(len(plan.u))])
            afar = float(np.max(np.where(heights >= HOVER, plan.forces[:, k, 1], 0.0)))
            law = "thesis" if contact is None else f"F0 {contact.F0:g}, kappa {contact.kappa:g}"
            for arms in ARMS_HZ if contact is None else (ARMS_HZ[0], ARMS_HZ[-1]):
                frequency = 2 * math.pi * np.array([2.0] * (model.nq - 2) + [arms, arms])
                for timeconst in POINT_TIMECONSTS if contact is None else POINT_TIMECONSTS[:1]:
                    run = execute(plan, model, engine="mujoco", controller="feedback", settle=1.0,
                                  frequency=frequency, contact_timeconst=timeconst)
                    engine = run.validation["engine"]
                    error = math.degrees(float(np.max(np.abs(run.q[-1] - np.asarray(plan.definition.goal)))))
                    largest = float(np.max(run.forces[:, k, 1]))
                    lines.append(f"| {name} | {law} | {afar:.0f} | {arms:g} | {1000 * timeconst:g} | "
                                 f"{'yes' if run.success else 'no'} | {_failed(run)} | {error:.1f} | "
                                 f"{math.degrees(engine['worst_tilt']):.2f} | {1000 * engine['worst_slip']:.1f} / "
                                 f"{1000 * engine['final_slip']:.1f} | {largest:.0f} | {100 * supports_off(plan, run):.0f} |")
                    print(lines[-1], flush=True)
                    failure = run.validation["simulation"]["failure"]
                    if failure and contact is None and arms == ARMS_HZ[0] and timeconst == SOLREF[0]:
                        notes.append(servo_note(name, plan, model, failure["time"]))
    return "\n".join(lines + [""] + notes) + "\n"


def servo_note(name, plan, model, failed: float) -> str:
    """The default servo's gains where the feedback failed, against the plan's arm torques before."""
    from ocp.engines import servo_gains

    dt = plan.t[1] - plan.t[0]
    j = min(int(failed / dt), len(plan.u) - 1)
    before = plan.u[max(j - int(0.5 / dt), 0): j + 1]
    kp, _ = servo_gains(model, plan.q[j])
    return (f"- {name}, feedback at 2 Hz: K_p = {', '.join(f'{k:.0f}' for k in kp)} N m/rad (ankle to elbow) at the "
            f"plan's posture at {failed:.2f} s, where it fails; over the 0.5 s before, the plan's shoulder torque "
            f"runs from {before[0, -2]:.0f} to {before[-1, -2]:.0f} N m and its elbow's from {before[0, -1]:.0f} to "
            f"{before[-1, -1]:.0f} N m.")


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
    parser.add_argument("--servo-study", action="store_true",
                        help="instead of the controllers' table: feedback with stiffer arms, softer points and a "
                             "shorter-range contact law")
    args = parser.parse_args()
    model = robot.humanoid("pinocchio")
    if args.servo_study:
        text = servo_table(args, model)
        print(text)
        print(f"wrote {write_section('execution-servo', text)}")
        return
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
