"""FATROP on the stage-wise form of an NLP: a Riccati-based interior point beside Ipopt.

Ipopt factorises the whole KKT matrix with MUMPS, and again after every inertia correction;
FATROP (in the casadi wheel) solves each Newton step by a Riccati recursion over the stages, in
time linear in N. It needs the NLP in *stage-wise* form:

    variables  [x_0 u_0 x_1 u_1 ... x_N],
    rows       [gap_0 con_0 gap_1 con_1 ... con_N],  gap_k = x_{k+1} - F(x_k, u_k),

with every con_k row and every Hessian entry inside one stage's (x_k, u_k). A collocation NLP
has that structure once its variables are grouped: the state x_k is everything a scheme keeps
at node k (the midpoint rule's q_k, v_k; Hermite-Simpson's accelerations and node forces too),
and the controls u_k are everything of interval k (torques, contact forces, collocation
variables) together with a copy of the next state. The interval's rows then read (x_k, u_k)
only, the gap x_{k+1} - copy_k = 0 is linear, and the node's rows and costs read x_k. Nothing
is differentiated again: the same stages (and their compiled derivatives) are gathered by
:class:`ocp.assembly.BlockNLP` in the new order, with one more linear stage for the gaps.

The start and goal states stay fixed by their bounds (FATROP makes them stage equalities); the
copies have no bounds (their states carry them). A solution comes back in the block NLP's
variables and rows, so a Result is made from it as from Ipopt's.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ocp.assembly import BlockNLP, Stage

#: FATROP's settings unless overridden (its own names, and two of ours: ``max_wall_time`` in s,
#: the guard's, and ``convexify_margin``, :class:`StageConvexified`'s). Tolerance and iteration
#: limit as Ipopt's.
FATROP_DEFAULTS = {"tol": 1e-8, "max_iter": 3000}
OUR_OPTIONS = ("max_wall_time", "convexify_margin")


#: FATROP's return flags (its IpSolverReturnFlag, in order) in Ipopt's words.
RETURN_FLAGS = ("Solve_Succeeded", "Maximum_Iterations_Exceeded", "Search_Direction_Becomes_Too_Small",
                "Solved_To_Acceptable_Level", "Infeasible_Problem_Detected", "Feasible_Point_Found",
                "Diverging_Iterates", "Error_In_Step_Computation", "Invalid_Option", "Internal_Error")


def status(flag: int) -> str:
    """FATROP's return flag in Ipopt's words (4, its "local infeasibility", is what a restoration
    phase that ends at an infeasible point reports)."""
    return RETURN_FLAGS[flag] if 0 <= flag < len(RETURN_FLAGS) else f"FATROP_unknown_{flag}"


class Guard(ca.Callback):
    """A stop FATROP obeys: it has no time limit and never returns to Python, so neither Ctrl-C nor a
    deadline would end a solve. Evaluated with the constraints, every iteration, it is 0 until
    :meth:`arm`'s deadline passes or Ctrl-C is pressed (:meth:`interrupt`), then NaN: every trial
    point fails and FATROP returns. Not while FATROP evaluates nothing: on prone_to_standing its
    restoration phase stayed inside its linear solves for more than 15 minutes (py-spy), and
    nothing in the process can end that."""

    def __init__(self, name: str):
        ca.Callback.__init__(self)
        self.deadline, self.stopped = float("inf"), None
        self.construct(name, {})

    def arm(self, seconds: float | None) -> None:
        self.deadline = time.monotonic() + (float("inf") if seconds is None else seconds)
        self.stopped = None

    def get_n_in(self):
        return 1  # a variable, read by nothing: without an input casadi would evaluate it once, when built

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(1, 1)

    def get_n_out(self):
        return 1

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1)

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):  # a constant to every derivative casadi takes
        return ca.Function(name, [ca.MX.sym("x"), ca.MX.sym("out")], [ca.MX(1, 1)], inames, onames, opts)

    def interrupt(self) -> None:
        """Stop at the next evaluation (Ctrl-C's handler calls this; Python runs it during one)."""
        self.stopped = "interrupted"

    def eval(self, arg):
        try:
            if self.stopped is None and time.monotonic() > self.deadline:
                self.stopped = "max_wall_time"
        except KeyboardInterrupt:  # raised by Ctrl-C's handler, which has called interrupt()
            pass
        return [float("nan") if self.stopped else 0.0]


class StageConvexified(ca.Callback):
    """The Lagrangian's Hessian with each stage's block made positive definite: its eigenvalues
    clipped at ``margin`` from below (casadi's "eigen-clip", which FATROP's casadi interface does
    not apply to a Hessian handed over in ``cache``).

    FATROP's Riccati recursion factorises each stage's reduced Hessian by Cholesky and, where one
    is not positive definite, regularises the whole Hessian and factorises again. Far from an
    optimum the contact law's terms make blocks indefinite, and on the prone tasks that sent
    FATROP into a restoration phase that did not return. With every block positive definite so
    is every stage's reduced Hessian (in exact arithmetic), so curvature asks for no correction.
    The price is a Newton step on a different Hessian wherever a block was indefinite:
    convergence slows from superlinear to linear. What it showed (``benchmarks/solvers.py
    --convexify``): FATROP still reports indefinite stages near the optimum, where now none
    is, so its stalls there are its factorisation's numerics, not the problem's curvature. The
    stage-wise form keeps every Hessian entry inside one stage's (x_k, u_k): the blocks are the
    stages.

    ``hessian`` is the upper triangle (x, p, lam_f, lam_g) -> H, ``sizes`` the stages' widths.
    """

    def __init__(self, name: str, hessian: ca.Function, sizes: list[int], margin: float):
        ca.Callback.__init__(self)
        self.hessian, self.margin = hessian, margin
        starts = np.concatenate([[0], np.cumsum(sizes)])
        rows, cols = (np.asarray(i) for i in hessian.sparsity_out(0).get_triplet())
        stage = np.searchsorted(starts, rows, side="right") - 1
        if np.any(stage != np.searchsorted(starts, cols, side="right") - 1):
            raise ValueError("the Hessian couples two stages: it has no stage-wise blocks to convexify")
        # one stack per width (every interval stage has one, the last node another), and where each
        # block's entries go in the output (block-diagonal: a block's columns follow each other)
        offsets = np.concatenate([[0], np.cumsum(np.square(sizes))])
        self.stacks = []
        for width in dict.fromkeys(sizes):
            members = np.flatnonzero(np.asarray(sizes) == width)
            mine = np.isin(stage, members)
            self.stacks.append((width, members.size, np.flatnonzero(mine), np.searchsorted(members, stage[mine]),
                                rows[mine] - starts[stage[mine]], cols[mine] - starts[stage[mine]],
                                offsets[members][:, None] + np.arange(width * width)))
        self.n_out = int(offsets[-1])
        # numpy buffers in and out: casadi's DM conversions would cost more than the clipping
        self.buffer, self.evaluate = hessian.buffer()
        self.values = np.empty(hessian.nnz_out(0))
        self.buffer.set_res(0, memoryview(self.values))
        self.pattern = ca.diagcat(*[ca.Sparsity.dense(n, n) for n in sizes])
        self.construct(name, {})

    def get_n_in(self):
        return self.hessian.n_in()

    def get_sparsity_in(self, i):
        return self.hessian.sparsity_in(i)

    def get_n_out(self):
        return 1

    def get_sparsity_out(self, i):
        return self.pattern

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        for k, a in enumerate(arg):
            self.buffer.set_arg(k, a)
        self.evaluate()
        values, out = self.values, np.frombuffer(res[0], dtype=float)
        for width, count, entries, which, i, j, place in self.stacks:
            stack = np.zeros((count, width, width))
            stack[which, i, j] = values[entries]
            stack[which, j, i] = values[entries]
            # only the blocks with an eigenvalue below the margin change: found by Cholesky, cheaper than eigh
            shifted = stack - self.margin * np.eye(width)
            low = [] if _positive_definite(shifted) else [k for k in range(count)
                                                          if not _positive_definite(shifted[k])]
            if low:
                eigenvalues, vectors = np.linalg.eigh(stack[low])
                stack[low] = (vectors * np.maximum(eigenvalues, self.margin)[:, None, :]) @ vectors.transpose(0, 2, 1)
            out[place] = stack.reshape(count, -1)  # symmetric: row-major is column-major
        return 0


def _positive_definite(matrix: np.ndarray) -> bool:
    """Whether ``matrix`` (or every matrix of a stack) is positive definite."""
    try:
        np.linalg.cholesky(matrix)
        return True
    except np.linalg.LinAlgError:
        return False


class NoStagewiseForm(ValueError):
    """The NLP's stages do not fit the stage-wise form (a row or cost couples non-neighbours)."""


@dataclass
class StagewiseNLP:
    """A built block NLP rearranged for FATROP (see the module).

    Attributes
    ----------
    block
        The stage-wise :class:`BlockNLP` (its variables ``y``, rows in FATROP's order).
    dims
        FATROP's ``N``, ``nx``, ``nu``, ``ng`` (lists of length N + 1).
    y_of_x
        Where each block-NLP variable sits in ``y``.
    copies, copied
        (N, nx) positions in ``y`` of each interval's copy of the next state, and the block-NLP
        variables they copy.
    n_rows
        The block NLP's rows (the first stage rows, in its own order).
    """

    block: BlockNLP
    dims: dict
    y_of_x: np.ndarray
    copies: np.ndarray
    copied: np.ndarray
    n_rows: int
    guard: Guard = field(default_factory=lambda: Guard("fatrop_guard"))
    convexified: dict = field(default_factory=dict)  # margin -> StageConvexified (the solvers call, not own, them)

    @classmethod
    def of(cls, nlp, functions: dict) -> "StagewiseNLP":
        """The stage-wise form of a built :class:`ocp.problem.NLP` whose stages are "interval"
        (reading nodes k, k + 1 and interval k) and "node" (reading node k), with ``functions`` its
        stages' derivative Functions (compiled or not). Raises :class:`NoStagewiseForm` otherwise."""
        scheme = f"the {nlp.scheme.name} transcription"
        names = [s.name for s in nlp.stages]
        if sorted(names) != ["interval", "node"] or nlp.block.budget_rows:
            raise NoStagewiseForm(f"FATROP needs an NLP of interval and node stages without budget rows; {scheme} "
                                  f"has stages {names} and {nlp.block.budget_rows} budget row(s): use solver='ipopt'")
        stages = {s.name: s for s in nlp.stages}
        layout = nlp.layout
        index = layout.unpack(np.arange(layout.n_variables))
        node_blocks = [b.name for b in layout.blocks if b.grid == "nodes"]
        N = layout.sizes[node_blocks[0]][0] - 1
        X = np.hstack([index[b].reshape(N + 1, -1) for b in node_blocks])  # (N + 1, nx): node k's variables
        W = np.hstack([index[b.name].reshape(N, -1) for b in layout.blocks if b.grid != "nodes"])  # (N, nw)
        nx, nw = X.shape[1], W.shape[1]
        width = 2 * nx + nw
        starts = np.arange(N)[:, None] * width
        y_of_x = np.empty(layout.n_variables, dtype=np.int64)
        y_of_x[X[:N]] = starts + np.arange(nx)
        y_of_x[X[N]] = N * width + np.arange(nx)
        y_of_x[W] = starts + nx + np.arange(nw)
        copies = starts + nx + nw + np.arange(nx)
        ny = N * width + nx

        node_of, column_of = np.full(layout.n_variables, -1), np.full(layout.n_variables, -1)
        node_of[X] = np.arange(N + 1)[:, None]
        column_of[X] = np.arange(nx)[None, :]
        interval_of = np.full(layout.n_variables, -1)
        interval_of[W] = np.arange(N)[:, None]

        interval, node = copy.copy(stages["interval"]), copy.copy(stages["node"])
        if interval.count != N or node.count != N + 1:
            raise NoStagewiseForm(f"FATROP needs {N} interval and {N + 1} node pieces, not {interval.count} and "
                                  f"{node.count}")
        k = np.arange(N)[None, :]
        here, nxt = node_of[interval.index] == k, node_of[interval.index] == k + 1
        inside = interval_of[interval.index] == k
        if not np.all(here | nxt | inside):
            raise NoStagewiseForm(f"{scheme} has no stage-wise form for FATROP (an interval's rows read variables "
                                  "of other intervals, or of nodes other than its two): use solver='ipopt'")
        interval.index = np.where(nxt, copies[np.arange(N)[None, :], column_of[interval.index]],
                                  y_of_x[interval.index])
        if not np.all(node_of[node.index] == np.arange(N + 1)[None, :]):
            raise NoStagewiseForm(f"{scheme} has no stage-wise form for FATROP (a node's rows read variables of "
                                  "an interval): use solver='ipopt'")
        node.index = y_of_x[node.index]

        state, copied_state = ca.SX.sym("x_next", nx), ca.SX.sym("x_copy", nx)
        gap = Stage(name="gap", z=ca.vertcat(state, copied_state), p=interval.p, d=ca.SX(0, 1),
                    g=state - copied_state, c=ca.SX(0),
                    index=np.vstack([y_of_x[X[1:]].T, copies.T]), data=np.zeros((0, N)),
                    lbg=np.zeros((nx, N)), ubg=np.zeros((nx, N)), outputs={})

        ni, nn = interval.g.numel(), node.g.numel()
        first_node, first_gap = N * ni, N * ni + (N + 1) * nn
        order = []
        for j in range(N):  # gap_j, then con_j: interval j's rows and node j's
            order += range(first_gap + j * nx, first_gap + (j + 1) * nx)
            order += range(j * ni, (j + 1) * ni)
            order += range(first_node + j * nn, first_node + (j + 1) * nn)
        order += range(first_node + N * nn, first_node + (N + 1) * nn)
        block = BlockNLP(ny, nlp.block.n_parameters, [interval, node, gap],
                         {"interval": functions["interval"], "node": functions["node"]},
                         row_order=np.array(order))
        dims = {"N": N, "nx": [nx] * (N + 1), "nu": [nw + nx] * N + [0], "ng": [ni + nn] * N + [nn]}
        return cls(block, dims, y_of_x, copies, X[1:], first_gap)

    def variables(self, x: np.ndarray) -> np.ndarray:
        """y from the block NLP's x: its entries, and each copy equal to the state it copies."""
        x = np.asarray(x, dtype=float).ravel()
        y = np.empty(self.block.nx)
        y[self.y_of_x] = x
        y[self.copies] = x[self.copied]
        return y

    def bounds(self, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray, ubg: np.ndarray) -> dict:
        """The block NLP's bounds as FATROP's: copies free, gap rows zero, rows reordered."""
        lby, uby = np.full(self.block.nx, -np.inf), np.full(self.block.nx, np.inf)
        lby[self.y_of_x], uby[self.y_of_x] = lbx, ubx
        rows = self.block.row_order
        lower = np.concatenate([np.asarray(lbg, dtype=float), np.zeros(self.block.ng - self.n_rows)])
        upper = np.concatenate([np.asarray(ubg, dtype=float), np.zeros(self.block.ng - self.n_rows)])
        return {"lbx": lby, "ubx": uby, "lbg": lower[rows], "ubg": upper[rows]}

    def block_rows(self, values: np.ndarray) -> np.ndarray:
        """Row values (g or its multipliers) of FATROP's NLP in the block NLP's rows."""
        stage_rows = np.empty(self.block.ng)
        stage_rows[self.block.row_order] = np.asarray(values, dtype=float).ravel()
        return stage_rows[:self.n_rows]

    def solver(self, name: str, options: dict | None = None, verbose: bool = False) -> ca.Function:
        """FATROP on this form, with our assembled derivatives in the Functions it looks up:
        the gradient, the Jacobian with g, and the full (not triangular) Lagrangian Hessian with
        the Lagrangian's gradient; with ``convexify_margin`` in ``options``, each stage's block of
        it made positive definite (:class:`StageConvexified`). (casadi's ``convexify_strategy`` is
        not offered: with FATROP it changes the Hessian's pattern but not the values handed over,
        and the solve stopped after two iterations.)"""
        b = self.block
        functions = b.options
        x, p = b.problem["x"], b.problem["p"]
        stop = self.guard(x[0])
        problem = {**b.problem, "g": b.problem["g"] + stop}  # NaN once the guard stops the solve
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", b.ng)
        grad = functions["grad_f"](x, p)[1]
        g, jac = functions["jac_g"](x, p)
        g = g + stop
        settings = {**FATROP_DEFAULTS, "print_level": 5 if verbose else 0, **(options or {})}
        margin = settings.get("convexify_margin")
        if margin is None:
            upper = functions["hess_lag"](x, p, lam_f, lam_g)
            full = upper + upper.T - ca.diag(ca.diag(upper))
        else:
            if margin not in self.convexified:
                sizes = [n + m for n, m in zip(self.dims["nx"], self.dims["nu"])]
                self.convexified[margin] = StageConvexified("convexified_hessian", functions["hess_lag"], sizes,
                                                            margin)
            full = self.convexified[margin](x, p, lam_f, lam_g)
        cache = {
            "nlp_grad_f": ca.Function("nlp_grad_f", [x, p], [grad], ["x", "p"], ["grad_f_x"]),
            "nlp_jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac_g_x"]),
            "nlp_hess_l": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g],
                                      [lam_f * grad + ca.mtimes(jac.T, lam_g), full],
                                      ["x", "p", "lam_f", "lam_g"], ["grad_gamma_x", "hess_gamma_x_x"]),
        }
        for ours in OUR_OPTIONS:  # not FATROP's
            settings.pop(ours, None)
        return ca.nlpsol(name, "fatrop", problem, {
            "structure_detection": "manual", **self.dims, "cache": cache, "fatrop": settings,
            "print_time": False, "error_on_fail": False})
