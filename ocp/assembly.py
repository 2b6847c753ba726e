"""A block-structured NLP whose derivatives are assembled from per-stage derivatives.

A collocation NLP is a sum of identical pieces: each interval (or node) depends on a few
variables only. casadi's automatic Hessian of the whole NLP differentiates through every copy;
here each kind of piece (a *stage*) is differentiated once, symbolically, in SX, and its
Jacobian and Lagrangian Hessian are evaluated for all pieces by one mapped call. The global
gradient, constraint Jacobian and upper-triangular Hessian are then gathered from those local
nonzeros with constant index maps and one sparse matrix product for the entries that several
pieces share. Ipopt receives them through nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag``.

*Budgets* are global rows for the epsilon-constraint method: budget j is the whole cost again,
the sum over every piece of c(z, p_j, d), where p_j is p with the cost weights replaced by the
budget's own weights W_j (extra entries of the NLP's p). Its bounds are given per solve, so a
budget with infinite bounds only measures. The costs are linear in their weights (checked when
budgets are built), so sigma c(p) + sum_j lambda_j c(p_j) = c(p_H) with the weights
sigma w + sum_j lambda_j W_j: the Lagrangian Hessian with budgets is each stage's own Hessian
Function evaluated once with those weights (and sigma = 1), and a budget's Jacobian row is the
stages' gradient Function evaluated with p_j. Nothing new is differentiated or compiled.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Block:
    """A named block of NLP variables: ``shape`` is time-major, ``grid`` names its time grid."""

    name: str
    shape: tuple[int, ...]
    grid: str

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))


@dataclass(frozen=True)
class Layout:
    """The NLP's variable vector as named blocks, each stored whole and time-major, in order."""

    blocks: tuple[Block, ...]

    @property
    def sizes(self) -> dict[str, tuple[int, ...]]:
        return {b.name: b.shape for b in self.blocks}

    @property
    def n_variables(self) -> int:
        return sum(b.size for b in self.blocks)

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """Flat NLP vector from time-major blocks, each of its block's shape."""
        parts = []
        for b in self.blocks:
            value = np.asarray(values[b.name], dtype=float)
            if value.shape != b.shape:  # a transposed block would be scrambled silently
                raise ValueError(f"block {b.name!r} has shape {value.shape}, the layout {b.shape}")
            parts.append(value.reshape(-1))
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Time-major blocks from the flat NLP vector (``unpack(arange(n))`` gives the indices)."""
        out, start = {}, 0
        x = np.asarray(x).ravel()
        if x.size != self.n_variables:
            raise ValueError(f"a vector of {x.size} entries for a layout of {self.n_variables} variables")
        for b in self.blocks:
            out[b.name] = x[start:start + b.size].reshape(b.shape)
            start += b.size
        return out


class Functions(Mapping):
    """A stage's Functions by kind, each built when first read and kept: their names are known
    without building them, so that a compiled library (:func:`ocp.codegen.compile_functions`)
    can stand in for all but the cheap ``eval``."""

    def __init__(self, names: dict[str, str], builders: dict):
        self._names, self._builders, self._built = dict(names), builders, {}

    def names(self) -> dict[str, str]:
        """Each Function's name by kind."""
        return dict(self._names)

    def __getitem__(self, kind: str) -> ca.Function:
        if kind not in self._built:
            built = self._builders[kind]()  # KeyError for a kind it does not have
            if built.name() != self._names[kind]:  # a library is searched by the declared name
                raise RuntimeError(f"the {kind} Function is called {built.name()!r}, declared {self._names[kind]!r}")
            self._built[kind] = built
        return self._built[kind]

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


@dataclass
class Stage:
    """One kind of piece, repeated ``count`` times.

    Attributes
    ----------
    name
        Used to name the generated Functions.
    z, p, d
        SX symbols: the piece's variables, the NLP's parameters (shared by every piece) and the
        piece's own data (its time, say).
    g, c
        SX expressions: the piece's constraints (column) and its cost (scalar).
    index
        (nz, count) integers: global variable index of each local variable in each piece.
    data
        (nd, count) values of ``d`` in each piece.
    lbg, ubg
        (ng, count) constraint bounds.
    outputs
        Named SX expressions a Result reads (residuals, forces, cost terms), evaluated by
        :meth:`readout`.
    grid
        Name of the time grid the pieces live on (the transcription's).
    """

    name: str
    z: ca.SX
    p: ca.SX
    d: ca.SX
    g: ca.SX
    c: ca.SX
    index: np.ndarray
    data: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    outputs: dict
    grid: str = ""

    def __post_init__(self) -> None:
        self.lam, self.sigma = ca.SX.sym("lam", self.g.numel()), ca.SX.sym("sigma")

    # The derivatives are derived when first read: a warm compiled library stands in for them and
    # their Functions (:meth:`functions`), and deriving them was a third of a warm NLP build.
    @functools.cached_property
    def jac(self) -> ca.SX:
        """The constraints' Jacobian in z."""
        return ca.jacobian(self.g, self.z)

    @functools.cached_property
    def hess(self) -> ca.SX:
        """The upper triangle of the Lagrangian's Hessian in z (multipliers ``lam``, cost factor ``sigma``)."""
        return ca.triu(ca.hessian(self.sigma * self.c + ca.dot(self.lam, self.g), self.z)[0])

    @property
    def count(self) -> int:
        return self.index.shape[1]

    def functions(self) -> "Functions":
        """eval, grad, jac and hess of one piece (jac and hess return their nonzeros as a column)
        and ``patterns`` () -> (the Jacobian's and the Hessian's sparsity, as ones), each built
        when first read."""
        z, p, d, n = self.z, self.p, self.d, self.name
        zpd = ["z", "p", "d"]
        builders = {
            "eval": lambda: ca.Function(f"{n}_eval", [z, p, d], [self.g, self.c], zpd, ["g", "c"]),
            "grad": lambda: ca.Function(f"{n}_grad", [z, p, d], [ca.gradient(self.c, z)], zpd, ["grad"]),
            "jac": lambda: ca.Function(f"{n}_jac", [z, p, d], [_nonzeros(self.jac)], zpd, ["jac"]),
            "hess": lambda: ca.Function(f"{n}_hess", [z, p, d, self.lam, self.sigma], [_nonzeros(self.hess)],
                                        zpd + ["lam", "sigma"], ["hess"]),
            "patterns": lambda: ca.Function(f"{n}_patterns", [], [ca.DM(self.jac.sparsity(), 1),
                                                                  ca.DM(self.hess.sparsity(), 1)], [], ["jac", "hess"]),
        }
        return Functions({kind: f"{n}_{kind}" for kind in builders}, builders)

    def solving(self, functions) -> dict[str, ca.Function]:
        """The Functions of (z, p, d) that :class:`BlockNLP` maps, from :meth:`functions` (compiled
        or not): those themselves."""
        return functions

    def patterns(self, functions) -> tuple[ca.Sparsity, ca.Sparsity]:
        """The sparsity of the Jacobian's and the Hessian's nonzeros that :meth:`solving`'s
        ``jac`` and ``hess`` return, from ``functions`` (its output): their ``patterns``."""
        return functions["patterns"].sparsity_out(0), functions["patterns"].sparsity_out(1)

    def fingerprint(self) -> list[str] | None:
        """How :meth:`functions` derives grad, jac and hess from eval, for a compiled library's key
        (:func:`ocp.codegen.compile_functions` hashes it with the serialized eval instead of every
        derivative, the largest part of a warm build): this class's name and this module's source.
        None for a stage that derives its Functions another way (a subclass such as the implicit
        stage, whose code this module's source does not vouch for): they are serialized."""
        own = type(self)
        if any(getattr(own, a) is not getattr(Stage, a) for a in ("functions", "__post_init__", "jac", "hess")):
            return None
        return [own.__name__, _derivation()]

    def readout(self, names=None) -> ca.Function:
        """All pieces at once: (Z (nz x count), p, D) -> each output (all, or ``names``), one
        column per piece."""
        names = list(self.outputs) if names is None else list(names)
        one = ca.Function(f"{self.name}_readout", [self.z, self.p, self.d], [ca.vec(self.outputs[k]) for k in names],
                          ["z", "p", "d"], names)
        return one.map(self.count)


#: A residual above this after Newton's method (the stage equations' units) is no solution.
UNSOLVED = 1e-6


def threads() -> int:
    """The cores this process may run on: the threads of an implicit stage's calls by default."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@dataclass
class ImplicitStage(Stage):
    """A stage whose constraints and cost also read hidden unknowns ``k``, fixed by ``r(k, z, p, d) = 0``
    and solved by Newton's method inside each of its Functions (the stages of an implicit
    integrator): the NLP sees only ``z``.

    ``g``, ``c`` and ``outputs`` are SX expressions in ``k`` as well as ``z, p, d``. Their
    derivatives in ``z`` come from the implicit function theorem at the Newton solution: with
    dk/dz = -r_k^-1 r_z and S = [dk/dz; I],

    - the Jacobian g_z + g_k dk/dz and the gradient c_z + (dk/dz)^T c_k;
    - the Hessian S^T (d^2/dw^2 of sigma c + lam^T g + mu^T r) S, w = (k, z), with the adjoint
      mu = -r_k^-T (sigma c + lam^T g)_k: the exact second derivative of the reduced Lagrangian.

    The partial derivatives are SX Functions (what is compiled, :meth:`functions`); the linear
    algebra that combines them is done numerically by :meth:`solving`, which wraps them, compiled
    or not, into the Functions :class:`BlockNLP` maps: the unknowns k of (z, p, d) by casadi's
    ``newton`` rootfinder (with its line search) started at ``guess``, and the derivatives at k.
    BlockNLP solves for k once per point of Ipopt's and reads it in every Function there.

    Attributes
    ----------
    k, r
        SX symbols of the hidden unknowns and their residual (same size; r_k must be regular).
    guess
        SX expression in ``z, p, d``: where Newton's method starts.
    newton
        Options of the rootfinder.
    """

    k: ca.SX = None
    r: ca.SX = None
    guess: ca.SX = None
    newton: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        k, z = self.k, self.z
        self.lam, self.sigma = ca.SX.sym("lam", self.g.numel()), ca.SX.sym("sigma")
        self.mu = ca.SX.sym("mu", k.numel())
        self.partials = {name: ca.jacobian(expr, x) for name, expr, x in (
            ("r_k", self.r, k), ("r_z", self.r, z), ("g_k", self.g, k), ("g_z", self.g, z))}
        self.partials.update(c_k=ca.gradient(self.c, k), c_z=ca.gradient(self.c, z))
        w = ca.vertcat(k, z)
        self.second = ca.hessian(self.sigma * self.c + ca.dot(self.lam, self.g) + ca.dot(self.mu, self.r), w)[0]
        # The reduced derivatives' sparsity: the same products on symbols of the partials' patterns.
        sym = {name: ca.SX.sym(name, e.sparsity()) for name, e in self.partials.items()}
        dk = -ca.solve(sym["r_k"], sym["r_z"])
        self.jac = sym["g_z"] + ca.mtimes(sym["g_k"], dk)
        S = ca.vertcat(dk, ca.SX.eye(z.numel()))
        self.hess = ca.triu(ca.mtimes([S.T, ca.SX.sym("H", self.second.sparsity()), S]))

    def functions(self) -> dict[str, ca.Function]:
        """eval at a given k (inputs k, z, p, d), the partial derivatives ``first`` (r, g and c in k
        and z) and ``second`` (the Hessian in w with lam, sigma and mu), the residual (k, [z; p; d])
        -> r with its Jacobian (casadi's name ``jac_<residual>``, which a compiled residual looks
        up) and the guess (z, p, d) -> k0."""
        k, z, p, d, n = self.k, self.z, self.p, self.d, self.name
        residual = ca.Function(f"{n}_residual", [k, ca.vertcat(z, p, d)], [self.r], ["k", "zpd"], ["r"])
        at_k = ["k", "z", "p", "d"]
        return {
            "eval": ca.Function(f"{n}_eval_at_k", [k, z, p, d], [self.g, self.c], at_k, ["g", "c"]),
            "first": ca.Function(f"{n}_first", [k, z, p, d], list(self.partials.values()), at_k, list(self.partials)),
            "second": ca.Function(f"{n}_second", [k, z, p, d, self.lam, self.sigma, self.mu], [self.second],
                                  at_k + ["lam", "sigma", "mu"], ["hess_w"]),
            "residual": residual,
            "residual_jacobian": residual.jacobian(),
            "guess": ca.Function(f"{n}_guess", [z, p, d], [self.guess], ["z", "p", "d"], ["k0"]),
        }

    def solving(self, functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
        """From :meth:`functions` (compiled or not): ``unknowns``, (z, p, d) -> k by Newton's method,
        and eval, grad, jac and hess of (k, z, p, d, ...) at that k. :class:`BlockNLP` solves for k
        once per point and hands it to the others (each solve is most of their cost)."""
        z, p, d, k_solved = self._solution(functions)
        k = ca.MX.sym("k", self.k.sparsity())
        lam, sigma = ca.MX.sym("lam", self.lam.sparsity()), ca.MX.sym("sigma")
        first = dict(zip(functions["first"].name_out(), functions["first"].call([k, z, p, d])))
        r_k = ca.densify(first["r_k"])
        dk = -ca.solve(r_k, ca.densify(first["r_z"]))
        jac = first["g_z"] + ca.mtimes(first["g_k"], dk)
        grad = first["c_z"] + ca.mtimes(dk.T, first["c_k"])
        mu = -ca.solve(r_k.T, sigma * first["c_k"] + ca.mtimes(first["g_k"].T, lam))
        S = ca.vertcat(dk, ca.MX.eye(self.z.numel()))
        hess = ca.mtimes([S.T, functions["second"](k, z, p, d, lam, sigma, mu), S])
        g, c = functions["eval"](k, z, p, d)
        name, kzpd = self.name, ["k", "z", "p", "d"]
        return {
            "unknowns": ca.Function(f"{name}_unknowns", [z, p, d], [k_solved], ["z", "p", "d"], ["k"]),
            "eval": ca.Function(f"{name}_eval", [k, z, p, d], [g, c], kzpd, ["g", "c"]),
            "grad": ca.Function(f"{name}_grad", [k, z, p, d], [grad], kzpd, ["grad"]),
            "jac": ca.Function(f"{name}_jac", [k, z, p, d], [_entries(jac, self.jac.sparsity())], kzpd, ["jac"]),
            "hess": ca.Function(f"{name}_hess", [k, z, p, d, lam, sigma], [_entries(hess, self.hess.sparsity())],
                                kzpd + ["lam", "sigma"], ["hess"]),
        }

    def patterns(self, functions) -> tuple[ca.Sparsity, ca.Sparsity]:
        return self.jac.sparsity(), self.hess.sparsity()

    def readout(self, names=None) -> ca.Function:
        names = list(self.outputs) if names is None else list(names)
        z, p, d, n = self.z, self.p, self.d, self.name
        outputs = ca.Function(f"{n}_readout_at_k", [self.k, z, p, d], [ca.vec(self.outputs[k]) for k in names])
        Z, P, D, k = self._solution(self.functions())
        return ca.Function(f"{n}_readout", [Z, P, D], outputs.call([k, Z, P, D]), ["z", "p", "d"], names).map(self.count)

    def _solution(self, functions: dict[str, ca.Function]) -> tuple[ca.MX, ...]:
        """MX symbols z, p, d and Newton's solution k of r(k, z, p, d) = 0 from the guess, NaN where
        Newton's method found none: Ipopt then cuts its step back, as after any evaluation error
        (casadi's own error on failure would print every input of every enclosing Function)."""
        z, p, d = (ca.MX.sym(label, s.sparsity()) for label, s in (("z", self.z), ("p", self.p), ("d", self.d)))
        zpd = ca.vertcat(z, p, d)
        newton = ca.rootfinder(f"{self.name}_newton", "newton", functions["residual"],
                               {**self.newton, "error_on_fail": False})
        k = newton(functions["guess"](z, p, d), zpd)
        solved = ca.norm_inf(functions["residual"](k, zpd)) <= UNSOLVED  # False for NaN too
        # Not short-circuited: casadi's short-circuit branches would run Newton's method again.
        return z, p, d, ca.if_else(solved, k, ca.DM.nan(k.sparsity()), False)


class _Remembered(ca.Callback):
    """``function`` of (Z, P, D), remembering its last inputs and outputs: Ipopt evaluates f, g,
    their derivatives and the Hessian at one point in turn, each reading an implicit stage's
    unknowns, which are then solved for once instead of five times. Its result is the function's
    own: the same Newton iterations from the same guess."""

    def __init__(self, name: str, function: ca.Function):
        ca.Callback.__init__(self)
        self.function, self.last = function, None
        self.construct(name, {})

    def get_n_in(self):
        return self.function.n_in()

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return self.function.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.function.sparsity_out(0)

    def eval(self, arg):
        key = b"".join(np.asarray(a).tobytes() for a in arg)
        if self.last is None or self.last[0] != key:
            self.last = (key, self.function(*arg))
        return [self.last[1]]

    # Its derivatives are the function's own (nlpsol builds some when it is constructed).
    def has_forward(self, nfwd):
        return True

    def get_forward(self, nfwd, name, inames, onames, opts):
        return _renamed(self.function.forward(nfwd), name, inames, onames, opts)

    def has_reverse(self, nadj):
        return True

    def get_reverse(self, nadj, name, inames, onames, opts):
        return _renamed(self.function.reverse(nadj), name, inames, onames, opts)


def _renamed(function: ca.Function, name, inames, onames, opts) -> ca.Function:
    args = function.mx_in()
    return ca.Function(name, args, function.call(args), inames, onames, opts)


def _entries(matrix: ca.MX, sparsity: ca.Sparsity) -> ca.MX:
    """The entries of ``matrix`` at the nonzeros of ``sparsity``, in its (column-major) order, as a column."""
    rows, cols = sparsity.get_triplet()
    return ca.vec(ca.densify(matrix))[[int(r + c * sparsity.size1()) for r, c in zip(rows, cols)]]


def _check_linear(stage: Stage, weights: np.ndarray) -> None:
    """Budgets rely on a stage's cost being linear in the weights and its constraints free of them."""
    w = ca.vertcat(*[stage.p[int(k)] for k in weights])
    quadratic = ca.jacobian(ca.gradient(stage.c, w), w)
    at_zero = ca.substitute(stage.c, w, ca.DM.zeros(w.numel()))
    hidden = getattr(stage, "r", None)  # an implicit stage's residual fixes k whatever the weights
    if quadratic.nnz() or not at_zero.is_zero() or ca.depends_on(stage.g, w) or (
            hidden is not None and ca.depends_on(hidden, w)):
        raise ValueError(f"stage {stage.name!r}: budgets need costs linear in their weights and constraints "
                         "without them")


@functools.lru_cache(maxsize=None)
def _derivation() -> str:
    """This module's source: how a Stage's derivatives are made from its expressions."""
    return Path(__file__).read_text()


def _nonzeros(expr: ca.SX) -> ca.SX:
    return ca.vertcat(*expr.nonzeros()) if expr.nnz() else ca.SX(0, 1)


def _csc(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """Sparsity of the unique (row, col) pairs and, for each pair given, its nonzero index."""
    keys = cols.astype(np.int64) * nrow + rows
    unique, where = np.unique(keys, return_inverse=True)  # sorted by column, then row: CCS order
    # Given in compressed columns directly (triplets would be sorted again: twice the time).
    colind = np.searchsorted(unique // nrow, np.arange(ncol + 1))
    return ca.Sparsity(nrow, ncol, colind.tolist(), (unique % nrow).tolist()), where


def _summing(nnz: int, where: np.ndarray) -> ca.DM:
    """The (nnz, len(where)) matrix that adds entry i of a list into nonzero where[i]: one per column."""
    return ca.DM(ca.Sparsity(nnz, where.size, list(range(where.size + 1)), where.tolist()), 1.0)


class BlockNLP:
    """Gathers stages into an NLP for nlpsol, with its derivative Functions.

    Parameters
    ----------
    n_variables, n_parameters
        Sizes of x and of the problem's own parameter vector.
    stages, functions
        The pieces and their (possibly compiled) eval, grad, jac and hess Functions.
    parallel
        Threads of the mapped calls: an integer for every stage (1: serial), or None (default)
        for :func:`threads` on the implicit stages and serial calls of the others. An implicit
        stage's piece (a Newton solve and its second derivatives) repays a thread's start; the
        collocation schemes' far cheaper pieces do not: threads slow the
        midpoint rule (``benchmarks/shooting.py`` measures both).
    budget_rows
        Number of budget rows (see the module), appended after the stages' constraints. The NLP's
        parameter vector is then [p, W_1, ..., W_budget_rows], each W_j ``len(weights)`` long.
    weights
        Indices in p of the cost weights a budget replaces (needed with ``budget_rows``).
    row_order
        The stages' rows in the order the NLP has them: entry i is the row (counted stage after
        stage, each stage's pieces one after another) that is the NLP's row i. None: that order
        itself. A stage-wise solver needs each stage's rows beside its interval's
        (:mod:`ocp.fatrop`).
    """

    def __init__(self, n_variables: int, n_parameters: int, stages: list[Stage],
                 functions: dict[str, dict[str, ca.Function]] | None = None, parallel: int | None = None,
                 budget_rows: int = 0, weights=(), row_order=None):
        self.nx = nx = n_variables
        self.stages = stages
        self.x = x = ca.MX.sym("x", nx)
        weights = np.asarray(weights, dtype=np.int64).ravel()
        if budget_rows and not weights.size:
            raise ValueError("budgets need the indices of the cost weights in p")
        self.budget_rows, self.weights, self.n_stage_parameters = int(budget_rows), weights, int(n_parameters)
        self.n_parameters = n_parameters + self.budget_rows * weights.size
        p_all = ca.MX.sym("p", self.n_parameters)
        p = p_all[:n_parameters]
        self.functions = {s.name: s.solving((functions or {}).get(s.name) or s.functions()) for s in stages}
        self._remembered = []
        self.threads = {}  # stage name -> threads of its mapped calls
        #: Whether a stage solves for hidden unknowns, whose values are NaN where Newton's method
        #: finds none (by design: the solver cuts its step back).
        self.implicit = any("unknowns" in fn for fn in self.functions.values())
        lam_f = ca.MX.sym("lam_f")
        n_rows = int(sum(s.g.numel() * s.count for s in stages))
        order = np.arange(n_rows) if row_order is None else np.asarray(row_order, dtype=np.int64)
        if sorted(order.tolist()) != list(range(n_rows)):
            raise ValueError(f"row_order must be a permutation of the stages' {n_rows} rows")
        if row_order is not None and budget_rows:
            raise ValueError("budget rows cannot be reordered with the stages' rows")
        place = np.empty(n_rows, dtype=np.int64)
        place[order] = np.arange(n_rows)  # the NLP's row of each stage row
        self.row_order = order
        lam_g = ca.MX.sym("lam_g", n_rows + self.budget_rows)
        lam_stage = lam_g[place.tolist()] if row_order is not None else lam_g  # in the stages' order
        if self.budget_rows:
            for stage in stages:
                _check_linear(stage, weights)
            keep = np.ones(n_parameters)
            keep[weights] = 0.0
            E = _summing(n_parameters, weights)

            def with_weights(w):  # p with its cost weights replaced by w
                return p * ca.DM(keep) + ca.mtimes(E, w)

            W = [p_all[n_parameters + j * weights.size:n_parameters + (j + 1) * weights.size]
                 for j in range(self.budget_rows)]
            lam_b = lam_g[n_rows:]
            # sigma c(p) + sum_j lambda_j c(p_j) is c at these weights (c is linear in them).
            p_hess, sigma = with_weights(lam_f * p[weights.tolist()] + sum(lam_b[j] * W[j] for j in range(self.budget_rows))), 1
        else:
            p_hess, sigma = p, lam_f
        f = 0
        g_parts, lbg, ubg = [], [], []
        grad_vals, grad_idx = [], []
        jac_vals, jac_rows, jac_cols = [], [], []
        hess_vals, hess_rows, hess_cols = [], [], []
        budget_c = [0] * self.budget_rows
        budget_grad = [[] for _ in range(self.budget_rows)]
        row = 0
        for stage in stages:
            fn = self.functions[stage.name]
            K, ng = stage.count, stage.g.numel()
            n_threads = parallel if parallel is not None else threads() if "unknowns" in fn else 1
            self.threads[stage.name] = n_threads
            mapping = ("thread", min(n_threads, K)) if n_threads > 1 else ("serial",)
            Z = x[stage.index.T.ravel().tolist()]
            Z = ca.reshape(Z, stage.index.shape[0], K)
            P, D = ca.repmat(p, 1, K), ca.DM(stage.data)
            # An implicit stage's hidden unknowns: solved once per point, read by every Function below.
            hidden = (_Remembered(f"{stage.name}_unknowns", fn["unknowns"].map(K, *mapping)) if "unknowns" in fn
                      else None)
            self._remembered.append(hidden)  # a Callback must outlive the Functions that call it
            lead = [hidden(Z, P, D)] if hidden else []
            g_k, c_k = fn["eval"].map(K, *mapping)(*lead, Z, P, D)
            f += ca.sum2(c_k)
            g_parts.append(ca.vec(g_k))
            lbg.append(stage.lbg.T.ravel())
            ubg.append(stage.ubg.T.ravel())
            # Gradient: every piece adds into its variables.
            grad_vals.append(ca.vec(fn["grad"].map(K, *mapping)(*lead, Z, P, D)))
            grad_idx.append(stage.index.T.ravel())
            for j in range(self.budget_rows):
                Pj = ca.repmat(with_weights(W[j]), 1, K)
                lead_j = [hidden(Z, Pj, D)] if hidden else []
                budget_c[j] += ca.sum2(fn["eval"].map(K, *mapping)(*lead_j, Z, Pj, D)[1])
                budget_grad[j].append(ca.vec(fn["grad"].map(K, *mapping)(*lead_j, Z, Pj, D)))
            # Jacobian: local rows are offset by the piece's position in g.
            jac_pattern, hess_pattern = stage.patterns(fn)
            jr, jc = (np.asarray(t, dtype=np.int64) for t in jac_pattern.get_triplet())
            pieces = np.arange(K)
            jac_rows.append(place[(row + pieces[:, None] * ng + jr[None, :]).ravel()])
            jac_cols.append(stage.index[jc, :].T.ravel())
            jac_vals.append(ca.vec(fn["jac"].map(K, *mapping)(*lead, Z, P, D)))
            # Hessian: local upper triangle to global upper triangle; shared entries add up.
            hr, hc = (np.asarray(t, dtype=np.int64) for t in hess_pattern.get_triplet())
            a, b = stage.index[hr, :].T.ravel(), stage.index[hc, :].T.ravel()
            hess_rows.append(np.minimum(a, b))
            hess_cols.append(np.maximum(a, b))
            LAM = ca.reshape(lam_stage[row:row + ng * K], ng, K)
            hess_vals.append(ca.vec(fn["hess"].map(K, *mapping)(*lead, Z, ca.repmat(p_hess, 1, K), D, LAM,
                                                                 ca.repmat(sigma, 1, K))))
            row += ng * K
        self.n_stage_rows = row
        self.ng = row + self.budget_rows
        # Budgets are unbounded here: their bounds come with each solve (see :meth:`bounds`).
        self.lbg = np.concatenate([np.concatenate(lbg)[order], np.full(self.budget_rows, -np.inf)])
        self.ubg = np.concatenate([np.concatenate(ubg)[order], np.full(self.budget_rows, np.inf)])
        g_stages = ca.vertcat(*g_parts)
        g = ca.vertcat(g_stages[order.tolist()] if row_order is not None else g_stages, *budget_c)

        gi = np.concatenate(grad_idx)
        S = _summing(nx, gi)
        grad = ca.mtimes(S, ca.vertcat(*grad_vals))

        jsp, jwhere = _csc(row, nx, np.concatenate(jac_rows), np.concatenate(jac_cols))
        if jsp.nnz() != jwhere.size:  # a pair given twice
            raise RuntimeError("internal error: two pieces claim the same constraint row")
        order = np.empty(jwhere.size, dtype=np.int64)
        order[jwhere] = np.arange(jwhere.size)
        jac = ca.MX(jsp, ca.vertcat(*jac_vals)[order.tolist()])
        if self.budget_rows:  # each budget's row: every piece's gradient at the budget's weights, summed
            jac = ca.vertcat(jac, *[ca.mtimes(S, ca.vertcat(*parts)).T for parts in budget_grad])

        hsp, hwhere = _csc(nx, nx, np.concatenate(hess_rows), np.concatenate(hess_cols))
        Sh = _summing(hsp.nnz(), hwhere)
        hess = ca.MX(hsp, ca.mtimes(Sh, ca.vertcat(*hess_vals)))

        self.problem = {"x": x, "p": p_all, "f": f, "g": g}
        self.options = {
            "grad_f": ca.Function("nlp_grad_f", [x, p_all], [f, grad], ["x", "p"], ["f", "grad"]),
            "jac_g": ca.Function("nlp_jac_g", [x, p_all], [g, jac], ["x", "p"], ["g", "jac"]),
            "hess_lag": ca.Function("nlp_hess_l", [x, p_all, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"],
                                    ["hess"]),
        }

    def bounds(self, limits=()) -> tuple[np.ndarray, np.ndarray]:
        """lbg and ubg with the budgets' upper bounds ``limits`` (one per budget; inf only measures)."""
        limits = np.asarray(limits, dtype=float).ravel()
        if limits.size != self.budget_rows:
            raise ValueError(f"this NLP has {self.budget_rows} budget(s), got {limits.size} limit(s)")
        if np.any(np.isnan(limits)):
            raise ValueError(f"budget limits must be numbers or inf, got {limits}")
        ubg = self.ubg.copy()
        ubg[self.n_stage_rows:] = limits
        return self.lbg, ubg
