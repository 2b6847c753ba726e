"""Midpoint-rule collocation of a task into an NLP (thesis Section 4.1, Tables 5.3 and 5.5).

The builder talks to the robot only through the :class:`robot.model.Model` interface. One SX
Function describes a single interval (dynamics and kinematic residuals at the midpoint, contact
force residuals, foot constraints, running costs) and one a single node (velocity and hand-height
costs, ground guards); both are mapped over the grid, so the NLP graph holds one copy of each.

Decision variables come in named blocks, each time-major (see :class:`Layout`):
q (N+1, nq), v (N+1, nq), u (N, nq) and, for augmented contacts, f (N, n_forces, 2) with
f[..., 0] the tangential and f[..., 1] the normal force.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from ocp.assembly import BlockNLP, Stage, compile_functions
from ocp.tasks import Task
from robot.contact import contact_forces
from robot.model import Model

CONTACT_MODES = ("embedded", "augmented")
INACTIVE_POLICIES = ("minimal", "all", "guard")


@dataclass(frozen=True)
class Layout:
    """Which points carry forces and which are guarded, and the sizes of the variable blocks."""

    nq: int
    N: int
    active: tuple[int, ...]  # points with an active contact
    others: tuple[int, ...]  # every other point but the base point O_0, which is the hinge itself
    force_points: tuple[int, ...]
    guard_points: tuple[int, ...]
    augmented: bool

    @property
    def n_forces(self) -> int:
        return len(self.force_points)

    @property
    def sizes(self) -> dict[str, tuple[int, ...]]:
        sizes = {"q": (self.N + 1, self.nq), "v": (self.N + 1, self.nq), "u": (self.N, self.nq)}
        if self.augmented:
            sizes["f"] = (self.N, self.n_forces, 2)
        return sizes

    @property
    def n_variables(self) -> int:
        return sum(int(np.prod(s)) for s in self.sizes.values())

    def pack(self, blocks: dict[str, np.ndarray]) -> np.ndarray:
        """Flat NLP vector from time-major blocks."""
        return np.concatenate([np.asarray(blocks[k], dtype=float).reshape(-1) for k in self.sizes])

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Time-major blocks from the flat NLP vector (``unpack(arange(n))`` gives the indices)."""
        out, start = {}, 0
        x = np.asarray(x).ravel()
        for key, shape in self.sizes.items():
            size = int(np.prod(shape))
            out[key] = x[start:start + size].reshape(shape)
            start += size
        return out


def layout(model: Model, task: Task, contacts: str, inactive: str) -> Layout:
    if contacts not in CONTACT_MODES:
        raise ValueError(f"unknown contact mode {contacts!r}; choose one of {', '.join(CONTACT_MODES)}")
    if inactive not in INACTIVE_POLICIES:
        raise ValueError(f"unknown inactive-contact policy {inactive!r}; choose one of {', '.join(INACTIVE_POLICIES)}")
    active = tuple(model.point_index(name) for name in task.contacts)
    others = tuple(k for k in range(1, model.n_points) if k not in active)
    force_points = tuple(sorted(active + others)) if inactive == "all" else active
    guard_points = others if inactive == "guard" else ()
    return Layout(model.nq, task.N, active, others, force_points, guard_points, contacts == "augmented")


def interval_parameters(task: Task) -> np.ndarray:
    """Numbers the interval Function takes as its input ``p`` (see :func:`interval_function`).

    They are inputs rather than constants so that one compiled library serves every N, T,
    weight and contact parameter of a task family.
    """
    c, foot = task.contact, task.foot
    foot_values = (foot.a01, foot.a02, foot.mu) if foot is not None else (0.0, 0.0, 0.0)
    return np.array([task.T / task.N, *task.weights.u, task.weights.qdd, c.F0, c.kappa, c.mu, c.xdot_ref, *foot_values])


def interval_function(model: Model, lay: Layout, pseudo_static: bool, foot: bool) -> ca.Function:
    """One collocation interval: residuals, foot margins and running costs at its midpoint.

    Inputs q0, q1, v0, v1, u (nq each), f (2 x n_forces, augmented only) and p =
    [dt, W_u (nq), W_qdd, F0, kappa, mu, xdot_ref, a01, a02, mu_foot].
    """
    nq = model.nq
    q0, q1, v0, v1, u = (ca.SX.sym(s, nq) for s in ("q0", "q1", "v0", "v1", "u"))
    f_var = ca.SX.sym("f", 2, lay.n_forces if lay.augmented else 0)
    p = ca.SX.sym("p", nq + 9)
    dt, w_u, w_qdd = p[0], p[1:1 + nq], p[1 + nq]
    contact = SimpleNamespace(F0=p[nq + 2], kappa=p[nq + 3], mu=p[nq + 4], xdot_ref=p[nq + 5])
    a01, a02, mu_foot = p[nq + 6], p[nq + 7], p[nq + 8]
    qm, vm, am = (q0 + q1) / 2, (v0 + v1) / 2, (v1 - v0) / dt

    points, velocities = model.points(qm), model.point_velocities(qm, vm)
    modelled = ca.horzcat(*[
        contact_forces(points[1, k], velocities[0, k], contact) for k in lay.force_points
    ]) if lay.n_forces else ca.SX(2, 0)
    f = f_var if lay.augmented else modelled
    f_all = ca.SX.zeros(2, model.n_points)
    for j, k in enumerate(lay.force_points):
        f_all[:, k] = f[:, j]
    tau_contact = model.contact_torques(qm, f_all)

    if pseudo_static:  # Table 5.3: G = Q, no inertial terms
        dynamics = model.gravity(qm) - u - tau_contact
        com_acc = ca.SX.zeros(2)
    else:
        dynamics = model.inverse_dynamics(qm, vm, am) - u - tau_contact
        com_acc = model.com_acceleration(qm, vm, am)
    kinematics = q1 - q0 - vm * dt
    outputs = [dynamics, kinematics]
    names = ["dynamics", "kinematics"]
    if lay.augmented:
        outputs.append(ca.vec(f_var - modelled))
        names.append("force_model")

    # Hinge reaction from the whole-body balance (Section 4.1.3): m (a_C - g) - sum f.
    hinge = model.total_mass * (com_acc - ca.DM(model.gravity_vector)) - ca.sum2(f_all)
    if foot:
        ft, fn = hinge[0], hinge[1]
        outputs.append(ca.vertcat(fn, mu_foot * fn - ft, mu_foot * fn + ft, u[0] + a01 * fn, a02 * fn - u[0]))
        names.append("foot")
    outputs.append(ca.vertcat(ca.dot(w_u, u * u) * dt, w_qdd * ca.sumsqr(v1 - v0) / dt))
    names.append("cost")
    outputs += [hinge, ca.vec(modelled)]
    names += ["hinge", "contact"]  # contact: the contact model's forces at the midpoint
    return ca.Function("interval", [q0, q1, v0, v1, u, f_var, p], outputs,
                       ["q0", "q1", "v0", "v1", "u", "f", "p"], names)


def node_parameters(task: Task) -> np.ndarray:
    """(4, N+1) values of the node Function's ``p``: dt, W_qd, W_H and the (1 - t/T) factor."""
    N = task.N
    relax = 1 - np.arange(N + 1) / N
    fixed = np.array([task.T / N, task.weights.qd, task.weights.hand])[:, None].repeat(N + 1, axis=1)
    return np.vstack([fixed, relax[None, :]])


def node_function(model: Model, task: Task, lay: Layout) -> ca.Function:
    """One grid node: velocity and hand-height costs, and the heights of guarded points."""
    q, v, p = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nq), ca.SX.sym("p", 4)
    dt, w_qd, w_hand, relax = p[0], p[1], p[2], p[3]
    heights = model.points(q)[1, :]
    hand = heights[model.point_index(task.hand)] if task.hand else 0
    cost = ca.vertcat(w_qd * ca.sumsqr(v) * dt, w_hand * hand**2 * relax * dt)
    guard = ca.vertcat(*[heights[k] for k in lay.guard_points]) if lay.guard_points else ca.SX(0, 1)
    return ca.Function("node", [q, v, p], [cost, guard], ["q", "v", "p"], ["cost", "guard"])


@dataclass
class NLP:
    """An NLP ready for nlpsol, with what is needed to read its solution."""

    task: Task
    block: BlockNLP
    lbx: np.ndarray
    ubx: np.ndarray
    layout: Layout
    interval: ca.Function
    node: ca.Function

    @property
    def lbg(self) -> np.ndarray:
        return self.block.lbg

    @property
    def ubg(self) -> np.ndarray:
        return self.block.ubg

    def readout(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Per-interval and per-node outputs at ``x``, time-major."""
        b = self.layout.unpack(x)
        N = self.layout.N
        f = b["f"].reshape(-1, 2).T if self.layout.augmented else np.zeros((2, 0))
        interval_stage, node_stage = self.block.stages
        out = self.interval.map(N)(b["q"][:-1].T, b["q"][1:].T, b["v"][:-1].T, b["v"][1:].T, b["u"].T, f,
                                   interval_stage.params)
        out = {k: np.array(v).T for k, v in zip(self.interval.name_out(), out)}
        out["contact"] = out["contact"].reshape(N, self.layout.n_forces, 2)
        cost, guard = self.node.map(N + 1)(b["q"].T, b["v"].T, node_stage.params)
        out["node_cost"], out["guard"] = np.array(cost).T, np.array(guard).T
        return out

    def initial_guess(self) -> np.ndarray:
        """Section 4.1.4: joint angles interpolated linearly, zero torques, forces of that motion."""
        task, lay, N = self.task, self.layout, self.layout.N
        s = np.linspace(0.0, 1.0, N + 1)[:, None]
        start, goal = np.asarray(task.start), np.asarray(task.goal)
        q = start + s * (goal - start)
        v = np.tile((goal - start) / task.T, (N + 1, 1))
        v[0] = v[-1] = 0.0
        guess = {"q": q, "v": v, "u": np.zeros((N, lay.nq))}
        if lay.augmented:
            guess["f"] = np.zeros((N, lay.n_forces, 2))
            guess["f"] = self.readout(lay.pack(guess))["contact"]
        return lay.pack(guess)


def build(model: Model, task: Task, contacts: str = "augmented", inactive: str = "minimal",
          pseudo_static: bool = False, compiled: bool = True, parallel: int = 1, log=None) -> NLP:
    """Transcribe ``task`` for ``model`` into an NLP (see the module docstring for the layout)."""
    check_task(model, task)
    lay = layout(model, task, contacts, inactive)
    interval = interval_function(model, lay, pseudo_static, foot=task.foot is not None)
    node = node_function(model, task, lay)
    N, nq = task.N, model.nq

    # Global index of every block entry, time-major like Layout.pack.
    index = lay.unpack(np.arange(lay.n_variables))
    iq, iv, iu = index["q"], index["v"], index["u"]
    i_f = index["f"].reshape(N, -1) if lay.augmented else np.zeros((N, 0), dtype=int)

    # The interval stage: z = [q_i, q_i+1, v_i, v_i+1, u_i, f_i].
    z_parts = [ca.SX.sym(name, *interval.size_in(k)) for k, name in enumerate(interval.name_in()[:-1])]
    p_sym = ca.SX.sym("p", interval.size_in(6)[0])
    outs = dict(zip(interval.name_out(), interval(*z_parts, p_sym)))
    kinds = ["dynamics", "kinematics"] + (["force_model"] if lay.augmented else []) + (["foot"] if task.foot else [])
    g_int = ca.vertcat(*[outs[k] for k in kinds])
    row_kind = np.concatenate([[k] * outs[k].numel() for k in kinds])
    equality = np.isin(row_kind, ["dynamics", "kinematics", "force_model"])
    ub_int = np.where(equality, 0.0, np.inf)[:, None].repeat(N, axis=1)
    interval_stage = Stage(
        name="interval",
        z=ca.vertcat(*[ca.vec(zp) for zp in z_parts]), p=p_sym,
        g=g_int, c=ca.sum1(outs["cost"]),
        index=np.hstack([iq[:-1], iq[1:], iv[:-1], iv[1:], iu, i_f]).T,
        params=interval_parameters(task)[:, None].repeat(N, axis=1),
        lbg=np.zeros_like(ub_int), ubg=ub_int,
    )

    # The node stage: z = [q_k, v_k], p = [dt, W_qd, W_H, 1 - t_k/T].
    qn, vn, pn = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("p", 4)
    node_cost, guard = node(qn, vn, pn)
    lb_node = np.zeros((guard.numel(), N + 1))
    lb_node[:, [0, N]] = -np.inf  # the fixed end postures are not guarded
    node_stage = Stage(
        name="node", z=ca.vertcat(qn, vn), p=pn, g=guard, c=ca.sum1(node_cost),
        index=np.hstack([iq, iv]).T, params=node_parameters(task),
        lbg=lb_node, ubg=np.full_like(lb_node, np.inf),
    )

    stages = [interval_stage, node_stage]
    functions = {stage.name: stage.functions() for stage in stages}
    if compiled:
        functions = compile_functions(functions, log=log)
    block = BlockNLP(lay.n_variables, stages, functions, parallel=parallel)
    lbx, ubx = bounds(model, task, lay)
    return NLP(task=task, block=block, lbx=lbx, ubx=ubx, layout=lay, interval=interval, node=node)


def joint_bounds(model: Model, task: Task) -> tuple[np.ndarray, np.ndarray]:
    """The task's joint bounds if it sets them, else the model's (rad)."""
    lower = model.q_lower if task.q_lower is None else np.asarray(task.q_lower, dtype=float)
    upper = model.q_upper if task.q_upper is None else np.asarray(task.q_upper, dtype=float)
    for label, b in (("q_lower", lower), ("q_upper", upper)):
        if b.shape != (model.nq,):
            raise ValueError(f"{label} has {b.size} entries, {model.name} has {model.nq} joints")
    if np.any(lower > upper):
        j = int(np.argmax(lower > upper))
        raise ValueError(f"infeasible bounds: q_{j + 1} lower bound {lower[j]:.4g} is above its upper bound {upper[j]:.4g}")
    return lower, upper


def check_task(model: Model, task: Task) -> None:
    """Errors that name what is wrong with a task for this model."""
    lower, upper = joint_bounds(model, task)
    for label, q in (("start", task.start), ("goal", task.goal)):
        q = np.asarray(q, dtype=float)
        if q.shape != (model.nq,):
            raise ValueError(f"{label} posture has {q.size} angles, {model.name} has {model.nq} joints")
        low, high = q < lower - 1e-12, q > upper + 1e-12
        for j in np.flatnonzero(low | high):
            raise ValueError(
                f"{label} posture is out of bounds: q_{j + 1} = {np.degrees(q[j]):.3f} deg is outside "
                f"[{np.degrees(lower[j]):.1f}, {np.degrees(upper[j]):.1f}] deg"
            )
    for name in task.contacts:
        model.point_index(name)
    if task.hand is not None:
        model.point_index(task.hand)
    if task.foot is not None and model.gravity_vector.shape != (2,):
        raise ValueError("foot constraints need a planar gravity vector")


def bounds(model: Model, task: Task, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Variable bounds: Table 4.1 on every q, fixed start and goal at rest."""
    N, nq = task.N, model.nq
    inf = np.inf
    lower, upper = joint_bounds(model, task)
    lo = {"q": np.tile(lower, (N + 1, 1)), "v": np.full((N + 1, nq), -inf), "u": np.full((N, nq), -inf)}
    hi = {"q": np.tile(upper, (N + 1, 1)), "v": np.full((N + 1, nq), inf), "u": np.full((N, nq), inf)}
    for arr in (lo, hi):
        arr["q"][0], arr["q"][N] = task.start, task.goal
        arr["v"][0] = arr["v"][N] = 0.0
    if lay.augmented:
        lo["f"] = np.full((N, lay.n_forces, 2), -inf)
        hi["f"] = np.full((N, lay.n_forces, 2), inf)
    return lay.pack(lo), lay.pack(hi)
