"""Does the model really produce the planned motion? Re-integrate a Result with CVODES.

The transcription makes the equations of motion hold at one point per interval (the midpoint
rule's midpoint) and ties the nodes by a quadrature; between those points nothing forces the
plan to be a motion of the robot. :func:`check` takes each interval's start state (q_i, v_i)
and the planned torques, integrates the model's forward dynamics with the task's smooth contact
law over [t_i, t_i+1] with casadi's CVODES (adaptive BDF, for the stiff contacts), and reports
how far from (q_i+1, v_i+1) it lands; then it runs the whole horizon open loop from (q_0, v_0)
and reports when and by how much the motion leaves the plan.

The ODE, in the state x = [q; v] on a unit interval s in [0, 1] (t = t_i + s dt)::

    dx/ds = dt [v; forward_dynamics(q, v, u(s) + contact_torques(q, F(q, v)))]

with F the task's :class:`robot.contact.ContactModel` on the points that carry forces in the
NLP (the task's active contacts; every moving point for ``inactive="all"``) and zero forces
elsewhere; always the full dynamics (a pseudo-static first phase only starts the dynamic one).
u(s) is the transcription's own control on the interval, read with ``Result.sample``: it must
be affine in time on each interval (the midpoint rule's constant torques are).

One integrator (for a model, its force points and the tolerances) serves every interval and
every N: the torques, the contact parameters and dt are its parameters ``p``; it is mapped over
the N intervals in one call (when CVODES fails on one interval the mapped call stops, and the
intervals are then integrated one by one so that each failure is reported, as inf with the
reason, never skipped).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ocp.fidelity.integrator import MAX_NUM_STEPS, failure_reason, simulator
from ocp.formulation import contact_points
from robot.contact import ContactModel

DRIFT_THRESHOLD = 0.1  # rad: the open loop has left the plan when an angle is this far from it
# rad: the open loop stops once an angle is this far from the plan. Beyond it the motion is fast
# and chaotic (its state at T changed by tens of radians with the last bits of the ODE's
# arithmetic) and took most of the check's time; it says nothing more about the plan.
LOST_THRESHOLD = 1.0
_CONTROL_AT = (0.25, 0.75)  # where inside an interval the control is sampled (fractions of dt)

def result_model(result, model=None):
    """The model a Result was solved with: ``model`` if given (checked), else the one the Result
    names (:func:`ocp.catalog.model_of`: a built-in robot, or its task file's)."""
    from ocp import catalog

    nq = result.q.shape[1]
    model = catalog.model_of(result) if model is None else model
    if model.nq != nq:
        raise ValueError(f"model {model.name!r} has {model.nq} joints, the Result {nq}")
    return model


def _controls(result) -> np.ndarray:
    """(N, 2 nq): each interval's control at its start and end, u(s) = u0 + s (u1 - u0), read
    with the transcription's own interpolation (``Result.sample``)."""
    t, N = result.t, len(result.t) - 1
    dt = np.diff(t)
    a, b = _CONTROL_AT
    ua = result.sample(t[:-1] + a * dt, names=("u",))["u"]
    ub = result.sample(t[:-1] + b * dt, names=("u",))["u"]
    slope = (ub - ua) / (b - a)  # per unit of s
    u0, u1 = ua - a * slope, ua + (1 - a) * slope
    for frac in (0.1, 0.5, 0.9):  # the control must be affine in time inside each interval
        got = result.sample(t[:-1] + frac * dt, names=("u",))["u"]
        expected = u0 + frac * (u1 - u0)
        if not np.allclose(got, expected, rtol=1e-9, atol=1e-9 * (1 + np.abs(expected).max(initial=0))):
            i = int(np.argmax(np.abs(got - expected).max(axis=1)))
            raise ValueError(f"the {result.transcription.name} transcription's torques are not affine in time on "
                             f"interval {i}: fidelity.check cannot integrate them")
    assert u0.shape == (N, result.q.shape[1])
    return np.hstack([u0, u1])


def _intervals(result, model, rtol, atol, max_num_steps, compiled):
    """The model, the points carrying forces, the cached CVODES integrator and every interval's
    start state x0 (N, 2 nq) and parameters p (N, np) of ``result``."""
    task = result.definition
    if task is None:
        raise ValueError(f"the Result of {result.task!r} has no task definition (schema 1): it cannot be checked")
    model = result_model(result, model)
    force_points = contact_points(model, task, result.options.get("inactive", "minimal")).force_points
    compiled = bool(result.options.get("compiled", True)) if compiled is None else bool(compiled)
    sim = simulator(model, force_points, rtol, atol, max_num_steps, compiled=compiled)
    t, q, v = np.asarray(result.t, float), np.asarray(result.q, float), np.asarray(result.v, float)
    N = q.shape[0] - 1
    contact = np.array([task.contact.values()[k] for k in ContactModel.names()])
    p = np.hstack([_controls(result), np.tile(contact, (N, 1)), np.diff(t)[:, None]])
    return model, force_points, sim, np.hstack([q[:-1], v[:-1]]), p


def _ends(mapped, one, x0: np.ndarray, p: np.ndarray, max_num_steps: int) -> tuple[np.ndarray, list]:
    """Every interval's end state by ``mapped`` in one call, else one by one with ``one`` (an
    integrator that fails on one interval stops the mapped call): NaN and {interval, reason}
    where it failed."""
    ends = np.full(x0.shape, np.nan)
    failures = []
    try:
        ends[:] = np.array(mapped(x0=x0.T, p=p.T)["xf"]).T
    except RuntimeError:
        for i in range(x0.shape[0]):
            try:
                ends[i] = np.array(one(x0=x0[i], p=p[i])["xf"]).ravel()
            except RuntimeError as err:
                failures.append({"interval": i, "reason": failure_reason(err, max_num_steps)})
    return ends, failures


def radau_errors(result, model=None, steps: int = 1, stages: int = 3, rtol: float = 1e-8,
                 atol: float = 1e-10) -> np.ndarray:
    """How far ``steps`` equal steps of the ``stages``-stage Radau IIA method take each interval of
    ``result`` from where CVODES takes it, both from the interval's start state (q_i, v_i) with its
    torques: (N,) rad, the largest joint's (inf where either integration failed).

    Multiple shooting's intervals run that method; ``ocp.solve`` measures it on the midpoint
    rule's solution that starts the shooting, and halves the intervals it finds inaccurate
    (:func:`ocp.strategies.coarse.scheme_start`).
    """
    for name, value in (("steps", steps), ("stages", stages)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"radau_errors: {name} must be a positive integer, got {value!r}")
    model, _, sim, x0, p = _intervals(result, model, rtol, atol, MAX_NUM_STEPS, None)
    N, nq = x0.shape[0], x0.shape[1] // 2
    reference = _ends(sim.mapped(N), sim.integrator, x0, p, MAX_NUM_STEPS)[0]
    radau = sim.radau(int(steps), int(stages))
    ends = _ends(sim.mapped(N, radau), radau, x0, p, MAX_NUM_STEPS)[0]
    with np.errstate(invalid="ignore"):
        errors = np.abs(ends[:, :nq] - reference[:, :nq]).max(axis=1)
    errors[~np.isfinite(errors)] = np.inf
    return errors


def _percentile(values: np.ndarray, pct: float) -> float:
    # "higher": an actual value (no interpolation between inf and a number)
    return float(np.percentile(values, pct, method="higher")) if values.size else math.nan


def check(result, model=None, rtol: float = 1e-8, atol: float = 1e-10, drift_threshold: float = DRIFT_THRESHOLD,
          max_num_steps: int = MAX_NUM_STEPS, open_loop: bool = True, lost_threshold: float = LOST_THRESHOLD,
          compiled: bool | None = None) -> dict:
    """Re-integrate every interval of ``result`` and the whole horizon open loop.

    Parameters
    ----------
    result
        A :class:`ocp.result.Result` with its ``definition`` (the Task solved).
    model
        The robot.Model it was solved with; rebuilt with ``robot.humanoid(result.backend)`` for
        the humanoid when None (any other robot must be given).
    rtol, atol
        CVODES relative and absolute tolerances (on the states, rad and rad/s).
    drift_threshold
        rad: the open loop has drifted when an angle is this far from the plan.
    max_num_steps
        CVODES steps allowed per interval; an interval it cannot finish reports inf.
    open_loop
        Also simulate the horizon open loop, until an angle is ``lost_threshold`` (rad) from the
        plan; False leaves its entries None.
    compiled
        Integrate the ODE compiled to C (:func:`ocp.fidelity.integrator.simulator`); None: as
        the Result's NLP was (``result.options["compiled"]``: no compiler is needed for a
        Result solved without one).

    Returns
    -------
    dict of plain Python values (JSON-ready; inf and nan where an integration failed):

    - ``angle_errors``, ``velocity_errors`` (N lists): max_j |q_end - q_i+1| (rad) and
      max_j |v_end - v_i+1| (rad/s) after integrating interval i from (q_i, v_i);
    - ``max_angle_error``, ``p90_angle_error``, ``max_velocity_error``, ``p90_velocity_error``
      (90th percentiles are the smallest error at least 90 % of the intervals do not exceed);
    - ``worst_interval``: {index, time (s, its start), angle_error, velocity_error, joint}, the
      interval of the largest angle error;
    - ``failures``: [{interval, reason}] for intervals CVODES could not integrate;
    - ``open_loop_q`` ((N+1) x nq list): the motion from (q_0, v_0) with the planned torques, at
      the nodes (nan after a failure); ``open_loop_final_angle_error`` (rad) at t = T;
      ``open_loop_max_angle_error`` (rad); ``drift_time`` (s): first time an angle is more than
      ``drift_threshold`` from the plan, at the nodes (where the plan is a state: between them
      the transcription's interpolation is no motion to compare with), the start of the
      interval where the open loop failed if it failed first, or None; ``open_loop_failure``:
      None or {interval, reason}; ``lost_time`` (s): the node where an angle was first
      ``lost_threshold`` from the plan and the open loop stopped (None after it in
      ``open_loop_q`` and for the final error; the largest is that node's), or None;
    - ``settings``: tolerances, threshold, the points carrying forces; ``wall_time`` (s).
    """
    t_start = time.perf_counter()
    for name, value in (("drift_threshold", drift_threshold), ("lost_threshold", lost_threshold)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"{name} must be a positive angle in rad (inf for none), got {value!r}")
    if lost_threshold < drift_threshold:
        raise ValueError(f"lost_threshold {lost_threshold:g} rad is below drift_threshold {drift_threshold:g} rad: "
                         "the open loop would stop before it could drift")
    model, force_points, sim, x0, p = _intervals(result, model, rtol, atol, max_num_steps, compiled)
    t, q, v = np.asarray(result.t, float), np.asarray(result.q, float), np.asarray(result.v, float)
    N, nq = q.shape[0] - 1, q.shape[1]
    ends, failures = _ends(sim.mapped(N), sim.integrator, x0, p, max_num_steps)
    with np.errstate(invalid="ignore"):
        angle = np.abs(ends[:, :nq] - q[1:]).max(axis=1)
        velocity = np.abs(ends[:, nq:] - v[1:]).max(axis=1)
    bad = ~np.isfinite(angle) | ~np.isfinite(velocity)
    for i in np.flatnonzero(bad):
        if not any(f["interval"] == i for f in failures):
            failures.append({"interval": int(i), "reason": "the integration gave a non-finite state"})
    angle[bad], velocity[bad] = np.inf, np.inf
    failures.sort(key=lambda f: f["interval"])
    worst = int(np.argmax(angle))
    joint = int(np.argmax(np.abs(ends[worst, :nq] - q[worst + 1]))) if np.isfinite(angle[worst]) else None

    # The whole horizon open loop from (q_0, v_0).
    loop = np.full((N + 1, 2 * nq), np.nan)
    loop[0] = np.hstack([q[0], v[0]])
    failure, lost = None, None
    for i in range(N if open_loop else 0):
        try:
            loop[i + 1] = sim.run(loop[i], p[i])
        except RuntimeError as err:
            failure = {"interval": i, "reason": failure_reason(err, max_num_steps)}
            break
        if not np.all(np.isfinite(loop[i + 1])):
            loop[i + 1] = np.nan
            failure = {"interval": i, "reason": "the integration gave a non-finite state"}
            break
        if np.abs(loop[i + 1, :nq] - q[i + 1]).max() > lost_threshold:
            lost = float(t[i + 1])
            break
    deviation = np.abs(loop[:, :nq] - q).max(axis=1)  # nan after a failure or the stop
    with np.errstate(invalid="ignore"):
        over = np.flatnonzero(deviation > drift_threshold)
    drift = float(t[over[0]]) if over.size else None
    if failure is not None and (drift is None or drift > t[failure["interval"]]):
        drift = float(t[failure["interval"]])
    final = None if lost is not None else float(deviation[-1]) if failure is None else math.inf
    reached = deviation[np.isfinite(deviation)]
    loop_q = [[float(x) for x in row] for row in loop[:, :nq]]
    if lost is not None:  # the nodes it did not integrate: None, as a stored report has them
        loop_q = [row if np.isfinite(row).all() else [None] * nq for row in loop_q]
    if not open_loop:
        loop_q = final = drift = None

    return {
        "max_angle_error": float(angle.max(initial=0.0)),
        "p90_angle_error": _percentile(angle, 90),
        "max_velocity_error": float(velocity.max(initial=0.0)),
        "p90_velocity_error": _percentile(velocity, 90),
        "worst_interval": {"index": worst, "time": float(t[worst]), "angle_error": float(angle[worst]),
                           "velocity_error": float(velocity[worst]), "joint": joint},
        "angle_errors": [float(e) for e in angle],
        "velocity_errors": [float(e) for e in velocity],
        "failures": failures,
        "open_loop_q": loop_q,
        "open_loop_final_angle_error": final,
        "open_loop_max_angle_error": (None if not open_loop else math.inf if failure is not None
                                      else float(reached.max())),
        "drift_time": drift,
        "lost_time": lost,
        "open_loop_failure": failure,
        "settings": {"integrator": "cvodes", "rtol": float(rtol), "atol": float(atol),
                     "max_num_steps": int(max_num_steps), "drift_threshold": float(drift_threshold),
                     "lost_threshold": float(lost_threshold),
                     "open_loop": bool(open_loop),
                     "force_points": [model.point_names[k] for k in force_points],
                     "backend": model.backend},
        "wall_time": time.perf_counter() - t_start,
    }


def summary(report: dict) -> str:
    """One line: the largest and 90th-percentile errors, the worst interval and the drift."""
    w, drift = report["worst_interval"], report["drift_time"]
    text = (f"interval errors: angle max {1000 * report['max_angle_error']:.3g} mrad (p90 "
            f"{1000 * report['p90_angle_error']:.3g}), velocity max {report['max_velocity_error']:.3g} rad/s (p90 "
            f"{report['p90_velocity_error']:.3g}); worst interval {w['index']} at {w['time']:.2f} s")
    if report["settings"].get("open_loop", True):
        threshold = report["settings"]["drift_threshold"]
        left = f"within {threshold:g} rad of the plan" if drift is None else f"leaves the plan at {drift:.2f} s"
        text += f"; open loop: {left}"
        lost = report.get("lost_time")
        text += (f", {report['open_loop_final_angle_error']:.3g} rad off at the end" if lost is None else
                 f", {report['settings']['lost_threshold']:g} rad off at {lost:.2f} s (stopped there)")
        if report["open_loop_failure"]:
            text += f" (failed on interval {report['open_loop_failure']['interval']})"
    if report["failures"]:
        text += f"; {len(report['failures'])} interval(s) failed ({report['failures'][0]['reason']})"
    return text


__all__ = ["DRIFT_THRESHOLD", "check", "result_model", "summary"]
