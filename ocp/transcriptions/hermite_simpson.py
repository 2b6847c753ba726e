"""Hermite-Simpson collocation, separated form: the one place it lives.

States q, v at the N + 1 nodes (the blocks q, v of the midpoint rule, so a solution of one
starts the other) and at each interval's midpoint (qc, vc); accelerations are variables at the
nodes (a) and at the midpoints (ac): the implicit form of the thesis, the equations of motion
ID(q, v, a) - u - tau_contact = 0 hold at every collocation point (group ``dynamics``).

On interval i, of length h (dt = T / N on the uniform grid), the cubic Hermite polynomials of
the states are tied together by

    qc = (q0 + q1) / 2 + h / 8 (v0 - v1)         vc = (v0 + v1) / 2 + h / 8 (a0 - a1)
    q1 - q0 = h / 6 (v0 + 4 vc + v1)             v1 - v0 = h / 6 (a0 + 4 ac + a1)

(groups ``hermite_q``, ``hermite_v``, ``simpson_q``, ``simpson_v``).

Torques: continuous and piecewise linear. ``u`` (N, nq) is the torque at the start of each
interval (grid ``interval_starts``); it changes linearly to the next interval's start torque and
is held over the last interval (u(t_N) = u_N-1), so the N values of the Result's ``u``
determine u(t) completely and it is affine on every interval. Torques constant on each interval
would make the torque, and so the acceleration, jump at every node: the residual at a node would
need a one-sided acceleration per interval, and the acceleration would ramp within every
interval (a constant torque cannot follow the gravity torque as the posture changes) and jump
back at the next node, a sawtooth that L_qdd, evaluated at the collocation points, pays for.
Measured with constant torques (and one-sided accelerations at the nodes): on the humanoid
(supine to standing, N = 100) L_qdd was nine times the midpoint rule's and the total cost twice
it, and the double pendulum's swing-up cost converged only as h^2 (1.68, 0.87, 0.66 at N = 15,
30, 60, against 0.588). With continuous torques the acceleration is continuous, one per node
(0.600, 0.5890, 0.5883), and the cost of supine to standing is the midpoint rule's within 1 %.

Where each piece is evaluated. The node stage holds everything at node k: the residual with
a_k and u(t_k), the contact formulation's variables at the node (block ``<name>_nodes``, (N+1,
...); augmented: f_nodes (N+1, n_forces, 2)) and its constraints, the task's input terms'
constraints (the humanoid's foot) and the node's share of every cost. The interval stage holds
the midpoint: its residual with ac and u(t_c) = (u_i + u_i+1) / 2 (u_N-1 on the last interval),
its contact variables (block ``<name>``, (N, ...), the midpoint rule's block: augmented f
(N, n_forces, 2)), its constraints, the four defects and the midpoint's share of every cost. The
interval stage's ``forces``, ``modelled`` and ``base_reaction`` outputs, and the constraints the Result
reads (``foot``: its ``constraints["foot"]``), are the midpoint's, so the Result's ``forces``, ``base_reaction``
and ``constraints`` keep their meaning and grid ``intervals``. Constraints of the state alone
(the guard heights of inactive points) hold at the nodes, relaxed at the fixed ends as in the
midpoint rule, and at every midpoint. Joint bounds hold on q and qc.

Costs: Simpson's rule on each interval, h / 6 (L(t_i) + 4 L(t_c) + L(t_i+1)), for every term,
of the state alone (L_qd, L_yH) or with inputs (L_u, L_qdd): the node stage weighs node k by
(h_k-1 + h_k) / 6 (h / 6 at the two ends, h / 3 inside on the uniform grid), the interval
stage its midpoint by 4 h / 6.

The pseudo-static phase of PS+D is solved with the midpoint rule (``pseudo_static_scheme``):
without inertial terms the balance G(q) - u - tau_contact = 0 at the three points of the last
interval, where one torque is held, would fix three postures to one static torque (tried: 431
and 742 pseudo-static iterations on standing to prone and supine to standing, against 211 and
104, and the first's dynamic phase then failed). Its q, v, u and f blocks start this scheme;
:meth:`HermiteSimpson.complete_guess` derives the rest. Starting the dynamic phase from a
midpoint-rule Result instead (``solve(initial_guess=midpoint_result, pseudo_static=False)``) took
26 to 48 iterations on the four benchmark tasks at N = 50 and 100, and on standing to prone
(N = 100) reached a 3.8 times cheaper optimum than PS+D, whose dynamic phase stops in one with
large accelerations.

Grids: ``nodes`` (q, v, a, the nodes' contact variables), ``intervals`` (times: the midpoints;
qc, vc, ac, the midpoints' contact variables) and ``interval_starts`` (u).
:meth:`HermiteSimpson.sample` gives q by the cubic Hermite polynomial of (q_i, v_i, q_i+1, v_i+1)
on each interval, the scheme's own (its midpoint value is the Hermite formula for qc and, at a
solution, its midpoint slope is vc by the Simpson defect of q), v by its derivative (the
quadratic through v_i, vc, v_i+1), and u linearly.

Variable blocks, time-major: q, v, a (N+1, nq), u (N, nq), qc, vc, ac (N, nq), and each contact
variable at the nodes (N+1, ...) and at the midpoints (N, ...).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ocp.assembly import Block, Layout, Stage
from ocp.transcriptions.common import (bounds, cubic_hermite, interpolate, linear_guess, node_bounds, sample_times,
                                       stack, steps)

NODES, INTERVALS, STARTS = "nodes", "intervals", "interval_starts"

#: Simpson's weights of an interval's start, midpoint and end, as fractions of its length.
SIMPSON = (1 / 6, 4 / 6, 1 / 6)



def _at_nodes(name: str) -> str:
    return f"{name}_nodes"


class HermiteSimpson:
    name = "hermite_simpson"
    parameters = {"dt": 1}
    pseudo_static_scheme = "midpoint"

    def __init__(self) -> None:
        # Per built layout: the contact model on numbers, for complete_guess.
        self._contact_guess: dict[Layout, tuple] = {}

    def parameter_values(self, task) -> dict:
        return {"dt": task.T / task.N}

    def layout(self, nq: int, N: int, variables: dict[str, tuple[int, int]]) -> Layout:
        if N < 2:
            raise ValueError(f"hermite_simpson needs N >= 2 intervals, got {N}")
        blocks = [Block("q", (N + 1, nq), NODES), Block("v", (N + 1, nq), NODES), Block("u", (N, nq), STARTS),
                  Block("a", (N + 1, nq), NODES), Block("qc", (N, nq), INTERVALS), Block("vc", (N, nq), INTERVALS),
                  Block("ac", (N, nq), INTERVALS)]
        # A (rows, cols) symbol per point is stored (count, cols, rows): vec order, time-major.
        blocks += [Block(name, (N, *shape[::-1]), INTERVALS) for name, shape in variables.items()]
        blocks += [Block(_at_nodes(name), (N + 1, *shape[::-1]), NODES) for name, shape in variables.items()]
        return Layout(tuple(blocks))

    @staticmethod
    def times(grid: str, t_nodes: np.ndarray) -> np.ndarray:
        if grid == NODES:
            return t_nodes
        if grid == STARTS:
            return t_nodes[:-1]
        return (t_nodes[1:] + t_nodes[:-1]) / 2

    def stages(self, form, layout: Layout) -> list[Stage]:
        N, nq = layout.sizes["q"][0] - 1, form.model.nq
        step = form.params["dt"]
        nodes, h = steps(form.task, N)
        index = layout.unpack(np.arange(layout.n_variables))
        names = list(form.contact.variables(form.points.n_forces))

        # The interval: z = [q_i, q_i+1, v_i, v_i+1, a_i, a_i+1, u_i, u_j, qc, vc, ac, contact
        # variables at the midpoint], d = [t_c / T, length / (T / N), share of u_j in u(t_c)];
        # j = i + 1 (share 1/2), on the last interval j = N - 2 (share 0: u_N-1 is held).
        q0, q1, v0, v1, a0, a1, u, u_next, qc, vc, ac = (
            ca.SX.sym(s, nq) for s in ("q0", "q1", "v0", "v1", "a0", "a1", "u", "u_next", "qc", "vc", "ac"))
        variables = form.variables()
        s, hs, share = ca.SX.sym("s"), ca.SX.sym("h"), ca.SX.sym("share")
        dt = step * hs
        at = form.interval(qc, vc, ac, (1 - share) * u + share * u_next, variables, s)
        state_costs, state_rows = form.state(qc, vc, s)
        rows = [
            ("hermite_q", qc - (q0 + q1) / 2 - dt / 8 * (v0 - v1), 0.0, 0.0),
            ("hermite_v", vc - (v0 + v1) / 2 - dt / 8 * (a0 - a1), 0.0, 0.0),
            ("simpson_q", q1 - q0 - dt / 6 * (v0 + 4 * vc + v1), 0.0, 0.0),
            ("simpson_v", v1 - v0 - dt / 6 * (a0 + 4 * ac + a1), 0.0, 0.0),
            ("dynamics", at["dynamics"], 0.0, 0.0),
        ]
        rows += at["constraints"]
        rows += [r[:4] for r in state_rows]  # no fixed posture at a midpoint: every bound holds
        g, lbg, ubg = stack(rows)
        costs = {f"cost:{k}": dt * SIMPSON[1] * c for k, c in {**at["costs"], **state_costs}.items()}
        outputs = {**{r[0]: r[1] for r in rows}, **costs, "forces": at["forces"], "modelled": at["modelled"],
                   "base_reaction": at["base_reaction"]}
        following = np.r_[np.arange(1, N), N - 2]
        interval = Stage(
            name="interval",
            z=ca.vertcat(q0, q1, v0, v1, a0, a1, u, u_next, qc, vc, ac, *[ca.vec(x) for x in variables.values()]),
            p=form.p, d=ca.vertcat(s, hs, share), g=g, c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([index["q"][:-1], index["q"][1:], index["v"][:-1], index["v"][1:], index["a"][:-1],
                             index["a"][1:], index["u"], index["u"][following], index["qc"], index["vc"],
                             index["ac"], *[index[name].reshape(N, -1) for name in names]]).T,
            data=np.vstack([(nodes[:-1] + nodes[1:]) / 2, h, np.r_[np.full(N - 1, 0.5), 0.0]]),
            lbg=lbg[:, None].repeat(N, axis=1), ubg=ubg[:, None].repeat(N, axis=1), outputs=outputs, grid=INTERVALS,
        )

        # The node: z = [q_k, v_k, a_k, u(t_k), contact variables at the node], d = [t_k / T, its
        # Simpson weight relative to T / N]; u(t_k) is u_k, and u_N-1 at the last node.
        q, v, a, un = (ca.SX.sym(s, nq) for s in ("q", "v", "a", "u"))
        variables = form.variables()
        sn, w = ca.SX.sym("s"), ca.SX.sym("w")
        at = form.interval(q, v, a, un, variables, sn)
        state_costs, state_rows = form.state(q, v, sn)
        rows = [("dynamics", at["dynamics"], 0.0, 0.0)] + at["constraints"]
        g, lbg, ubg = node_bounds([(*r, True) for r in rows] + state_rows, N)
        costs = {f"cost:{k}": step * w * c for k, c in {**at["costs"], **state_costs}.items()}
        weight = SIMPSON[0] * (np.r_[h, 0.0] + np.r_[0.0, h])
        node = Stage(
            name="node", z=ca.vertcat(q, v, a, un, *[ca.vec(x) for x in variables.values()]), p=form.p,
            d=ca.vertcat(sn, w), g=g, c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([index["q"], index["v"], index["a"], index["u"][np.minimum(np.arange(N + 1), N - 1)],
                             *[index[_at_nodes(name)].reshape(N + 1, -1) for name in names]]).T,
            data=np.vstack([nodes, weight]), lbg=lbg, ubg=ubg,
            outputs={**{r[0]: r[1] for r in rows + state_rows}, **costs}, grid=NODES,
        )

        # The contact model on numbers, for complete_guess: (q, v, p) -> modelled (2 x n_forces).
        law = ca.Function("hermite_simpson_modelled", [q, v, form.p], [at["modelled"]], ["q", "v", "p"],
                          ["modelled"])
        p_built = form.spec.pack(form.parameter_values(form.task, self.parameter_values(form.task)))
        self._contact_guess[layout] = (law, p_built, form.contact, names)
        return [interval, node]

    def bounds(self, layout: Layout, lower, upper, start, goal) -> tuple[np.ndarray, np.ndarray]:
        """Joint bounds on every node and midpoint; start and goal fixed, at rest; everything
        else free."""
        return bounds(layout, lower, upper, start, goal, joints=("q", "qc"))

    def initial_guess(self, layout: Layout, start, goal, T: float, nodes=None) -> dict[str, np.ndarray]:
        """Section 4.1.4, as the midpoint rule's: angles interpolated linearly, their constant
        rate, zero torques. The other blocks follow from these in :meth:`complete_guess`."""
        return linear_guess(layout, start, goal, T, nodes)

    def complete_guess(self, layout: Layout, guess: dict, known: dict, p=None, t_nodes=None) -> dict:
        """The blocks this scheme adds, from q and v (the guess's or a known solution's: a
        midpoint-rule phase or Result), unless given.

        a by finite differences of v (central inside, one-sided at the ends), ac = (v_i+1 -
        v_i) / h, vc and qc by the Hermite formulas; contact variables from the contact model at
        each point's state, with the solve's parameters ``p`` (else those the NLP was built with);
        ``t_nodes`` the node times (s).
        """
        guess = dict(guess)
        if t_nodes is None:
            raise ValueError("hermite_simpson.complete_guess needs the node times t_nodes")
        h = np.diff(np.asarray(t_nodes, dtype=float))[:, None]
        q, v = guess["q"], guess["v"]
        t = np.r_[0.0, np.cumsum(h)]
        guess.setdefault("a", np.gradient(v, t, axis=0, edge_order=1))
        guess.setdefault("ac", np.diff(v, axis=0) / h)
        a = guess["a"]
        guess.setdefault("qc", (q[:-1] + q[1:]) / 2 + h / 8 * (v[:-1] - v[1:]))
        guess.setdefault("vc", (v[:-1] + v[1:]) / 2 + h / 8 * (a[:-1] - a[1:]))
        law, p_built, contact, names = self._contact_guess[layout]
        p = p_built if p is None else np.asarray(p, dtype=float)
        for (qk, vk), rename in (((q, v), _at_nodes), ((guess["qc"], guess["vc"]), str)):
            if all(rename(name) in guess for name in names):
                continue
            count = qk.shape[0]
            modelled = np.array(law.map(count)(qk.T, vk.T, p)).T.reshape(count, -1, 2)
            for name, value in contact.initial_guess(modelled).items():
                guess.setdefault(rename(name), value)
        return guess

    # -- reading a solution ---------------------------------------------------------------------

    def sample(self, values: dict[str, np.ndarray], grids: dict[str, str], t_nodes: np.ndarray, t) -> dict:
        """Values at times ``t``.

        With both q and v given: q by the cubic Hermite polynomial of (q_i, v_i, q_i+1, v_i+1)
        on each interval (the scheme's own: at the midpoint it is the Hermite formula for qc),
        v by its derivative, the quadratic through v_i, vc, v_i+1 (both exact at the nodes).
        Without v, q and any other node block (points) are interpolated linearly. Blocks at the
        interval starts (u) change linearly to the next start's value and are held over the last
        interval; midpoint blocks (forces, base reaction, constraints) are held constant over their
        interval.
        """
        t, i = sample_times(t, t_nodes)
        N = len(t_nodes) - 1
        h = t_nodes[i + 1] - t_nodes[i]
        x = np.clip((t - t_nodes[i]) / h, 0.0, 1.0)
        out = {}
        if "q" in values and "v" in values and grids.get("q") == NODES and grids.get("v") == NODES:
            out["q"], out["v"] = cubic_hermite(values["q"], values["v"], t_nodes, t, i)
        for name, array in values.items():
            if name in out:
                continue
            array = np.asarray(array)
            if grids[name] == NODES:
                out[name] = interpolate(array, t_nodes, t)
            elif grids[name] == STARTS:
                held = i == N - 1  # the last interval holds its start value
                share = np.where(held, 0.0, x).reshape((-1,) + (1,) * (array.ndim - 1))
                out[name] = (1 - share) * array[i] + share * array[np.minimum(i + 1, N - 1)]
            else:
                out[name] = array[i]
        return {name: out[name] for name in values}
