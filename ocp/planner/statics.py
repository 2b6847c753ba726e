"""The postures a task's robot can hold still, and the projection of any posture onto them.

A posture q is statically feasible for a task when, at rest on the task's smooth contacts (every
point of ``task.contacts`` pushes up with the contact law's normal force at its height, and
friction is tanh(0) = 0 at rest):

- the joint torques that hold it, u = g(q) - J(q)^T f(q), respect the torque bounds (a joint
  without a motor has u = 0);
- the task's constraints hold with those torques and forces (the humanoid's feet of Section
  3.6: positive load, friction cone, centre of pressure on the sole);
- q is within the joint bounds, no moving point without a contact is below the ground, and a
  contact sinks no deeper than the contact law would under the robot's whole weight (the law
  carries more than F0 only below y = 0: 9.8 mm for the humanoid's 697 N on the thesis's law).

:class:`Statics` projects samples onto that set: the nearest such posture in joint space, one
small NLP per sample, all of a batch in one mapped call. Nothing here names a robot.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ocp.formulation import input_bounds, joint_bounds
from ocp.terms import Point
from robot.postures import static_torques

#: Largest constraint violation a projected posture may keep (N m, m, or the terms' units).
FEASIBILITY_TOL = 1e-6
#: How far inside its inequalities a projection aims, so that a posture on their edge is feasible
#: by a strict check too (Ipopt may end a few 1e-9 outside).
INSET = 1e-7
#: A point touches the ground when its contact carries at least this share of the robot's weight.
TOUCH_SHARE = 0.01
#: Sampling range of a joint without bounds: a continuous joint's turn, a free prismatic's metres.
UNBOUNDED_RANGE = {"revolute": (-math.pi, math.pi), "continuous": (-math.pi, math.pi), "prismatic": (-1.0, 1.0)}


class Statics:
    """Static feasibility on a task's model, contacts and constraints (see the module).

    Parameters
    ----------
    task, model
        The :class:`ocp.Task` (its contacts, contact law, constraints, joint and torque bounds)
        and the :class:`robot.Model` it moves.
    max_iter
        Ipopt's iterations per projection.
    """

    def __init__(self, task, model, max_iter: int = 200):
        self.task, self.model = task, model
        self.lower, self.upper = joint_bounds(model, task)
        self.weight = weight = model.total_mass * float(np.linalg.norm(model.gravity_vector))
        # the smooth law carries weight only below F0 by sinking: a contact may sink as deep as it
        # would under the whole weight, y = -F0/kappa log2(exp(W log 2 / F0) - 1), no deeper
        c = task.contact
        self.deepest = max(0.0, c.F0 / c.kappa * math.log2(math.expm1(weight * math.log(2) / c.F0)))
        u_lo, u_hi = input_bounds(model, task)["u"]
        q = ca.SX.sym("q", model.nq)
        u, forces = static_torques(model, q, task.contacts, task.contact)
        at = Point(model, q, ca.SX.zeros(model.nq), ca.SX(0), a=ca.SX.zeros(model.nq), u=u, forces=forces,
                   inertial=False)
        rows, lo, hi, names = [u], [u_lo], [u_hi], [f"torque {model.joint_label(j)}" for j in range(model.nq)]
        for term in task.constraints:
            p = {k: ca.DM(np.atleast_1d(np.asarray(v, dtype=float))) for k, v in term.values().items()}
            g = ca.vec(term.expression(at, p))
            g_lo, g_hi = term.bounds(g.numel())
            rows, lo, hi = rows + [g], lo + [g_lo], hi + [g_hi]
            names += [f"{term.name}: {r}" for r in term.row_names(g.numel())]
        if task.ground:
            heights = model.points(q)[1, :].T
            moving = [k for k in range(model.n_points) if ca.depends_on(heights[k], q)]
            contacts = {model.point_index(name) for name in task.contacts}
            rows.append(heights[moving])
            lo = lo + [np.array([-self.deepest if k in contacts else 0.0 for k in moving])]
            hi = hi + [np.full(len(moving), np.inf)]
            names += [f"height of {model.point_names[k]}" for k in moving]
        self.g = ca.Function("static_rows", [q], [ca.vertcat(*rows)], ["q"], ["g"])
        self.lbg, self.ubg = np.concatenate(lo), np.concatenate(hi)
        self.row_names = names
        target = ca.SX.sym("target", model.nq)
        nlp = {"x": q, "p": target, "f": ca.sumsqr(q - target), "g": self.g(q)}
        options = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": max_iter,
                   "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": FEASIBILITY_TOL / 10}
        self.solver = ca.nlpsol("static_projection", "ipopt", nlp, options)
        self.contact_forces = ca.Function("static_forces", [q], [forces[1, :]], ["q"], ["fn"])

    # -- checks --------------------------------------------------------------------------------

    def violation(self, q) -> np.ndarray:
        """Largest violation of the static rows and the joint bounds at each posture of ``q``
        ((n, nq) or (nq,)); 0 where the posture can be held still."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        g = np.array(self.g.map(q.shape[0])(q.T)).T
        rows = np.maximum(self.lbg - g, g - self.ubg).max(axis=1)
        bounds = np.maximum(self.lower - q, q - self.upper).max(axis=1)
        return np.maximum(np.maximum(rows, bounds), 0.0)

    def feasible(self, q, tol: float = FEASIBILITY_TOL) -> np.ndarray:
        return self.violation(q) <= tol

    def broken(self, q, tol: float = FEASIBILITY_TOL) -> list[str]:
        """Names of the static rows ``q`` (nq,) breaks, for an error message."""
        g = np.array(self.g(np.asarray(q, dtype=float))).ravel()
        bad = (g < self.lbg - tol) | (g > self.ubg + tol)
        return [self.row_names[i] for i in np.flatnonzero(bad)]

    def touching(self, q) -> tuple[str, ...]:
        """The contacts of ``q`` (nq,) that carry at least :data:`TOUCH_SHARE` of the weight."""
        fn = np.array(self.contact_forces(np.asarray(q, dtype=float))).ravel()
        return tuple(self.model.point_names[k] for k in np.flatnonzero(fn >= TOUCH_SHARE * self.weight))

    # -- sampling and projection ---------------------------------------------------------------

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` postures (n, nq) uniform within the joint bounds (a joint without bounds: within
        :data:`UNBOUNDED_RANGE`)."""
        kinds = self.model.joint_kinds or ("revolute",) * self.model.nq
        lo = np.array([l if np.isfinite(l) else UNBOUNDED_RANGE[k][0] for l, k in zip(self.lower, kinds)])
        hi = np.array([h if np.isfinite(h) else UNBOUNDED_RANGE[k][1] for h, k in zip(self.upper, kinds)])
        return rng.uniform(lo, hi, size=(n, self.model.nq))

    def project(self, targets) -> tuple[np.ndarray, np.ndarray]:
        """The nearest statically feasible posture to each of ``targets`` (n, nq), in one mapped
        call (a feasible target is its own); returns (postures (n, nq), feasible (n,)): a projection whose result breaks a row
        by more than :data:`FEASIBILITY_TOL` is not feasible."""
        targets = np.atleast_2d(np.asarray(targets, dtype=float))
        n = targets.shape[0]
        start = np.clip(targets, self.lower, self.upper)
        solve = self.solver.map(n)
        lbx, ubx = np.tile(self.lower[:, None], (1, n)), np.tile(self.upper[:, None], (1, n))
        inner = (self.lbg < self.ubg)[:, None]
        lbg = np.tile(self.lbg[:, None], (1, n)) + INSET * (inner & np.isfinite(self.lbg)[:, None])
        ubg = np.tile(self.ubg[:, None], (1, n)) - INSET * (inner & np.isfinite(self.ubg)[:, None])
        sol = solve(x0=start.T, p=targets.T, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        q = np.clip(np.array(sol["x"]).T, self.lower, self.upper)  # Ipopt may end 1e-9 outside a bound
        held = self.feasible(targets)  # a posture that can be held still is its own nearest one
        q[held] = targets[held]
        return q, self.feasible(q)


__all__ = ["FEASIBILITY_TOL", "Statics", "TOUCH_SHARE"]
