"""The multibody formulation of thesis Section 3.7, with the midpoint rule in time.

Every link k is a free rigid body in maximal coordinates: the position (x_k, y_k) of its centre
of mass and its angle theta_k (the angle it has turned from its pose at q = 0: for the humanoid,
whose links all point along +x at q = 0, the thesis's absolute angle), and their rates. The links
are held together by the hinge forces, plain NLP variables: H_k (2) is the force that link k-1
(the ground, for k = 0: the ankle hinge) exerts on link k at joint k, and -H_k acts on link k-1.

At every node (the midpoint rule's grid)

- the 2n congruence constraints: joint k computed from link k and from link k-1 (the fixed base
  point, for k = 0) agree;
- the ties to the Result's minimal coordinates: theta_k = sum_{j<=k} q_j and
  omega_k = sum_{j<=k} v_j, so the blocks q, v keep their meaning (relative joint angles and
  rates, with their bounds, the end postures and the state terms of the task unchanged);

and on every interval, at the midpoint (X_m, W_m) of the link poses and rates,

- the kinematics X_{i+1} - X_i = W_m dt;
- Newton-Euler per link with the constant diagonal mass matrix (m, m, I):
  m (W_{i+1} - W_i)_xy / dt = H_k - H_{k+1} + sum of contact forces on the link's points + m g,
  I (omega_{i+1} - omega_i) / dt = moments of those forces about the CoM + u_k - u_{k+1};
  the pseudo-static phase drops the left-hand sides (static equilibrium of every link);
- the contact forces of the task's contact model at the link's points (embedded, or augmented:
  variables tied by the equality), and the task's input terms, evaluated through
  :class:`ocp.terms.Point` with the relative angles q, v, a derived from the link angles and the
  ankle hinge force H_0 as the base reaction.

Link data come from ``model.params`` (:class:`robot.params.HumanoidParams`) or, for any other
planar chain, from its URDF through Pinocchio's numeric model; both are checked against the
model's own kinematics.

Variable blocks, time-major: q, v (N+1, nq), u (N, nq), ``links`` (N+1, n, 3) [x, y, theta],
``link_rates`` (N+1, n, 3), ``joint_forces`` (N, n, 2) (the hinge forces divided by
:attr:`Multibody.force_scale` times the robot's weight), then the contact formulation's blocks.
The links' linear velocities are fixed to zero at the start (the consistent initial
condition: it removes the one mode the midpoint rule leaves free, W_i -> W_i + (-1)^i d, which
the hinge forces would absorb); at the goal only v = 0 holds, as in the minimal scheme: fixing
them there too adds 2n conditions on the path that the minimal scheme does not have (the
alternating sums of X_i+1 - X_i), and costs 2 to 3 times the pseudo-static iterations of the
prone tasks.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ocp.assembly import Block, Layout, Stage
from ocp.transcriptions.common import node_bounds
from ocp.transcriptions.midpoint import INTERVALS, NODES, Midpoint


@dataclass(frozen=True)
class Links:
    """The chain's rigid bodies, everything at q = 0 in the plane of motion.

    ``com`` (n, 2) and ``joint`` (n, 2) (joint k: the proximal joint of link k, joint 0 fixed to
    the base), ``point_link`` the link carrying each model point (-1: the base) and ``point``
    (n_points, 2) its position; ``gravity`` (2).
    """

    mass: np.ndarray
    inertia: np.ndarray
    com: np.ndarray
    joint: np.ndarray
    point_link: tuple[int, ...]
    point: np.ndarray
    gravity: np.ndarray

    @property
    def n(self) -> int:
        return len(self.mass)

    # -- numeric kinematics (initial guesses, checks) -------------------------------------------

    def poses(self, q: np.ndarray) -> np.ndarray:
        """(..., n, 3) link poses [x_C, y_C, theta] for joint angles q (..., n)."""
        q = np.asarray(q, dtype=float)
        theta = np.cumsum(q, axis=-1)
        out = np.zeros(q.shape + (3,))
        base = self.joint[0]
        joint_pos = np.broadcast_to(base, q.shape[:-1] + (2,)).copy()
        for k in range(self.n):
            c, s = np.cos(theta[..., k]), np.sin(theta[..., k])
            r = self.com[k] - self.joint[k]
            out[..., k, 0] = joint_pos[..., 0] + c * r[0] - s * r[1]
            out[..., k, 1] = joint_pos[..., 1] + s * r[0] + c * r[1]
            out[..., k, 2] = theta[..., k]
            if k + 1 < self.n:
                d = self.joint[k + 1] - self.joint[k]
                joint_pos = joint_pos + np.stack([c * d[0] - s * d[1], s * d[0] + c * d[1]], axis=-1)
        return out

    def rates(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(..., n, 3) link rates [xdot_C, ydot_C, omega] (exact, from the joint rates)."""
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        poses, omega = self.poses(q), np.cumsum(v, axis=-1)
        out = np.zeros(q.shape + (3,))
        for k in range(self.n):
            lin = np.zeros(q.shape[:-1] + (2,))
            for j in range(k + 1):  # joint j turns everything beyond it at rate v_j
                pj = self.joint_position(poses, j)
                r = poses[..., k, :2] - pj
                lin += v[..., j, None] * np.stack([-r[..., 1], r[..., 0]], axis=-1)
            out[..., k, :2], out[..., k, 2] = lin, omega[..., k]
        return out

    def joint_position(self, poses: np.ndarray, j: int) -> np.ndarray:
        """Joint j's position (..., 2) from the pose of link j."""
        return self.attached(poses, j, self.joint[j])

    def attached(self, poses: np.ndarray, k: int, p0: np.ndarray) -> np.ndarray:
        """Position of the point of link k that is at ``p0`` at q = 0."""
        th = poses[..., k, 2]
        r = np.asarray(p0) - self.com[k]
        c, s = np.cos(th), np.sin(th)
        return np.stack([poses[..., k, 0] + c * r[0] - s * r[1], poses[..., k, 1] + s * r[0] + c * r[1]], axis=-1)


def links_of(model) -> Links:
    """The link data of ``model``: from its HumanoidParams, else from its URDF with Pinocchio;
    checked against the model's points and CoM at random postures."""
    from robot.params import HumanoidParams

    params = getattr(model, "params", None)
    if isinstance(params, HumanoidParams):
        links = _from_params(model, params)
    elif getattr(model, "urdf", None):
        links = _from_urdf(model)
    else:
        raise ValueError(f"the multibody scheme needs the link geometry of {model.name} (lengths, centres of mass, "
                         "masses, inertias): give the model HumanoidParams or a URDF")
    _check(model, links)
    return links


def _from_params(model, p) -> Links:
    if p.n != model.nq:
        raise ValueError(f"the multibody scheme: {model.name} has {model.nq} joints, its parameters {p.n} links")
    x = np.concatenate([[0.0], np.cumsum(p.a)])
    joint = np.stack([x[:-1], np.zeros(p.n)], axis=1)
    com = np.stack([x[:-1] + np.subtract(p.a, p.c), np.zeros(p.n)], axis=1)
    point_link, point = [], []
    for name in model.point_names:
        if name not in p.point_names:
            raise ValueError(f"the multibody scheme: point {name!r} of {model.name} is not one of O_0 ... O_n")
        k = p.point_names.index(name)  # O_0 on the base, O_k at the distal end of link k - 1
        point_link.append(k - 1)
        point.append([x[k], 0.0])
    return Links(np.asarray(p.m, float), np.asarray(p.i, float), com, joint, tuple(point_link),
                 np.asarray(point, float).reshape(-1, 2), np.asarray(model.gravity_vector, float))


def _from_urdf(model) -> Links:
    import pinocchio as pin

    from robot.urdf import check_planar_chain

    pm = pin.buildModelFromXML(model.urdf)
    if pm.nq != model.nq:
        raise ValueError(f"the multibody scheme: the URDF of {model.name} has {pm.nq} joints, the model {model.nq}")
    chain = check_planar_chain(pm, f"URDF of {model.name}")
    if "prismatic" in chain.kinds:  # its links turn about their joints: no sliding joints
        joint = chain.joint_names[chain.kinds.index("prismatic")]
        raise ValueError(f"the multibody scheme has revolute joints only: joint '{joint}' of {model.name} is prismatic")
    rows, axis = list(model.extras.get("plane", chain.plane)), chain.axis
    data = pm.createData()
    q0 = np.zeros(pm.nq)
    pin.forwardKinematics(pm, data, q0)
    pin.updateFramePlacements(pm, data)
    n = pm.njoints - 1
    mass, inertia, com, joint = np.zeros(n), np.zeros(n), np.zeros((n, 2)), np.zeros((n, 2))
    for k in range(n):
        oMi, body = data.oMi[k + 1], pm.inertias[k + 1]
        mass[k] = body.mass
        R = oMi.rotation
        inertia[k] = float((R @ body.inertia @ R.T)[axis, axis])
        com[k] = (oMi.rotation @ body.lever + oMi.translation)[rows]
        joint[k] = oMi.translation[rows]
    point_link, point = [], []
    for name in model.point_names:
        fid = pm.getFrameId(name)
        point_link.append(int(pm.frames[fid].parentJoint) - 1)
        point.append(data.oMf[fid].translation[rows])
    return Links(mass, inertia, com, joint, tuple(point_link), np.asarray(point, float).reshape(-1, 2),
                 np.asarray(model.gravity_vector, float))


def _check(model, links: Links) -> None:
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        poses = links.poses(q)
        pts = np.array([links.joint[0] if k < 0 else links.attached(poses, k, p0)
                        for k, p0 in zip(links.point_link, links.point)]).reshape(-1, 2).T
        com = (links.mass @ poses[:, :2]) / links.mass.sum()
        err = max(np.abs(pts - np.array(model.points(q))).max(initial=0.0),
                  np.abs(com - np.array(model.com(q)).ravel()).max())
        if err > 1e-8:
            raise ValueError(f"the multibody scheme: the link geometry read for {model.name} does not reproduce its "
                             f"kinematics (error {err:.2g} m)")


def _rotate(theta, r):
    c, s = ca.cos(theta), ca.sin(theta)
    return ca.vertcat(c * r[0] - s * r[1], s * r[0] + c * r[1])


def _cross(r, f):
    return r[0] * f[1] - r[1] * f[0]


class Multibody(Midpoint):
    """Section 3.7: links in maximal coordinates, hinge forces as variables, midpoint rule."""

    name = "multibody"
    #: The hinge-force variables are the forces divided by this times the robot's weight.
    force_scale = 1.0
    #: Fix the links' linear velocities to zero at the goal too (not only at the start).
    rest_at_end = False

    def __init__(self):
        self.links: Links | None = None

    def layout(self, nq: int, N: int, variables: dict[str, tuple[int, int]]) -> Layout:
        blocks = [Block("q", (N + 1, nq), NODES), Block("v", (N + 1, nq), NODES), Block("u", (N, nq), INTERVALS),
                  Block("links", (N + 1, nq, 3), NODES), Block("link_rates", (N + 1, nq, 3), NODES),
                  Block("joint_forces", (N, nq, 2), INTERVALS)]
        blocks += [Block(name, (N, *shape[::-1]), INTERVALS) for name, shape in variables.items()]
        return Layout(tuple(blocks))

    def _scale(self, links: Links) -> float:
        weight = float(links.mass.sum() * np.linalg.norm(links.gravity))
        return self.force_scale * (weight if weight > 0 else float(links.mass.sum()))

    def stages(self, form, layout: Layout) -> list[Stage]:
        from ocp.terms import Point

        model = form.model
        links = self.links = links_of(model)
        N, n = layout.sizes["q"][0] - 1, model.nq
        step = form.params["dt"]
        nodes = form.task.nodes
        if form.task.grid is None:
            h, weight = np.ones(N), np.ones(N + 1)
        else:
            h = np.diff(nodes) * N
            weight = np.concatenate([[h[0]], (h[:-1] + h[1:]) / 2, [h[-1]]])
        index = layout.unpack(np.arange(layout.n_variables))
        scale = self._scale(links)
        g = ca.DM(links.gravity)

        # The interval: z = [X_i, X_i+1, W_i, W_i+1, u_i, hinge forces_i, contact variables_i].
        X0, X1, W0, W1 = (ca.SX.sym(s, 3 * n) for s in ("X0", "X1", "W0", "W1"))
        u, Hs = ca.SX.sym("u", n), ca.SX.sym("H", 2 * n)
        variables = form.variables()
        s, hs = ca.SX.sym("s"), ca.SX.sym("h")
        dt = step * hs
        Xm, Wm, Am = (X0 + X1) / 2, (W0 + W1) / 2, (W1 - W0) / dt
        H = [scale * Hs[2 * k:2 * k + 2] for k in range(n)]
        theta, omega, alpha = Xm[2::3], Wm[2::3], Am[2::3]
        pts = form.points
        # Points in the plane at the midpoint pose: position, velocity and lever arm on their link.
        arm, pos, vel = {}, {}, {}
        for k in range(model.n_points):
            link = links.point_link[k]
            if link < 0:
                pos[k], vel[k] = ca.DM(links.joint[0]), ca.DM.zeros(2)
                continue
            r = _rotate(theta[link], links.point[k] - links.com[link])
            arm[k] = r
            pos[k] = Xm[3 * link:3 * link + 2] + r
            vel[k] = Wm[3 * link:3 * link + 2] + omega[link] * ca.vertcat(-r[1], r[0])
        c = form.contact_model
        modelled = ca.horzcat(*[c.forces(pos[k][1], vel[k][0]) for k in pts.force_points]) \
            if pts.n_forces else ca.SX(2, 0)
        forces = form.contact.forces(modelled, variables)
        f_all = ca.SX.zeros(2, model.n_points)
        for j, k in enumerate(pts.force_points):
            f_all[:, k] = forces[:, j]
        newton_euler = []
        for k in range(n):
            r_prox = _rotate(theta[k], links.joint[k] - links.com[k])
            force = H[k] + links.mass[k] * g
            torque = _cross(r_prox, H[k]) + u[k]
            if k + 1 < n:
                r_dist = _rotate(theta[k], links.joint[k + 1] - links.com[k])
                force -= H[k + 1]
                torque += -_cross(r_dist, H[k + 1]) - u[k + 1]
            for j, p in enumerate(pts.force_points):
                if links.point_link[p] == k:
                    force += forces[:, j]
                    torque += _cross(arm[p], forces[:, j])
            if form.pseudo_static:  # Table 5.3: no inertial terms, every link in equilibrium
                newton_euler += [-force, -torque]
            else:
                newton_euler += [links.mass[k] * Am[3 * k:3 * k + 2] - force, links.inertia[k] * alpha[k] - torque]
        # The task's terms see the relative joint angles, their rates and accelerations.
        rel = ca.vertcat(theta[0], theta[1:] - theta[:-1])
        rel_v = ca.vertcat(omega[0], omega[1:] - omega[:-1])
        rel_a = ca.vertcat(alpha[0], alpha[1:] - alpha[:-1])
        at = Point(model, rel, rel_v, s, a=rel_a, u=u, forces=f_all, inertial=not form.pseudo_static, _reaction=H[0])
        rows = [("dynamics", ca.vertcat(*newton_euler), 0.0, 0.0), ("kinematics", X1 - X0 - Wm * dt, 0.0, 0.0)]
        rows += list(form.contact.constraints(modelled, variables))
        for t in form.task.constraints:
            if t.needs_inputs:
                e = t.expression(at, form.term_parameters(t))
                rows.append((t.name, e, *t.bounds(e.numel())))
        costs = {f"cost:{t.name}": t.integrand(at, form.term_parameters(t)) * dt
                 for t in form.task.costs if t.needs_inputs}
        gi = ca.vertcat(*[r[1] for r in rows])
        lbg = np.concatenate([np.broadcast_to(r[2], r[1].numel()) for r in rows])
        ubg = np.concatenate([np.broadcast_to(r[3], r[1].numel()) for r in rows])
        outputs = {**{r[0]: r[1] for r in rows}, **costs, "forces": forces, "modelled": modelled, "base_reaction": H[0],
                   "hinge_forces": ca.horzcat(*H)}
        var_index = [index[name].reshape(N, -1) for name in variables]
        lk, lr = index["links"].reshape(N + 1, -1), index["link_rates"].reshape(N + 1, -1)
        interval = Stage(
            name="interval", z=ca.vertcat(X0, X1, W0, W1, u, Hs, *[ca.vec(v) for v in variables.values()]),
            p=form.p, d=ca.vertcat(s, hs), g=gi, c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([lk[:-1], lk[1:], lr[:-1], lr[1:], index["u"], index["joint_forces"].reshape(N, -1),
                             *var_index]).T,
            data=np.vstack([(nodes[:-1] + nodes[1:]) / 2, h]),
            lbg=lbg[:, None].repeat(N, axis=1), ubg=ubg[:, None].repeat(N, axis=1), outputs=outputs, grid=INTERVALS,
        )

        # The node: z = [q_k, v_k, X_k, W_k]: ties to the joint angles, congruence, the state terms.
        q, v, X, W = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("X", 3 * n), ca.SX.sym("W", 3 * n)
        s, w = ca.SX.sym("s"), ca.SX.sym("w")
        th = X[2::3]
        congruence = [X[0:2] + _rotate(th[0], links.joint[0] - links.com[0]) - links.joint[0]]
        for k in range(1, n):
            from_k = X[3 * k:3 * k + 2] + _rotate(th[k], links.joint[k] - links.com[k])
            from_prev = X[3 * k - 3:3 * k - 1] + _rotate(th[k - 1], links.joint[k] - links.com[k - 1])
            congruence.append(from_k - from_prev)
        node_costs, state_rows = form.state(q, v, s)
        node_rows = [("link_angles", th - ca.cumsum(q), 0.0, 0.0, True),
                     ("link_rates", W[2::3] - ca.cumsum(v), 0.0, 0.0, True),
                     ("congruence", ca.vertcat(*congruence), 0.0, 0.0, True)] + list(state_rows)
        gn, lbg, ubg = node_bounds(node_rows, N)
        costs = {f"cost:{k}": val * (step * w) for k, val in node_costs.items()}
        node = Stage(
            name="node", z=ca.vertcat(q, v, X, W), p=form.p, d=ca.vertcat(s, w), g=gn,
            c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([index["q"], index["v"], lk, lr]).T, data=np.vstack([nodes, weight]),
            lbg=lbg, ubg=ubg, outputs={**{r[0]: r[1] for r in node_rows}, **costs}, grid=NODES,
        )
        return [interval, node]

    def bounds(self, layout: Layout, lower, upper, start, goal) -> tuple[np.ndarray, np.ndarray]:
        """The midpoint rule's, and the links' linear velocities zero at both ends (at rest)."""
        lo, hi = (layout.unpack(b).copy() for b in super().bounds(layout, lower, upper, start, goal))
        lo = {k: np.array(val) for k, val in lo.items()}
        hi = {k: np.array(val) for k, val in hi.items()}
        for arr in (lo, hi):
            arr["link_rates"][[0, -1] if self.rest_at_end else [0], :, :2] = 0.0
        return layout.pack(lo), layout.pack(hi)

    def complete_guess(self, layout: Layout, guess: dict, known: dict, p=None, t_nodes=None) -> dict:
        """Link poses and rates from q, v by forward kinematics; hinge forces from Newton-Euler
        solved from the hand back to the ankle, with the known contact forces (else none) and,
        when a solution is known, its link accelerations (else static)."""
        links = self.links
        guess = dict(guess)
        q, v = np.asarray(guess["q"]), np.asarray(guess["v"])
        poses, rates = links.poses(q), links.rates(q, v)
        guess.setdefault("links", poses)
        guess.setdefault("link_rates", rates)
        if "joint_forces" in guess:
            return guess
        N, n = q.shape[0] - 1, links.n
        Wr = guess["link_rates"]
        if "v" in known and t_nodes is not None:
            acc = (Wr[1:] - Wr[:-1]) / np.diff(np.asarray(t_nodes, dtype=float))[:, None, None]
        else:
            acc = np.zeros((N, n, 3))
        f = np.zeros((N, len(links.point_link), 2))
        if known.get("forces") is not None and np.shape(known["forces"]) == f.shape:
            f = np.asarray(known["forces"], dtype=float)
        H = np.zeros((N, n, 2))
        outer = np.zeros((N, 2))  # the force link k exerts on link k + 1
        for k in reversed(range(n)):
            contact = sum((f[:, p] for p in range(len(links.point_link)) if links.point_link[p] == k), np.zeros((N, 2)))
            H[:, k] = links.mass[k] * (acc[:, k, :2] - links.gravity) - contact + outer
            outer = H[:, k]
        guess["joint_forces"] = H / self._scale(links)
        return guess
