"""Receding-horizon re-planning: the plan re-solved from the simulated state every control period.

:class:`Replanner` is a controller for :func:`ocp.fidelity.simulate.run`. Every control period (the
plan's time step, T / N) it takes the measured state (q, v), re-solves a
:class:`ocp.problem.Problem` of the task's structure with that state as its start
(``start_velocity``) and applies the first interval's torques for one period. The re-plan's
intervals have the plan's length, so that the previous solution, shifted by one interval, is
the next one's start, primal and dual (``iterate``: x, lam_x, lam_g, with Ipopt's warm-start
settings); the first re-plan starts from the plan itself.

Horizons (``horizon``, intervals):

- None (default): the whole task. The re-plan at period k has N intervals and reaches the goal at
  rest at node N - k (the task's shrinking remainder), holding it over the nodes after that
  (``goal_node``); once fewer than ``min_intervals`` remain, the goal is reached at node
  ``min_intervals``, so that a push near the end still leaves time to recover.
- H < N: a shorter NLP of H intervals. While the task's end is beyond the horizon, the re-plan
  ends on the plan's state at t + H dt (``goal`` and ``goal_velocity``); then as above.

Modes (``mode``):

- "ipopt" (default): every period a full Ipopt re-solve, warm-started primal and dual.
- "rti": the real-time iteration. The first period is a full Ipopt solve (the RTI needs a
  converged primal-dual point to start from); every later period takes exactly one SQP step
  from the shifted previous point: the NLP's own compiled gradient and constraint Jacobian
  (``BlockNLP``'s Functions, the ones Ipopt gets) at that point, one QP in the step solved by
  ``ca.conic`` (``qpsol``), the full step taken and the QP's multipliers kept as the next
  point's. A QP that fails (or stops at its iteration limit) is never applied; the period falls
  back, in the order of ``fallbacks`` (``FALLBACKS``): the same QP with the damping 10 and 100
  times larger ("damping"), one Ipopt re-plan warm-started from the shifted previous point
  ("ipopt"), the shifted previous plan's torques ("previous"). Each period records which it
  took, and the report counts them; only when every fallback fails does the run end. Its
  Hessian (``hessian``, see :class:`RealTimeIteration`):

  - "cost" (default): the cost's own Hessian, the constraints' curvature dropped, each stage's
    piece made positive semi-definite and the states and torques damped by ``damping`` (a
    Gauss-Newton-type Hessian, as acados' RTI uses). Its QP goes to HPIPM in the stage-wise form
    of :mod:`ocp.mpc.stagewise` (by default), or to a convex solver of the whole QP (OSQP).
  - "exact": the exact Lagrangian Hessian, indefinite (the stiff contact law), which only
    ProxQP of the wheel's solvers takes, in about half a second.

The simulator pauses while a re-plan runs (its torques act from the period's start: the
computation delay is not modelled); each re-plan's wall time is recorded.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ocp import engines
from ocp.mpc.rti import DAMPING, RealTimeIteration, rti_qpsol
from ocp.fidelity import simulate
from ocp.formulation import joint_bounds
from ocp.inputs import Boundary, Guess, Values
from ocp.problem import Problem
from ocp.result import Result
from ocp.transcriptions import scheme_options, transcription

MIN_INTERVALS = 10  # the goal is never asked for sooner than this many intervals ahead
SETTLE = 1.0  # s the runs go on after the task's end, holding the goal
BOUND_SLACK = math.radians(2.0)  # rad: how far past a joint limit a measured angle may be
MODES = ("ipopt", "rti")
#: What an RTI period does when its QP fails, in order (see the module).
FALLBACKS = ("damping", "ipopt", "previous")
DAMPING_RETRIES = (10.0, 100.0)  # the damping's factors tried by the "damping" fallback
#: A re-plan still unconverged after this many Ipopt iterations has failed (its fallbacks, or the
#: run's end, follow): the README's supine -> standing closed loop takes 6 at p50 and 18 at most,
#: and one that needs hundreds (MuJoCo's state far from the model's) would be minutes late.
REPLAN_MAX_ITER = 100


def clocked(scheme):
    """The plan's scheme with a clock: it keeps each re-plan's time-varying terms on the task's
    time (the relaxed hand height). Re-planning needs one that takes a clock and moving ends."""
    options = scheme_options(scheme)
    try:
        return transcription(scheme.name, **{**options, "clock": True})
    except ValueError:
        raise ValueError(f"re-planning needs a transcription with a clock and moving ends (midpoint), not "
                         f"{scheme.name}: plan with transcription='midpoint'") from None


def shift(nlp, iterate: dict) -> dict:
    """A primal-dual point of ``nlp`` moved one interval later: every time-major block (and its
    bound multipliers) and every stage's constraint multipliers drop their first entry and
    repeat their last."""
    layout = nlp.layout

    def blocks(vector):
        values = layout.unpack(np.asarray(vector, dtype=float))
        return layout.pack({k: np.concatenate([v[1:], v[-1:]]) for k, v in values.items()})

    parts, row = [], 0
    lam_g = np.asarray(iterate["lam_g"], dtype=float)
    for stage in nlp.stages:  # BlockNLP orders g stage by stage, piece by piece
        ng, K = stage.g.numel(), stage.count
        piece = lam_g[row:row + ng * K].reshape(K, ng)
        parts.append(np.concatenate([piece[1:], piece[-1:]]).ravel())
        row += ng * K
    parts.append(lam_g[row:])  # budget rows, if any, are not time-major
    return {"x": blocks(iterate["x"]), "lam_x": blocks(iterate["lam_x"]), "lam_g": np.concatenate(parts)}


def window(plan: Result, k: int, n: int) -> dict:
    """A guess for the re-plan at period k: the plan's blocks over its intervals k ... k + n (nodes k ... k + n), held at its end."""
    N = plan.q.shape[0] - 1
    nodes = np.minimum(np.arange(k, k + n + 1), N)
    steps = np.minimum(np.arange(k, k + n), N - 1)
    v = plan.v[nodes].copy()
    v[nodes == N] = 0.0
    return {"q": plan.q[nodes], "v": v, "u": plan.u[steps], "forces": plan.forces[steps]}


class Replanner:
    """The receding-horizon controller of a plan (see the module).

    Parameters
    ----------
    plan
        The successful Result to follow (uniform grid); its task, N and T.
    model
        Its robot.Model.
    horizon
        Intervals of each re-plan, or None for the task's remainder (N intervals).
    min_intervals
        The goal is asked for at least this many intervals ahead.
    contacts, inactive
        The plan's contact formulation and policy.
    log
        Called with one line per period (None: quiet).
    mode
        "ipopt" (a full re-solve every period) or "rti" (one SQP step; see the module).
    qpsol, qpsol_options
        The RTI's QP solver (a ``ca.conic`` plugin; None: ``QPSOL[hessian]``) and its options
        (None: ``QPSOL_OPTIONS``).
    hessian, damping
        The RTI's Hessian, "cost" or "exact", and the cost Hessian's damping (:class:`RealTimeIteration`).
    fallbacks
        What an RTI period whose QP fails does instead, in order (``FALLBACKS``; see the module).
    task
        The re-plans' task (None: the plan's), with the plan's N and T: a plan made with tightened
        constraints (the feet's margin) re-plans with the room it kept in reserve. Re-planning
        from a measured state with the plan's own constraints, which it rides, can be infeasible.
    """

    def __init__(self, plan: Result, model, horizon: int | None = None, min_intervals: int = MIN_INTERVALS,
                 contacts: str | None = None, inactive: str | None = None, log=None, mode: str = "ipopt",
                 qpsol: str | None = None, qpsol_options: dict | None = None, hessian: str = "cost",
                 damping: float = DAMPING, fallbacks: tuple[str, ...] = FALLBACKS, task=None):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        unknown = [f for f in fallbacks if f not in FALLBACKS]
        if unknown or isinstance(fallbacks, str):
            raise ValueError(f"fallbacks must be a tuple of {', '.join(FALLBACKS)}, got {fallbacks!r}")
        self.fallbacks = tuple(fallbacks)
        if mode == "rti":  # named before anything is built
            rti_qpsol(qpsol, hessian, damping)
        self.mode = mode
        planned = plan.definition
        if planned is None or planned.grid is not None:
            raise ValueError("re-planning needs a Result with its task, on a uniform grid")
        task = planned if task is None else task
        if (task.N, task.T) != (planned.N, planned.T):
            raise ValueError(f"the re-plans' task has N = {task.N}, T = {task.T:g} s; the plan's "
                             f"N = {planned.N}, T = {planned.T:g} s")
        self.plan, self.model, self.N = plan, model, task.N
        self.dt = task.T / task.N
        self.horizon = self.N if horizon is None else int(horizon)
        if not 1 <= self.horizon <= self.N:
            raise ValueError(f"horizon must be 1 ... {self.N} intervals (the plan's N), got {horizon}")
        self.min_intervals = max(1, min(int(min_intervals), self.horizon))
        self.task = task.with_options(N=self.horizon, T=self.horizon * self.dt)
        self.problem = Problem(self.task, model, transcription=clocked(plan.transcription),
                               contacts=contacts or plan.options.get("contacts", "augmented"),
                               inactive=inactive or plan.options.get("inactive", "minimal"),
                               ipopt={"max_iter": REPLAN_MAX_ITER})
        self.lower, self.upper = joint_bounds(model, self.task)
        self.log = log
        self.previous: dict | None = None  # the last re-plan's iterate
        self.records: list[dict] = []
        self.rti = (RealTimeIteration(self.problem.nlp(False), qpsol, qpsol_options, hessian=hessian, damping=damping)
                    if mode == "rti" else None)

    def targets(self, k: int) -> dict:
        """The re-plan's goal at period k: the plan's state at the horizon's end, or the task's
        goal at rest at node max(N - k, min_intervals) (None: the last node)."""
        remaining = self.N - k
        if remaining > self.horizon:
            # (clipped: Ipopt leaves the plan up to 1e-8 relatively outside its bounds)
            return {"goal": np.clip(self.plan.q[k + self.horizon], self.lower, self.upper),
                    "goal_velocity": self.plan.v[k + self.horizon], "goal_node": None}
        node = max(remaining, self.min_intervals)
        return {"goal": np.asarray(self.task.goal), "goal_velocity": None,
                "goal_node": None if node >= self.horizon else node}

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        k = int(round(t / self.dt))
        # The plan runs along joint limits (the elbow's 360 deg) and the simulated joints have no
        # stops: a measured angle slightly past its limit widens that limit for this re-plan only
        # (recorded); one further past it than BOUND_SLACK ends the run.
        excess = np.maximum(self.lower - q, q - self.upper)
        if excess.max() > BOUND_SLACK:
            j = int(np.argmax(excess))
            raise simulate.Violation(t, f"the measured q_{j + 1} = {math.degrees(q[j]):.1f} deg is "
                                        f"{math.degrees(excess[j]):.1f} deg outside its bounds "
                                        f"[{math.degrees(self.lower[j]):.0f}, {math.degrees(self.upper[j]):.0f}] deg")
        target = self.targets(k)
        target["clock"] = (k / self.N, self.horizon / self.N)
        target["q_lower"], target["q_upper"] = np.minimum(self.lower, q), np.maximum(self.upper, q)
        t0 = time.perf_counter()
        fallback = None
        if self.rti is not None and self.previous is not None:
            solver = "rti"
            u, status, iterations, success, failure, fallback = self._step(q, v, target, k)
        else:  # Ipopt, or the RTI's first period: a converged point to iterate from
            solver = "ipopt"
            result = self._solve(q, v, target, k)
            u, status, iterations, success, failure = (result.u[0], result.status, result.iterations,
                                                       result.success, result.failure)
        elapsed = time.perf_counter() - t0
        self.records.append({"time": t, "solve_time": elapsed, "iterations": iterations, "status": status,
                             "success": bool(success), "solver": solver,
                             "bound_excess": float(max(excess.max(), 0.0))})
        if solver == "rti":
            self.records[-1].update(qp_time=self.qp_time, fallback=fallback, qp_status=self.qp_status)
        if self.log:
            how = f"  (QP {self.qp_status}; fallback: {fallback})" if fallback else ""
            self.log(f"period {k:3d}  t = {t:5.2f} s  {solver:5s} {iterations:3d} it  {1000 * elapsed:6.1f} ms  "
                     f"{status}{how}")
        if not success:  # never apply the torques of a failed re-plan
            raise simulate.Violation(t, f"the re-plan failed: {failure}")
        return np.asarray(u, dtype=float)

    def inputs(self, q, v, target) -> tuple[Values, Boundary]:
        """The re-plan's values and boundary: from the measured (q, v) to the period's target."""
        boundary = Boundary(start=q, start_velocity=v, goal=target["goal"], goal_velocity=target["goal_velocity"],
                            goal_node=target["goal_node"], q_lower=target["q_lower"], q_upper=target["q_upper"])
        return Values(clock=target["clock"]), boundary

    def _step(self, q, v, target, k):
        """One RTI period: an SQP step from the shifted previous point, or its fallbacks if the QP
        fails; (u, status, iterations, success, failure, fallback taken or None)."""
        nlp = self.problem.nlp(False)
        point = shift(nlp, self.previous)
        numbers = self.problem.numbers(*self.inputs(q, v, target))
        step = self.rti.step(point, **numbers)
        self.qp_time, self.qp_status = step["qp_time"], f"{self.rti.qpsol}: {step['status']}"

        def torques(x):
            return nlp.layout.unpack(x)["u"][0]

        if step["success"]:
            self.previous = step["iterate"]
            return torques(step["iterate"]["x"]), step["status"], 1, True, None, None
        qps = 1
        for fallback in self.fallbacks:
            if fallback == "damping" and self.rti.hessian == "cost":
                for factor in DAMPING_RETRIES:
                    step = self.rti.step(point, **numbers, damping=factor * self.rti.damping)
                    self.qp_time += step["qp_time"]
                    qps += 1
                    if step["success"]:
                        self.previous = step["iterate"]
                        return torques(step["iterate"]["x"]), step["status"], qps, True, None, fallback
            elif fallback == "ipopt":
                result = self._solve(q, v, target, k)  # from the shifted previous point, primal and dual
                if result.success:
                    return result.u[0], result.status, result.iterations, True, None, fallback
            elif fallback == "previous":
                self.previous = point  # the next period shifts it once more
                return torques(point["x"]), "the shifted previous plan", 0, True, None, fallback
        tried = f"; fallbacks {', '.join(self.fallbacks)} failed too" if self.fallbacks else ""
        return None, step["status"], qps, False, f"the RTI's QP failed ({self.qp_status}){tried}", None

    def _solve(self, q, v, target, k) -> Result:
        if self.previous is None:
            guess, iterate = window(self.plan, k, self.horizon), None
            guess["q"][0], guess["v"][0] = q, v
        else:
            guess, iterate = None, shift(self.problem.nlp(False), self.previous)
        result = self.problem.solve(*self.inputs(q, v, target), Guess(blocks=guess, iterate=iterate),
                                    pseudo_static=False)
        if result.success:
            self.previous = result.iterate
        return result

    def report(self) -> dict:
        """The re-plans for a Result's validation: settings, and per period its time (s), wall
        time (s), iterations, status; p50, p95 and max wall times (s)."""
        # RTI: the statistics are of the SQP steps; the first period's Ipopt solve is apart.
        timed = [r for r in self.records if self.mode == "ipopt" or r["solver"] == "rti"]
        times = np.array([r["solve_time"] for r in timed])
        stats = {f"p{p}": float(np.percentile(times, p)) for p in (50, 95)} if times.size else {}
        if self.mode == "rti":
            stats["qpsol"], stats["hessian"] = self.rti.qpsol, self.rti.hessian
            if self.rti.hessian == "cost":
                stats["damping"] = self.rti.damping
            stats["initial_solve_time"] = next((r["solve_time"] for r in self.records if r["solver"] == "ipopt"),
                                               math.nan)
            stats["fallbacks"] = {f: sum(r.get("fallback") == f for r in self.records) for f in self.fallbacks}
        return {"mode": self.mode, "horizon": self.horizon, "min_intervals": self.min_intervals, "period": self.dt,
                "periods": self.records, **stats, "max": float(times.max()) if times.size else math.nan,
                "failed": sum(not r["success"] for r in self.records)}


class OpenLoop:
    """The plan's torques, interval by interval; its last ones after its end."""

    def __init__(self, plan: Result):
        self.plan, self.dt = plan, plan.t[-1] / (plan.q.shape[0] - 1)

    def __call__(self, t, q, v):
        return self.plan.u[min(int(round(t / self.dt)), self.plan.u.shape[0] - 1)]


def closed_loop(plan: Result, model, push: simulate.Push | None = None, horizon: int | None = None,
                settle: float = SETTLE, sample: float = simulate.SAMPLE,
                tol: float = simulate.TOL, open_loop: bool = True, log=None, mode: str = "ipopt",
                qpsol: str | None = None, hessian: str = "cost", damping: float = DAMPING,
                fallbacks: tuple[str, ...] = FALLBACKS, qpsol_options: dict | None = None,
                engine: str = "simulator", replan_task=None) -> dict[str, Result]:
    """Run ``plan`` on the plant ``engine`` (:data:`ocp.engines.ENGINES`: our simulator, or
    MuJoCo with real feet, measuring its joints) under ``push``, re-planned every period, and
    (``open_loop``) replayed.

    ``mode`` is "ipopt" (a full re-solve every period) or "rti" (one SQP step with ``qpsol`` on
    the ``hessian`` with ``qpsol_options``, and ``fallbacks`` where its QP fails: :class:`Replanner`),
    each re-plan on ``replan_task`` (None: the plan's task; :class:`Replanner`'s ``task``).

    Returns {"closed_loop": Result, "open_loop": Result} of the simulated motions, each over
    the plan's T plus ``settle`` s (or until it failed); the closed loop's validation has the
    re-plans under "mpc" (:meth:`Replanner.report`).
    """
    if not plan.success:
        raise ValueError(f"the plan of {plan.task} did not succeed ({plan.failure}): nothing to follow")
    if not settle >= 0:
        raise ValueError(f"settle must be >= 0 s, got {settle}")
    task = plan.definition
    inactive = plan.options.get("inactive", "minimal")
    options = {"sample": sample, "tol": tol} if engine == "simulator" else {}
    plant = engines.plant(engine, model, task, plan=plan, push=push, inactive=inactive, **options)
    period = task.T / task.N
    duration = task.T + settle
    out = {}
    replanner = Replanner(plan, model, horizon=horizon, log=log, mode=mode, qpsol=qpsol, hessian=hessian,
                          damping=damping, fallbacks=fallbacks, qpsol_options=qpsol_options, task=replan_task)
    if log:
        how = "Ipopt" if mode == "ipopt" else f"one SQP step, {hessian} Hessian, {replanner.rti.qpsol}"
        log(f"closed loop on the {engine}: {task.name}, {'no push' if push is None else push.describe()}, re-planning every "
            f"{1000 * period:.0f} ms ({how}, horizon {replanner.horizon} intervals)")
    out["closed_loop"] = plant.run(plan.q[0], plan.v[0], replanner, period, duration, log=log,
                                   extra=lambda: {"mpc": replanner.report()})
    if open_loop:
        out["open_loop"] = plant.run(plan.q[0], plan.v[0], OpenLoop(plan), period, duration)
        if log:
            log(f"open loop: {summary(out['open_loop'])}")
    if log:
        log(f"closed loop: {summary(out['closed_loop'])}")
    return out


def summary(result: Result) -> str:
    """One line: whether a simulated run reached the task's goal, or when and why it failed; its re-plan times."""
    sim = result.validation["simulation"]
    errors = np.degrees(sim["final_angle_errors"])
    if sim["failure"]:
        text = f"FAILED at t = {sim['failure']['time']:.2f} s ({sim['failure']['what']})"
    else:
        text = (f"{'reaches the goal' if result.success else 'does not reach the goal'}: joints {', '.join(f'{e:.2f}' for e in errors)} "
                f"deg from the goal, rates up to {np.degrees(max(sim['final_rates'])):.2f} deg/s at t = "
                f"{sim['duration']:.2f} s")
    mpc = result.validation.get("mpc")
    if mpc and mpc["periods"]:
        text += (f"; {len(mpc['periods'])} re-plans ({mpc.get('mode', 'ipopt')}): p50 {1000 * mpc['p50']:.0f} ms, p95 {1000 * mpc['p95']:.0f} ms, "
                 f"max {1000 * mpc['max']:.0f} ms")
        taken = {name: n for name, n in (mpc.get("fallbacks") or {}).items() if n}
        if taken:
            text += f"; failed QPs replaced by {', '.join(f'{n} {name}' for name, n in taken.items())}"
    return text


__all__ = ["FALLBACKS", "MODES", "OpenLoop", "Replanner", "closed_loop", "shift", "summary", "window"]
