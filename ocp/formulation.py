"""Everything a transcription evaluates that is not the scheme itself.

At a point of the motion (:class:`ocp.terms.Point`) a :class:`Formulation` gives the contact
forces (by the contact formulation, from the contact model), the residual of the equations of
motion, the task's costs and constraints, and the parameters they read, by name. A scheme
(``ocp/transcriptions/``) decides where these are evaluated and how the states are tied
together; nothing here knows which scheme runs it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.contacts import formulation as contact_formulation
from ocp.parameters import ParameterSpec
from ocp.tasks import Task, check_bounds
from ocp.terms import Point
from robot.contact import ContactModel
from robot.model import Model

INACTIVE_POLICIES = ("minimal", "all", "guard")


@dataclass(frozen=True)
class ContactPoints:
    """Which points carry forces and which are kept above ground (Section 5.3).

    ``others`` are the points without an active contact that can move (a point fixed to the
    base, like the humanoid's ankle hinge, never touches the ground).
    """

    active: tuple[int, ...]
    others: tuple[int, ...]
    force_points: tuple[int, ...]
    guard_points: tuple[int, ...]

    @property
    def n_forces(self) -> int:
        return len(self.force_points)


def check_policy(inactive: str) -> str:
    if inactive not in INACTIVE_POLICIES:
        raise ValueError(f"unknown inactive-contact policy {inactive!r}; choose one of {', '.join(INACTIVE_POLICIES)}")
    return inactive


def contact_points(model: Model, task: Task, inactive: str) -> ContactPoints:
    check_policy(inactive)
    active = tuple(model.point_index(name) for name in task.contacts)
    others = tuple(k for k in model.moving_points if k not in active)
    force_points = tuple(sorted(active + others)) if inactive == "all" else active
    guard_points = others if inactive == "guard" else ()
    return ContactPoints(active, others, force_points, guard_points)


def joint_bounds(model: Model, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """The task's joint bounds if it sets them, else the model's (rad)."""
    lower = model.q_lower if task.q_lower is None else np.asarray(task.q_lower, dtype=float)
    upper = model.q_upper if task.q_upper is None else np.asarray(task.q_upper, dtype=float)
    for label, b in (("q_lower", lower), ("q_upper", upper)):
        if b.shape != (model.nq,):
            raise ValueError(f"{label} has {b.size} entries, {model.name} has {model.nq} joints")
    check_bounds("q", lower, upper)
    return lower, upper


def input_bounds(model: Model, task: Task) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Bounds (lower, upper), each shape (nq,), on the torques ``u`` and the rates ``v``.

    The task's ``u_max``, ``v_max`` and ``actuated`` if it sets them, else the model's (its URDF's
    effort and velocity limits and the joints that have a motor); a joint without a motor has
    u = 0 exactly (the bounds fix it: Ipopt then removes it from the problem).
    """
    u_max = model.u_max if task.u_max is None else np.asarray(task.u_max, dtype=float)
    v_max = model.v_max if task.v_max is None else np.asarray(task.v_max, dtype=float)
    if task.actuated is None:
        actuated = np.array(model.actuated)
    else:
        actuated = np.zeros(model.nq, dtype=bool)
        actuated[[model.joint_index(name) for name in task.actuated]] = True
    for label, b in (("u_max", u_max), ("v_max", v_max)):
        if b.shape != (model.nq,):
            raise ValueError(f"Task.{label} has {b.size} entries, {model.name} has {model.nq} joints")
    u_max = np.where(actuated, u_max, 0.0)
    return {"u": (-u_max, u_max), "v": (-v_max, v_max)}


def pseudo_static_default(task: Task, model: Model) -> bool:
    """PS+D unless a joint of ``task`` on ``model`` has no motor: without inertia such a joint
    holds only where gravity and the contacts balance it, so the pseudo-static phase of the
    acrobot's swing-up is infeasible (measured: Infeasible_Problem_Detected after 157 iterations)."""
    return bool(np.all(input_bounds(model, task)["u"][1] > 0))


def limit_bounds(layout, lbx: np.ndarray, ubx: np.ndarray, model: Model, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """The scheme's variable bounds narrowed by :func:`input_bounds` on the blocks ``u`` and ``v``
    (every row: whatever grid the scheme puts them on); the scheme's own (v = 0 at the ends) stay."""
    lo, hi = layout.unpack(np.array(lbx, dtype=float)), layout.unpack(np.array(ubx, dtype=float))
    for name, (lower, upper) in input_bounds(model, task).items():
        if name in lo:
            lo[name] = np.maximum(lo[name], lower)
            hi[name] = np.minimum(hi[name], upper)
    return layout.pack(lo), layout.pack(hi)


def check_task(model: Model, task: Task) -> None:
    """Errors that name what is wrong with a task for this model."""
    lower, upper = joint_bounds(model, task)
    kinds = model.joint_kinds or ("revolute",) * model.nq
    for label, q in (("start", task.start), ("goal", task.goal)):
        q = np.asarray(q, dtype=float)
        if q.shape != (model.nq,):
            raise ValueError(f"{label} posture has {q.size} angles, {model.name} has {model.nq} joints")
        for j in np.flatnonzero((q < lower - 1e-12) | (q > upper + 1e-12)):
            scale, unit = (1.0, "m") if kinds[j] == "prismatic" else (180 / np.pi, "deg")
            name = f" (joint '{model.joint_names[j]}')" if model.joint_names else ""
            raise ValueError(
                f"{label} posture is out of bounds: q_{j + 1} = {scale * q[j]:.3f} {unit}{name} is outside "
                f"[{scale * lower[j]:.1f}, {scale * upper[j]:.1f}] {unit}"
            )
    input_bounds(model, task)  # names an unknown joint in Task.actuated, or limits of the wrong size
    for name in task.contacts:
        model.point_index(name)
    for term in task.terms:
        term.check(model)


class Formulation:
    """The model, the task's terms and the contact formulation, with their named parameters.

    Parameters
    ----------
    scheme_parameters
        Parameters the scheme itself reads, {name: size} (the midpoint rule's ``dt``).
    """

    def __init__(self, model: Model, task: Task, contacts: str, inactive: str, pseudo_static: bool,
                 scheme_parameters: dict[str, int]):
        check_task(model, task)
        self.model, self.task, self.pseudo_static = model, task, pseudo_static
        self.contact = contact_formulation(contacts)
        self.points = contact_points(model, task, inactive)
        self.spec = ParameterSpec()
        for name, size in scheme_parameters.items():
            self.spec.add(name, size)
        for name in ContactModel.names():
            self.spec.add(f"contact.{name}")
        for term in task.terms:
            for local, size in term.parameters(model.nq).items():
                self.spec.add(f"{term.name}.{local}", size)
        self.p = ca.SX.sym("p", self.spec.size)
        self.params = self.spec.symbols(self.p)

    def parameter_values(self, task: Task, scheme_values: dict) -> dict:
        """Values of every declared parameter for ``task`` (same structure as the built one)."""
        values = dict(scheme_values)
        values.update({f"contact.{k}": v for k, v in task.contact.values().items()})
        for term in task.terms:
            values.update({f"{term.name}.{k}": v for k, v in term.values().items()})
        return values

    def term_parameters(self, term) -> dict:
        prefix = f"{term.name}."
        return {k[len(prefix):]: v for k, v in self.params.items() if k.startswith(prefix)}

    @property
    def contact_model(self):
        return ContactModel.symbolic({k: self.params[f"contact.{k}"] for k in ContactModel.names()})

    def variables(self) -> dict[str, ca.SX]:
        """Symbols of the contact formulation's variables on one interval."""
        return {name: ca.SX.sym(name, *shape) for name, shape in self.contact.variables(self.points.n_forces).items()}

    # -- what the scheme evaluates ------------------------------------------------------------

    def state(self, q, v, s) -> tuple[dict, list]:
        """Costs (integrands by term name) and constraints [(name, g, lower, upper, at_ends)] of
        the state alone; ``at_ends`` False for constraints the fixed end postures need not meet."""
        at = Point(self.model, q, v, s)
        costs = {t.name: t.integrand(at, self.term_parameters(t)) for t in self.task.costs if not t.needs_inputs}
        constraints = []
        for t in self.task.constraints:
            if not t.needs_inputs:
                g = t.expression(at, self.term_parameters(t))
                constraints.append((t.name, g, *t.bounds(g.numel()), True))
        if self.points.guard_points:  # M3: non-active points stay above the ground
            heights = self.model.points(q)[1, :]
            g = ca.vertcat(*[heights[k] for k in self.points.guard_points])
            constraints.append(("guard", g, np.zeros(g.numel()), np.full(g.numel(), np.inf), False))
        return costs, constraints

    def interval(self, q, v, a, u, variables: dict, s) -> dict:
        """At a point with inputs: the dynamics residual, contact constraints, costs and
        constraints of the task's input terms, and what the Result reports (forces, base reaction).

        With ``a`` None (an explicit scheme) the accelerations are those of the forward dynamics
        and there is no residual.

        Returns a dict with ``dynamics`` (nq residual, or empty), ``a`` (nq), ``constraints``
        [(name, g, lower, upper)], ``costs`` {name: integrand}, ``modelled`` and ``forces``
        (2 x n_forces), ``base_reaction`` (2).
        """
        model, pts = self.model, self.points
        c = self.contact_model
        positions, velocities = model.points(q), model.point_velocities(q, v)
        modelled = ca.horzcat(*[c.forces(positions[1, k], velocities[0, k]) for k in pts.force_points]) \
            if pts.n_forces else ca.SX(2, 0)
        forces = self.contact.forces(modelled, variables)
        f_all = ca.SX.zeros(2, model.n_points)
        for j, k in enumerate(pts.force_points):
            f_all[:, k] = forces[:, j]
        tau_contact = model.contact_torques(q, f_all)
        if a is None:  # explicit schemes: the accelerations the forward dynamics give
            if self.pseudo_static:
                raise ValueError("the forward dynamics have no pseudo-static form; solve that phase with an "
                                 "implicit scheme")
            a = model.forward_dynamics(q, v, u + tau_contact)
            dynamics = ca.SX(0, 1)
        elif self.pseudo_static:  # Table 5.3: G = Q, no inertial terms
            dynamics = model.gravity(q) - u - tau_contact
        else:
            dynamics = model.inverse_dynamics(q, v, a) - u - tau_contact
        at = Point(model, q, v, s, a=a, u=u, forces=f_all, inertial=not self.pseudo_static)
        constraints = list(self.contact.constraints(modelled, variables))
        for t in self.task.constraints:
            if t.needs_inputs:
                g = t.expression(at, self.term_parameters(t))
                constraints.append((t.name, g, *t.bounds(g.numel())))
        costs = {t.name: t.integrand(at, self.term_parameters(t)) for t in self.task.costs if t.needs_inputs}
        return {"dynamics": dynamics, "constraints": constraints, "costs": costs, "modelled": modelled,
                "forces": forces, "base_reaction": at.base_reaction, "a": a}
