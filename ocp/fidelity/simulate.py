"""A simulator of the robot: the planning model and contact law, integrated by CVODES, pushed.

:class:`Simulation` integrates the same ODE that :mod:`ocp.fidelity` checks plans with (the
model's forward dynamics with the task's smooth contact law on the task's contact points,
:func:`ocp.fidelity.simulator`), with torques held constant over each control period and an
optional :class:`Push`: a force in the plane (N) at one link's centre of mass, on for a while.

After every output step (``sample`` s, and at the push's start and end) it evaluates the task's
path constraints that need inputs (the humanoid's feet, :class:`ocp.humanoid.FootConstraint`)
at both ends of the step with that step's torques and push: the ground's force on the fixed base
is the whole body's balance, m (a_C - g) - sum f - F_push. A margin below ``-tol`` (for the
humanoid: the feet would lift, slide or tip) stops the run there, and :class:`Violation` says
when, which row of which term and by how much.

:func:`run` closes the loop with any controller ``u = controller(t, q, v)`` and returns a
:class:`ocp.result.Result` of the simulated motion (its nodes are the output steps; torques,
contact forces, base reaction and constraint values on each step), saved and loaded like any other.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from ocp.fidelity.integrator import MAX_NUM_STEPS, failure_reason, link_com, link_com_jacobian, simulator
from ocp.formulation import contact_points
from ocp.result import Phase, Result, versions
from ocp.terms import Point
from robot.contact import ContactModel

SAMPLE = 0.002  # s: output step, where the path constraints are checked
# N (N m for the centre-of-pressure margins): how far below zero a margin may go. The plans ride
# their heel margin at zero and the simulated torques are held over a period, so the executed
# margin dips below it by up to 0.6 N m (the centre of pressure 0.8 mm behind the heel).
TOL = 1.0
GOAL_TOL = math.radians(2.0)  # rad: "standing" is every joint this close to the goal ...
REST_TOL = math.radians(2.0)  # rad/s: ... at rest: every joint slower than this


@dataclass(frozen=True)
class Push:
    """An external force ``force`` = (F_x, F_y), N, on the centre of mass of link ``link`` from
    ``start`` for ``duration`` seconds."""

    link: str
    force: tuple[float, float]
    start: float
    duration: float

    def __post_init__(self) -> None:
        force = tuple(float(f) for f in self.force)
        if len(force) != 2 or not all(math.isfinite(f) for f in force):
            raise ValueError(f"push force must be two finite numbers (F_x, F_y in N), got {self.force}")
        object.__setattr__(self, "force", force)
        for name in ("start", "duration"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"push {name} must be a finite number of seconds, got {value!r}")
        if self.start < 0:
            raise ValueError(f"push start must be >= 0 s, got {self.start}")
        if self.duration <= 0:
            raise ValueError(f"push duration must be positive, got {self.duration} s")

    @property
    def end(self) -> float:
        return self.start + self.duration

    def at(self, t: float) -> np.ndarray:
        """The force (N, (2,)) at time ``t`` (s): on in [start, end)."""
        return np.array(self.force) if self.start <= t < self.end else np.zeros(2)

    def describe(self) -> str:
        return (f"{self.force[0]:g} N, {self.force[1]:g} N on the {self.link} from {self.start:g} s for "
                f"{self.duration:g} s")


def parse_push(text: str) -> Push:
    """``"LINK,FX,FY,T0,DT"`` (N, N, s, s) as a :class:`Push`; errors name what is wrong."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 5 or not parts[0]:
        raise ValueError(f"--push must be LINK,FX,FY,T0,DT (a link name, the force in N, its start and duration "
                         f"in s), got {text!r}")
    values = []
    for name, part in zip(("FX", "FY", "T0", "DT"), parts[1:]):
        try:
            values.append(float(part))
        except ValueError:
            raise ValueError(f"--push {name} must be a number, got {part!r}") from None
    return Push(parts[0], (values[0], values[1]), values[2], values[3])


def link_index(model, link: str) -> int:
    """Index of link ``link`` (a name) in ``model.link_names``, the links a push can act on."""
    names = model.link_names
    if link not in names:
        raise ValueError(f"unknown link {link!r}; the links of {model.name} are {', '.join(names)}")
    return names.index(link)


class Violation(Exception):
    """The run broke a path constraint or the integrator failed: ``time`` (s) and ``what``."""

    def __init__(self, time: float, what: str):
        super().__init__(f"at t = {time:.3f} s: {what}")
        self.time, self.what = time, what


class Simulation:
    """The model and contact law of ``task`` (its active contacts, ``inactive`` as in the NLP)
    under an optional :class:`Push`, integrated by CVODES.

    Parameters
    ----------
    model, task
        The robot.Model and the :class:`ocp.tasks.Task` (its contact law and its constraint
        terms, the feet).
    push
        A :class:`Push`, or None.
    inactive
        Which points carry contact forces, as :class:`ocp.problem.Problem` takes it.
    sample
        Output step, s: the motion is recorded and the constraints are checked this often.
    tol
        How far below zero a constraint margin may go (its own unit: N, N m).
    rtol, atol
        CVODES tolerances (rad, rad/s).
    """

    def __init__(self, model, task, push: Push | None = None, inactive: str = "minimal", sample: float = SAMPLE,
                 tol: float = TOL, rtol: float = 1e-8, atol: float = 1e-10, max_num_steps: int = MAX_NUM_STEPS):
        if not sample > 0:
            raise ValueError(f"sample must be a positive step in s, got {sample}")
        self.model, self.task, self.push, self.inactive = model, task, push, inactive
        self.sample, self.tol, self.max_num_steps = float(sample), float(tol), int(max_num_steps)
        self.link = None if push is None else link_index(model, push.link)
        self.points = contact_points(model, task, inactive)
        self.ode = simulator(model, self.points.force_points, rtol, atol, max_num_steps, push_link=self.link)
        self.contact = np.array([task.contact.values()[k] for k in ContactModel.names()])
        self.monitor, self.labels, self.lower, self.upper = self._monitor()

    def _monitor(self):
        """(x, u, F_push) -> (forces 2 x P, base reaction (2), constraint values): what each step
        records and checks; with the constraint rows' names and bounds."""
        model, task, nq = self.model, self.task, self.model.nq
        x, u, push = ca.SX.sym("x", 2 * nq), ca.SX.sym("u", nq), ca.SX.sym("push", 2)
        q, v = x[:nq], x[nq:]
        c = task.contact
        positions, velocities = model.points(q), model.point_velocities(q, v)
        forces = ca.SX.zeros(2, model.n_points)
        for k in self.points.force_points:
            forces[:, k] = c.forces(positions[1, k], velocities[0, k])
        tau = u + model.contact_torques(q, forces)
        if self.link is not None:
            tau += link_com_jacobian(model, self.link)(q).T @ push
        a = model.forward_dynamics(q, v, tau)
        at = Point(model, q, v, ca.SX(0), a=a, u=u, forces=forces)
        at = Point(model, q, v, ca.SX(0), a=a, u=u, forces=forces, _reaction=at.base_reaction - push)  # the push too
        rows, labels, lower, upper, self.rows = [], [], [], [], {}
        for term in task.constraints:
            if not term.needs_inputs:
                continue
            values = {k: ca.DM(np.atleast_1d(np.asarray(val, dtype=float))) for k, val in term.values().items()}
            g = term.expression(at, values)
            lo, hi = term.bounds(g.numel())
            self.rows[term.name] = slice(len(labels), len(labels) + g.numel())  # one label per row so far
            rows.append(g)
            labels += [f"{term.name}: {n}" for n in term.row_names(g.numel())]
            lower.append(lo)
            upper.append(hi)
        g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
        f = ca.Function("monitor", [x, u, push], [forces, at.base_reaction, g], ["x", "u", "push"],
                        ["forces", "base_reaction", "g"])
        bounds = [np.concatenate(b) if b else np.zeros(0) for b in (lower, upper)]
        return f, labels, *bounds

    def check(self, t: float, x: np.ndarray, u: np.ndarray, push: np.ndarray) -> dict:
        """The recorded values at (t, x) with torques u and push force ``push``; raises
        :class:`Violation` for a margin below -tol."""
        out = self.monitor(x=x, u=u, push=push)
        g = np.array(out["g"]).ravel()
        below, above = self.lower - g, g - self.upper
        worst = np.maximum(below, above)
        if worst.size and worst.max() > self.tol:
            j = int(np.argmax(worst))
            raise Violation(t, f"{self.labels[j]} violated by {worst[j]:.3g}")
        return {"forces": np.array(out["forces"]), "base_reaction": np.array(out["base_reaction"]).ravel(), "g": g}

    def step(self, t: float, x: np.ndarray, u: np.ndarray, dt: float, trace: dict) -> np.ndarray:
        """Integrate from (t, x) for ``dt`` s with torques ``u`` (N m, (nq,)) held, and append
        each output step to ``trace`` (:func:`new_trace`): its end time and state, and its
        torques, contact forces (2 x P), base reaction (2) and constraint values at its start.

        Returns the state at t + dt. Raises :class:`Violation` where a margin is broken or CVODES
        fails, with the steps before it appended.
        """
        u = np.asarray(u, dtype=float)
        n = max(1, int(math.ceil(dt / self.sample - 1e-9)))
        cuts = set(np.linspace(t, t + dt, n + 1).tolist())
        if self.push is not None:  # the push switches on and off exactly at its times
            cuts |= {s for s in (self.push.start, self.push.end) if t < s < t + dt}
        cuts = sorted(cuts)
        for a, b in zip(cuts[:-1], cuts[1:]):
            push = self.push.at(0.5 * (a + b)) if self.push is not None else np.zeros(2)
            record = self.check(a, x, u, push)
            p = np.concatenate([u, u, self.contact, [b - a], push if self.link is not None else []])
            try:
                x_next = self.ode.run(x, p)
            except RuntimeError as err:
                raise Violation(a, f"CVODES failed ({failure_reason(err, self.max_num_steps)})") from None
            if not np.all(np.isfinite(x_next)):
                raise Violation(a, "the integration gave a non-finite state")
            self.check(b, x_next, u, push)  # the step's end, with the step's torques and push
            for key, value in (("t", b), ("x", x_next), ("u", u), ("forces", record["forces"]),
                               ("base_reaction", record["base_reaction"]), ("g", record["g"])):
                trace[key].append(value)
            x = x_next
        return x


def new_trace(x0) -> dict:
    """An empty record of a run from state ``x0`` at t = 0 (what :meth:`Simulation.step` fills)."""
    return {"t": [0.0], "x": [np.asarray(x0, dtype=float)], "u": [], "forces": [], "base_reaction": [], "g": [],
            "failure": None, "periods": [], "wall_time": 0.0}


def run(simulation: Simulation, x0, controller, period: float, duration: float, log=None) -> dict:
    """Closed loop: every ``period`` s, ``u = controller(t, q, v)`` (N m), held for the period,
    until ``duration`` s.

    Returns the trace (:func:`new_trace`, as arrays): "t", "x" at the nodes, "u", "forces",
    "base_reaction", "g" on each output step, "periods" (each control period's start, s), "failure"
    (None or {"time", "what"}) and "wall_time" (s). The run stops at the first
    :class:`Violation` (``controller`` may raise one too: a re-plan that failed, say), keeping
    the motion up to it.
    """
    t_start = time.perf_counter()
    trace = new_trace(x0)
    x, nq = trace["x"][0], simulation.model.nq
    for k in range(int(round(duration / period))):
        t = k * period
        try:
            u = np.asarray(controller(t, x[:nq], x[nq:]), dtype=float)
            trace["periods"].append(t)
            x = simulation.step(t, x, u, period, trace)
        except Violation as err:
            trace["failure"] = {"time": err.time, "what": err.what}
            if log:
                log(f"t = {err.time:.3f} s: FAILED: {err.what}")
            break
    if len(trace["t"]) < 2:  # it failed before its first step: a Result needs one interval
        raise Violation(trace["failure"]["time"], f"the run failed before its first step: {trace['failure']['what']}")
    out = {k: np.array(v) for k, v in trace.items() if k not in ("failure", "periods", "wall_time")}
    out["g"] = out["g"].reshape(len(out["u"]), -1)
    out.update(failure=trace["failure"], periods=trace["periods"], wall_time=time.perf_counter() - t_start)
    return out


def costs(model, task, t, q, v, u) -> dict[str, float]:
    """The task's cost terms of a motion, integrated as the midpoint rule does (terms with inputs
    at each step's midpoint with a = (v_i+1 - v_i) / h_i, the others at the nodes)."""
    nq = model.nq
    qs, vs, as_, us = (ca.SX.sym(n, nq) for n in ("q", "v", "a", "u"))
    s = ca.SX.sym("s")
    h = np.diff(t)
    out = {}
    for term in task.costs:
        at = Point(model, qs, vs, s, a=as_, u=us, forces=ca.SX.zeros(2, model.n_points))
        values = {k: ca.DM(np.atleast_1d(np.asarray(val, dtype=float))) for k, val in term.values().items()}
        f = ca.Function("integrand", [qs, vs, as_, us, s], [term.integrand(at, values)])
        if term.needs_inputs:
            qm, vm = (q[1:] + q[:-1]) / 2, (v[1:] + v[:-1]) / 2
            a = np.diff(v, axis=0) / h[:, None]
            sm = np.clip((t[1:] + t[:-1]) / 2 / task.T, 0, 1)
            vals = np.array(f.map(len(h))(qm.T, vm.T, a.T, u.T, sm)).ravel()
            out[term.name] = float(np.sum(vals * h))
        else:
            w = np.concatenate([[h[0] / 2], (h[:-1] + h[1:]) / 2, [h[-1] / 2]])
            vals = np.array(f.map(len(t))(q.T, v.T, np.zeros((nq, len(t))), np.zeros((nq, len(t))),
                                          np.clip(t / task.T, 0, 1))).ravel()
            out[term.name] = float(np.sum(vals * w))
    return out


def to_result(simulation: Simulation, trace: dict, extra: dict | None = None,
              phases: list[Phase] | None = None) -> Result:
    """A :class:`Result` of a simulated run (``trace`` from :func:`run`): its nodes are the
    output steps, its torques, contact forces, base reaction and constraint values each step's
    (at the step's start). It succeeds when the run broke no constraint and reaches the task's
    goal: every joint within :data:`GOAL_TOL` of it, every rate below :data:`REST_TOL`.
    ``extra`` is merged into ``validation`` (the re-solves of a closed loop, say)."""
    model, task = simulation.model, simulation.task
    t, X = trace["t"], trace["x"]
    nq = model.nq
    q, v = X[:, :nq], X[:, nq:]
    n = len(t)
    P = model.n_points
    forces = np.asarray(trace["forces"]).reshape(n - 1, 2, P).transpose(0, 2, 1)  # (n-1, P, [F_t, F_n])
    points = np.array(model.points.map(n)(q.T)).reshape(2, P, n, order="F").transpose(2, 0, 1)
    error = np.abs(q[-1] - np.asarray(task.goal))
    speed = np.abs(v[-1])
    failure = trace["failure"]
    notes = []
    if failure is not None:
        notes.append(f"the run failed at t = {failure['time']:.3f} s: {failure['what']}")
    elif error.max() > GOAL_TOL or speed.max() > REST_TOL:
        notes.append(f"ends {math.degrees(error.max()):.1f} deg from the goal (joint {int(np.argmax(error)) + 1}), "
                     f"moving at up to {math.degrees(speed.max()):.1f} deg/s, at t = {t[-1]:.2f} s")
    heights = points[:, 1, :]
    others = list(simulation.points.others)
    g = np.asarray(trace["g"])
    validation = {
        "ok": not notes, "notes": notes,
        "simulation": {
            "failure": failure, "duration": float(t[-1]),
            "push": None if simulation.push is None else asdict(simulation.push),
            "final_angle_errors": error.tolist(), "final_rates": speed.tolist(),
            "goal_tol": GOAL_TOL, "rest_tol": REST_TOL, "constraint_tol": simulation.tol,
            "sample": simulation.sample, "constraints": simulation.labels,
            "min_margin": float(np.nanmin(g)) if g.size else math.inf,
            "max_inactive_penetration": float(max(0.0, -np.min(heights[:, others], initial=0.0))),
            "wall_time": trace["wall_time"],
        },
        **{t.report: float(np.nanmin(g[:, simulation.rows[t.name]]))  # what each term reports (its smallest row)
           for t in task.constraints if t.report and t.name in simulation.rows},
        **(extra or {}),
    }
    status = f"failed at t = {failure['time']:.3f} s: {failure['what']}" if failure else "completed"
    phase = Phase(name="simulation", status=status, success=failure is None,
                  iterations=0, wall_time=trace["wall_time"], build_time=0.0)
    options = {"transcription": "midpoint", "contacts": "simulated", "inactive": simulation.inactive,
               "pseudo_static": False, "N": n - 1, "T": float(t[-1]), "simulated": True}
    constraints = {t.name: g[:, simulation.rows[t.name]] for t in task.constraints
                   if t.report and t.name in simulation.rows}
    return Result(
        task=task.name, backend=model.backend, options=options, point_names=tuple(model.point_names),
        active=tuple(task.contacts), t=t, q=q, v=v, u=np.asarray(trace["u"]).reshape(n - 1, nq), forces=forces,
        base_reaction=np.asarray(trace["base_reaction"]).reshape(n - 1, 2), points=points, constraints=constraints,
        costs=costs(model, task, t, q, v, np.asarray(trace["u"]).reshape(n - 1, nq)),
        phases=[*(phases or []), phase], validation=validation, definition=task,
        model={"name": model.name, "backend": model.backend, "nq": nq, "urdf": model.urdf}, versions=versions(),
    )


__all__ = ["GOAL_TOL", "Push", "REST_TOL", "Simulation", "Violation", "link_com", "link_com_jacobian",
           "new_trace", "parse_push", "run", "to_result"]
