"""A saved plan executed on a plant: its torques open loop, or with feedback on the plan.

- "open_loop": the plan's torques, interval by interval (:class:`ocp.mpc.OpenLoop`);
- "feedback": the plan's torques plus a joint-space PD on the plan's angles and rates
  (:class:`PlanFeedback`, a servo), every :data:`FEEDBACK_PERIOD`.

Both run :data:`ocp.mpc.SETTLE` s beyond the plan's end, holding its last torques (and, with
feedback, its last posture). The receding-horizon re-planning on a plant is
:func:`ocp.mpc.closed_loop` (``engine=``).
"""

from __future__ import annotations

import math

import numpy as np

from ocp import engines
from ocp.engines import DAMPING_RATIO, FREQUENCY, check_servo, servo_gains
from ocp.mpc.replan import SETTLE, OpenLoop
from robot import postures

CONTROLLERS = ("open_loop", "feedback")
FEEDBACK_PERIOD = 0.001  # s: how often the PD takes the plan's next reference (MuJoCo applies the PD every step)


class PlanFeedback:
    """u = u_plan(t) + kp (q_plan - q) + kd (v_plan - v), the gains :func:`ocp.engines.servo_gains`
    at the plan's posture. After the plan's end it holds the plan's last posture with its static
    torques (gravity less the contact law's forces there: the last interval's torques decelerate,
    and would leave an offset of their difference / kp)."""

    def __init__(self, plan, model, frequency=FREQUENCY, damping_ratio: float = DAMPING_RATIO):
        self.frequency = check_servo(frequency, damping_ratio, model.nq)  # rad/s, or one per joint
        self.plan, self.model = plan, model
        self.damping_ratio = float(damping_ratio)
        self.open_loop = OpenLoop(plan)
        self.hold = static_torques(model, plan.definition, plan.q[-1])

    def servo(self, t, q=None, v=None):
        """(u_plan, q_plan, v_plan, kp, kd) at time t."""
        at = self.plan.sample(np.array([min(t, self.plan.t[-1])]), names=("q", "v"))
        q_ref, v_ref = at["q"][0], at["v"][0]
        u = self.open_loop(t, q_ref, v_ref) if t < self.plan.t[-1] else self.hold
        return (u, q_ref, v_ref, *servo_gains(self.model, q_ref, self.frequency, self.damping_ratio))

    def __call__(self, t, q, v):
        u, q_ref, v_ref, kp, kd = self.servo(t, q, v)
        return u + kp * (q_ref - q) + kd * (v_ref - v)


class Hold:
    """A posture ``q`` held still: its static torques (:func:`static_torques`) and a servo on it."""

    def __init__(self, model, task, q, frequency=FREQUENCY, damping_ratio: float = DAMPING_RATIO):
        frequency = check_servo(frequency, damping_ratio, model.nq)
        self.q = np.asarray(q, dtype=float)
        self.u = static_torques(model, task, self.q)
        self.kp, self.kd = servo_gains(model, self.q, frequency, damping_ratio)

    def servo(self, t, q=None, v=None):
        return self.u, self.q, np.zeros_like(self.q), self.kp, self.kd

    def __call__(self, t, q, v):
        return self.u + self.kp * (self.q - q) - self.kd * v


def static_torques(model, task, q) -> np.ndarray:
    """The torques that hold ``q`` still on the task's contact law (N m, :func:`robot.postures.static_torques`)."""
    return np.array(postures.static_torques(model, np.asarray(q, dtype=float), tuple(task.contacts),
                                            task.contact)[0]).ravel()


def execute(plan, model, engine: str = "mujoco", controller: str = "feedback", push=None, settle: float = SETTLE,
            log=None, frequency=FREQUENCY, **options):
    """``plan`` (a successful Result) run on the plant ``engine`` by ``controller`` (one of
    :data:`CONTROLLERS`) under ``push``, over its T plus ``settle`` s: the executed Result.
    ``frequency`` is the feedback's servo's (rad/s, or one per joint: :func:`ocp.engines.servo_gains`);
    ``options`` are the plant's own (:func:`ocp.engines.plant`: MuJoCo's sample, timestep and
    contact_timeconst)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
    if not plan.success:
        raise ValueError(f"the plan of {plan.task} did not succeed ({plan.failure}): nothing to execute")
    if not (isinstance(settle, (int, float)) and math.isfinite(settle) and settle >= 0):
        raise ValueError(f"settle must be a non-negative number of seconds, got {settle!r}")
    task = plan.definition
    plant = engines.plant(engine, model, task, plan=plan, push=push, inactive=plan.options.get("inactive", "minimal"),
                          **options)
    if controller == "open_loop":
        law, period, servo = OpenLoop(plan), plan.t[-1] / (len(plan.t) - 1), {}
    else:
        law, period = PlanFeedback(plan, model, frequency), FEEDBACK_PERIOD
        servo = {"servo_hz": (np.broadcast_to(law.frequency, (model.nq,)) / (2 * math.pi)).tolist()}
    if log:
        log(f"{engine}: {task.name}, {controller.replace('_', ' ')}, "
            f"{'no push' if push is None else push.describe()}")
    result = plant.run(plan.q[0], plan.v[0], law, period, float(plan.t[-1]) + settle, log=log,
                       extra=lambda: {"execution": {"engine": engine, "controller": controller, "period": period,
                                                      **servo}})
    return result


__all__ = ["CONTROLLERS", "Hold", "PlanFeedback", "execute", "static_torques"]
