"""Pieces every scheme shares: stacking constraint rows, the grid, bounds and the linear guess."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ocp.assembly import Layout


def stack(rows: list) -> tuple[ca.SX, np.ndarray, np.ndarray]:
    """Expressions and bounds of constraint rows [(name, g, lower, upper, ...)], stacked."""
    if not rows:
        return ca.SX(0, 1), np.zeros(0), np.zeros(0)
    g = ca.vertcat(*[r[1] for r in rows])
    lower = np.concatenate([np.broadcast_to(r[2], r[1].numel()) for r in rows])
    upper = np.concatenate([np.broadcast_to(r[3], r[1].numel()) for r in rows])
    return g, lower, upper


def node_bounds(rows: list, N: int) -> tuple[ca.SX, np.ndarray, np.ndarray]:
    """Node constraint rows [(name, g, lower, upper, at_ends)] over the N + 1 nodes; a row with
    ``at_ends`` False does not bind the fixed end postures."""
    g, lower, upper = stack(rows)
    lbg, ubg = lower[:, None].repeat(N + 1, axis=1), upper[:, None].repeat(N + 1, axis=1)
    at_ends = np.concatenate([np.full(r[1].numel(), bool(r[4])) for r in rows]) if rows else np.zeros(0, bool)
    lbg[np.ix_(~at_ends, [0, N])] = -np.inf
    ubg[np.ix_(~at_ends, [0, N])] = np.inf
    return g, lbg, ubg


def steps(task, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Node times as fractions of T, and each interval's length relative to T / N: exactly 1 on
    the uniform grid, so that the thesis's sums are computed as written."""
    if task.grid is None:
        return np.arange(N + 1) / N, np.ones(N)
    nodes = np.asarray(task.grid, dtype=float)
    return nodes, np.diff(nodes) * N


def bounds(layout: Layout, lower, upper, start, goal, joints=("q",), start_velocity=None, goal_velocity=None,
           goal_node: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Joint bounds on the ``joints`` blocks; start and goal fixed; everything else free.

    The start and the goal are at rest unless ``start_velocity`` / ``goal_velocity`` (rad/s,
    (nq,)) say otherwise (a re-plan from a measured, moving state; a goal on a moving plan). The
    goal is reached at the last node, or at node ``goal_node`` (1 ... N) and held from there to
    the last node (a receding horizon that has passed the task's end: the remaining nodes stay at
    the goal, with the goal's velocity, which must then be zero). Held, only the joint angles are
    fixed after ``goal_node``: the scheme's kinematic rows then give the zero velocities, which
    fixed as well would make equality rows of constants, more of them than variables (casadi
    warns that such an NLP is overconstrained).
    """
    N = layout.sizes["q"][0] - 1
    lo = {b.name: np.full(b.shape, -np.inf) for b in layout.blocks}
    hi = {b.name: np.full(b.shape, np.inf) for b in layout.blocks}
    for name in joints:
        lo[name][:], hi[name][:] = lower, upper
    end = N if goal_node is None else int(goal_node)
    if not 1 <= end <= N:
        raise ValueError(f"goal_node must be a node from 1 to {N}, got {goal_node}")
    v0 = np.zeros(layout.sizes["v"][1]) if start_velocity is None else np.asarray(start_velocity, dtype=float)
    v1 = np.zeros(layout.sizes["v"][1]) if goal_velocity is None else np.asarray(goal_velocity, dtype=float)
    for name, value in (("start_velocity", v0), ("goal_velocity", v1)):
        if value.shape != (layout.sizes["v"][1],) or not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be {layout.sizes['v'][1]} finite rates (rad/s), got {value}")
    if end < N and np.any(v1 != 0):
        raise ValueError("a goal held from goal_node to the last node must be at rest (goal_velocity zero)")
    lo["q"][0] = hi["q"][0] = start
    lo["q"][end:] = hi["q"][end:] = goal
    for arr in (lo, hi):
        arr["v"][0], arr["v"][end] = v0, v1
    return layout.pack(lo), layout.pack(hi)


def linear_guess(layout: Layout, start, goal, T: float, nodes=None) -> dict[str, np.ndarray]:
    """Section 4.1.4: joint angles interpolated linearly, their constant rate, zero torques."""
    N = layout.sizes["u"][0]
    s = (np.linspace(0.0, 1.0, N + 1) if nodes is None else np.asarray(nodes, dtype=float))[:, None]
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    v = np.tile((goal - start) / T, (N + 1, 1))
    v[0] = v[-1] = 0.0
    return {"q": start + s * (goal - start), "v": v, "u": np.zeros(layout.sizes["u"])}


def sample_times(t, t_nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t`` as an array within the horizon, and the interval each time falls in."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if np.any(t < t_nodes[0] - 1e-12) or np.any(t > t_nodes[-1] + 1e-12):
        raise ValueError(f"sample times must lie in [{t_nodes[0]:g}, {t_nodes[-1]:g}] s")
    return t, np.clip(np.searchsorted(t_nodes, t, side="right") - 1, 0, len(t_nodes) - 2)


def interpolate(array: np.ndarray, t_nodes: np.ndarray, t: np.ndarray) -> np.ndarray:
    """A node block (N + 1, ...) interpolated linearly at times ``t``."""
    flat = array.reshape(array.shape[0], -1)
    cols = [np.interp(t, t_nodes, flat[:, j]) for j in range(flat.shape[1])]
    return np.stack(cols, axis=-1).reshape((t.size, *array.shape[1:]))


def cubic_hermite(q: np.ndarray, v: np.ndarray, t_nodes: np.ndarray, t: np.ndarray,
                  interval: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q at times ``t`` by the cubic Hermite polynomial of (q_i, v_i, q_i+1, v_i+1) on each
    one's ``interval`` i, and v as its derivative: both exact at the nodes. q, v (N + 1, nq)."""
    q, v, i = np.asarray(q, dtype=float), np.asarray(v, dtype=float), interval
    h = (t_nodes[i + 1] - t_nodes[i])[:, None]
    x = np.clip((t - t_nodes[i])[:, None] / h, 0.0, 1.0)
    x2, x3 = x * x, x * x * x
    q0, q1, v0, v1 = q[i], q[i + 1], v[i], v[i + 1]
    at = (2 * x3 - 3 * x2 + 1) * q0 + (x3 - 2 * x2 + x) * h * v0 + (3 * x2 - 2 * x3) * q1 + (x3 - x2) * h * v1
    rate = (6 * x2 - 6 * x) * (q0 - q1) / h + (3 * x2 - 4 * x + 1) * v0 + (3 * x2 - 2 * x) * v1
    return at, rate
