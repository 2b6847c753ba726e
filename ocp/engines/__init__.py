"""Plants: where a plan is executed, behind one interface, and what runs on them.

A plant has ``run(q0, v0, controller, period, duration, log=None, extra=None) -> Result``: it
starts at the state (q0, v0), calls ``u = controller(t, q, v)`` every ``period`` s with its
measured joints and holds u for the period (a *servo*, a controller with ``servo(t, q, v)`` ->
(u, q_ref, v_ref, kp, kd), is applied as u + kp (q_ref - q) + kd (v_ref - v); MuJoCo integrates
that PD itself), stops at ``duration`` or at a failure, and
returns the executed motion as a :class:`ocp.result.Result` (``extra()`` merged into its
validation). Two plants (:data:`ENGINES`):

- "simulator": the planning model and contact law integrated by CVODES
  (:mod:`ocp.fidelity.simulate`), the feet held by the foot constraint's margins;
- "mujoco": MuJoCo, with real feet and its own contacts (:mod:`ocp.engines.mujoco`).

:mod:`ocp.engines.execute` replays a plan on either, open loop or with feedback on the plan;
:func:`ocp.mpc.closed_loop` re-plans on either.
"""

from __future__ import annotations

import math

import numpy as np

ENGINES = ("simulator", "mujoco")
FREQUENCY = 2 * math.pi * 2.0  # rad/s: a servo's natural frequency ...
DAMPING_RATIO = 1.0  # ... critically damped


def servo_gains(model, q, frequency=FREQUENCY, damping_ratio: float = DAMPING_RATIO):
    """(kp, kd) per joint, w^2 M_jj and 2 zeta w M_jj from the mass matrix's diagonal at ``q``: each
    joint's error alone decays like a critically damped oscillator of ``frequency`` (w, rad/s: one
    for every joint, or one per joint) and ``damping_ratio`` (zeta), whatever the posture's inertia."""
    inertia = np.diag(np.array(model.mass_matrix(q)))
    frequency = np.asarray(frequency, dtype=float)
    return frequency * frequency * inertia, 2 * damping_ratio * frequency * inertia


def check_servo(frequency, damping_ratio, nq: int | None = None):
    """The servo's ``frequency`` (rad/s: a positive number, or ``nq`` of them, one per joint) as
    given, or a ValueError naming what is wrong; ``damping_ratio`` a positive number."""
    per_joint = isinstance(frequency, (list, tuple, np.ndarray))
    for name, values in (("frequency", list(frequency) if per_joint else [frequency]),
                         ("damping_ratio", [damping_ratio])):
        for value in values:
            if (isinstance(value, bool) or not isinstance(value, (int, float, np.floating))
                    or not math.isfinite(value) or value <= 0):
                raise ValueError(f"servo {name} must be a positive number{' per joint' if per_joint else ''}, "
                                 f"got {value!r}")
    if per_joint and nq is not None and len(frequency) != nq:
        raise ValueError(f"servo frequency has {len(frequency)} values, the model {nq} joints")
    return np.array(frequency, dtype=float) if per_joint else float(frequency)


class SimulatorPlant:
    """The plan's own model and contact law (:class:`ocp.fidelity.simulate.Simulation`) as a plant."""

    name = "simulator"

    def __init__(self, model, task, push=None, inactive: str = "minimal", sample: float | None = None,
                 tol: float | None = None):
        from ocp.fidelity import simulate

        options = {k: v for k, v in (("sample", sample), ("tol", tol)) if v is not None}
        self.simulation = simulate.Simulation(model, task, push=push, inactive=inactive, **options)

    def run(self, q0, v0, controller, period: float, duration: float, log=None, extra=None):
        from ocp.fidelity import simulate

        trace = simulate.run(self.simulation, np.concatenate([q0, v0]), controller, period, duration, log=log)
        return simulate.to_result(self.simulation, trace, extra=extra() if extra else None)


def plant(engine: str, model, task, plan=None, push=None, inactive: str = "minimal", **options):
    """The plant ``engine`` (one of :data:`ENGINES`) of ``model`` for ``task``; ``plan`` is what it
    executes (MuJoCo measures a fall against it), ``options`` the plant's own (the simulator's
    sample and tol, MuJoCo's sample, timestep and contact_timeconst: another is its constructor's
    TypeError)."""
    if engine == "simulator":
        return SimulatorPlant(model, task, push=push, inactive=inactive, **options)
    if engine == "mujoco":
        from ocp.engines.mujoco import MujocoPlant

        return MujocoPlant(model, task, plan=plan, push=push, **options)
    raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")


__all__ = ["DAMPING_RATIO", "ENGINES", "FREQUENCY", "SimulatorPlant", "check_servo", "plant", "servo_gains"]
