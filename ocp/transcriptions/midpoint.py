"""Midpoint-rule collocation (thesis Section 4.1.3): the one place the midpoint rule lives.

States q, v at the N + 1 nodes; torques u and contact variables constant on each interval.
On interval i the equations of motion hold at the midpoint (q_m, v_m) = average of the nodes
with a = (v_{i+1} - v_i) / dt, and q_{i+1} - q_i = v_m dt ties the nodes together. Terms of
the state alone are summed over the nodes times dt (the thesis's L_qd and L_yH), terms with
inputs over the intervals at their midpoints times dt.

On a non-uniform grid (``Task.grid``, made by mesh refinement) interval i is dt h_i long, with
dt = T / N the NLP's parameter and h_i = N (s_{i+1} - s_i) its piece's data, and node k weighs
dt (h_{k-1} + h_k) / 2 (h at the ends): on the uniform grid every h is exactly 1, the thesis's
rule.

Variable blocks, time-major: q (N+1, nq), v (N+1, nq), u (N, nq) and the contact
formulation's (N, ...) blocks (augmented: f (N, n_forces, 2), [F_t, F_n] last).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ocp.assembly import Block, Layout, Stage
from ocp.transcriptions.common import bounds, interpolate, linear_guess, node_bounds, sample_times, stack, steps

NODES, INTERVALS = "nodes", "intervals"


class Midpoint:
    """The midpoint rule.

    Parameters
    ----------
    clock
        Give the NLP a ``clock`` parameter [s0, scale]: the task's time-varying terms (the
        relaxed hand height) then read s0 + scale * t / T instead of t / T, so that a re-plan
        over part of a task (:mod:`ocp.mpc`) weighs each instant as the whole task does.
    """

    name = "midpoint"
    parameters = {"dt": 1}
    clock = False  # (class defaults: the multibody scheme builds on this one without a clock)

    def __init__(self, clock: bool = False):
        if not isinstance(clock, bool):
            raise ValueError(f"clock must be True or False, got {clock!r}")
        if clock:
            self.clock, self.parameters = True, {"dt": 1, "clock": 2}
            self.key, self.options = ("midpoint", "clock"), {"clock": True}

    def parameter_values(self, task) -> dict:
        return {"dt": task.T / task.N, **({"clock": (0.0, 1.0)} if self.clock else {})}

    def _time(self, form, s):
        """What the terms read as t / T at the grid's fraction ``s``."""
        return form.params["clock"][0] + form.params["clock"][1] * s if self.clock else s

    def layout(self, nq: int, N: int, variables: dict[str, tuple[int, int]]) -> Layout:
        blocks = [Block("q", (N + 1, nq), NODES), Block("v", (N + 1, nq), NODES), Block("u", (N, nq), INTERVALS)]
        # A (rows, cols) symbol per interval is stored (N, cols, rows): vec order, time-major.
        blocks += [Block(name, (N, *shape[::-1]), INTERVALS) for name, shape in variables.items()]
        return Layout(tuple(blocks))

    @staticmethod
    def times(grid: str, t_nodes: np.ndarray) -> np.ndarray:
        return t_nodes if grid == NODES else (t_nodes[1:] + t_nodes[:-1]) / 2

    def stages(self, form, layout: Layout) -> list[Stage]:
        N, nq = layout.sizes["q"][0] - 1, form.model.nq
        step = form.params["dt"]
        nodes, h = steps(form.task, N)
        weight = np.concatenate([[h[0]], (h[:-1] + h[1:]) / 2, [h[-1]]])  # all 1 on the uniform grid
        index = layout.unpack(np.arange(layout.n_variables))

        # The interval: z = [q_i, q_i+1, v_i, v_i+1, u_i, contact variables_i].
        q0, q1, v0, v1, u = (ca.SX.sym(s, nq) for s in ("q0", "q1", "v0", "v1", "u"))
        variables = form.variables()
        s, hs = ca.SX.sym("s"), ca.SX.sym("h")  # t / T at the midpoint, the interval's relative length
        dt = step * hs
        qm, vm, am = (q0 + q1) / 2, (v0 + v1) / 2, (v1 - v0) / dt
        at = form.interval(qm, vm, am, u, variables, self._time(form, s))
        rows = [("dynamics", at["dynamics"], 0.0, 0.0), ("kinematics", q1 - q0 - vm * dt, 0.0, 0.0)]
        rows += at["constraints"]
        g, lbg, ubg = stack(rows)
        costs = {f"cost:{k}": v * dt for k, v in at["costs"].items()}
        outputs = {**{r[0]: r[1] for r in rows}, **costs, "forces": at["forces"], "modelled": at["modelled"],
                   "base_reaction": at["base_reaction"]}
        var_index = [index[name].reshape(N, -1) for name in variables]
        interval = Stage(
            name="interval", z=ca.vertcat(q0, q1, v0, v1, u, *[ca.vec(v) for v in variables.values()]),
            p=form.p, d=ca.vertcat(s, hs), g=g, c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([index["q"][:-1], index["q"][1:], index["v"][:-1], index["v"][1:], index["u"],
                             *var_index]).T,
            data=np.vstack([(nodes[:-1] + nodes[1:]) / 2, h]),
            lbg=lbg[:, None].repeat(N, axis=1), ubg=ubg[:, None].repeat(N, axis=1), outputs=outputs, grid=INTERVALS,
        )

        # The node: z = [q_k, v_k], d = [t_k / T, its quadrature weight].
        q, v, s, w = ca.SX.sym("q", nq), ca.SX.sym("v", nq), ca.SX.sym("s"), ca.SX.sym("w")
        node_costs, node_rows = form.state(q, v, self._time(form, s))
        g, lbg, ubg = node_bounds(node_rows, N)
        costs = {f"cost:{k}": v * (step * w) for k, v in node_costs.items()}
        node = Stage(
            name="node", z=ca.vertcat(q, v), p=form.p, d=ca.vertcat(s, w), g=g,
            c=sum(costs.values()) if costs else ca.SX(0),
            index=np.hstack([index["q"], index["v"]]).T, data=np.vstack([nodes, weight]),
            lbg=lbg, ubg=ubg, outputs={**{r[0]: r[1] for r in node_rows}, **costs}, grid=NODES,
        )
        return [interval, node]

    def bounds(self, layout: Layout, lower, upper, start, goal, start_velocity=None, goal_velocity=None,
               goal_node=None) -> tuple[np.ndarray, np.ndarray]:
        """Joint bounds on every node; start and goal fixed, at rest unless their velocities are
        given, the goal held from ``goal_node`` on if given (:func:`common.bounds`)."""
        return bounds(layout, lower, upper, start, goal, start_velocity=start_velocity, goal_velocity=goal_velocity,
                      goal_node=goal_node)

    def initial_guess(self, layout: Layout, start, goal, T: float, nodes=None) -> dict[str, np.ndarray]:
        """Section 4.1.4: joint angles interpolated linearly, their constant rate, zero torques."""
        return linear_guess(layout, start, goal, T, nodes)

    def sample(self, values: dict[str, np.ndarray], grids: dict[str, str], t_nodes: np.ndarray, t) -> dict:
        """Values at times ``t``: node blocks interpolated linearly (the rule's straight lines
        between nodes), interval blocks held constant over their interval."""
        t, interval = sample_times(t, t_nodes)
        return {name: interpolate(array, t_nodes, t) if grids[name] == NODES else array[interval]
                for name, array in values.items()}
