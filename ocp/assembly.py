"""A block-structured NLP whose derivatives are assembled from per-stage derivatives.

A collocation NLP is a sum of identical pieces: each interval (or node) depends on a few
variables only. casadi's automatic Hessian of the whole NLP differentiates through every copy;
here each kind of piece (a *stage*) is differentiated once, symbolically, in SX, and its
Jacobian and Lagrangian Hessian are evaluated for all pieces by one mapped call. The global
gradient, constraint Jacobian and upper-triangular Hessian are then gathered from those local
nonzeros with constant index maps and one sparse matrix product for the entries that several
pieces share. Ipopt receives them through nlpsol's ``grad_f``, ``jac_g`` and ``hess_lag``.
"""

from __future__ import annotations

from dataclasses import dataclass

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
        """Flat NLP vector from time-major blocks."""
        return np.concatenate([np.asarray(values[b.name], dtype=float).reshape(-1) for b in self.blocks])

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Time-major blocks from the flat NLP vector (``unpack(arange(n))`` gives the indices)."""
        out, start = {}, 0
        x = np.asarray(x).ravel()
        for b in self.blocks:
            out[b.name] = x[start:start + b.size].reshape(b.shape)
            start += b.size
        return out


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
        self.jac = ca.jacobian(self.g, self.z)
        self.hess = ca.triu(ca.hessian(self.sigma * self.c + ca.dot(self.lam, self.g), self.z)[0])

    @property
    def count(self) -> int:
        return self.index.shape[1]

    def functions(self) -> dict[str, ca.Function]:
        """eval, grad, jac and hess of one piece; jac and hess return their nonzeros as a column."""
        z, p, d, n = self.z, self.p, self.d, self.name
        return {
            "eval": ca.Function(f"{n}_eval", [z, p, d], [self.g, self.c], ["z", "p", "d"], ["g", "c"]),
            "grad": ca.Function(f"{n}_grad", [z, p, d], [ca.gradient(self.c, z)], ["z", "p", "d"], ["grad"]),
            "jac": ca.Function(f"{n}_jac", [z, p, d], [_nonzeros(self.jac)], ["z", "p", "d"], ["jac"]),
            "hess": ca.Function(f"{n}_hess", [z, p, d, self.lam, self.sigma], [_nonzeros(self.hess)],
                                ["z", "p", "d", "lam", "sigma"], ["hess"]),
        }

    def readout(self, names=None) -> ca.Function:
        """All pieces at once: (Z (nz x count), p, D) -> each output (all, or ``names``), one
        column per piece."""
        names = list(self.outputs) if names is None else list(names)
        one = ca.Function(f"{self.name}_readout", [self.z, self.p, self.d], [ca.vec(self.outputs[k]) for k in names],
                          ["z", "p", "d"], names)
        return one.map(self.count)

def _nonzeros(expr: ca.SX) -> ca.SX:
    return ca.vertcat(*expr.nonzeros()) if expr.nnz() else ca.SX(0, 1)


def _csc(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """Sparsity of the unique (row, col) pairs and, for each pair given, its nonzero index."""
    keys = cols.astype(np.int64) * nrow + rows
    unique, where = np.unique(keys, return_inverse=True)  # sorted by column, then row: CCS order
    sp = ca.Sparsity.triplet(nrow, ncol, (unique % nrow).tolist(), (unique // nrow).tolist())
    return sp, where


class BlockNLP:
    """Gathers stages into an NLP for nlpsol, with its derivative Functions."""

    def __init__(self, n_variables: int, n_parameters: int, stages: list[Stage],
                 functions: dict[str, dict[str, ca.Function]] | None = None, parallel: int = 1):
        self.nx = nx = n_variables
        self.stages = stages
        self.x = x = ca.MX.sym("x", nx)
        p = ca.MX.sym("p", n_parameters)
        self.functions = functions or {s.name: s.functions() for s in stages}
        mapping = ("thread", parallel) if parallel > 1 else ("serial",)
        lam_f = ca.MX.sym("lam_f")
        f = 0
        g_parts, lbg, ubg = [], [], []
        grad_vals, grad_idx = [], []
        jac_vals, jac_rows, jac_cols = [], [], []
        hess_vals, hess_rows, hess_cols = [], [], []
        row = 0
        lam_g = ca.MX.sym("lam_g", int(sum(s.g.numel() * s.count for s in stages)))
        for stage in stages:
            fn = self.functions[stage.name]
            K, ng = stage.count, stage.g.numel()
            Z = x[stage.index.T.ravel().tolist()]
            Z = ca.reshape(Z, stage.index.shape[0], K)
            P, D = ca.repmat(p, 1, K), ca.DM(stage.data)
            g_k, c_k = fn["eval"].map(K, *mapping)(Z, P, D)
            f += ca.sum2(c_k)
            g_parts.append(ca.vec(g_k))
            lbg.append(stage.lbg.T.ravel())
            ubg.append(stage.ubg.T.ravel())
            # Gradient: every piece adds into its variables.
            grad_vals.append(ca.vec(fn["grad"].map(K, *mapping)(Z, P, D)))
            grad_idx.append(stage.index.T.ravel())
            # Jacobian: local rows are offset by the piece's position in g.
            jr, jc = (np.asarray(t, dtype=np.int64) for t in stage.jac.sparsity().get_triplet())
            pieces = np.arange(K)
            jac_rows.append((row + pieces[:, None] * ng + jr[None, :]).ravel())
            jac_cols.append(stage.index[jc, :].T.ravel())
            jac_vals.append(ca.vec(fn["jac"].map(K, *mapping)(Z, P, D)))
            # Hessian: local upper triangle to global upper triangle; shared entries add up.
            hr, hc = (np.asarray(t, dtype=np.int64) for t in stage.hess.sparsity().get_triplet())
            a, b = stage.index[hr, :].T.ravel(), stage.index[hc, :].T.ravel()
            hess_rows.append(np.minimum(a, b))
            hess_cols.append(np.maximum(a, b))
            LAM = ca.reshape(lam_g[row:row + ng * K], ng, K)
            hess_vals.append(ca.vec(fn["hess"].map(K, *mapping)(Z, P, D, LAM, ca.repmat(lam_f, 1, K))))
            row += ng * K
        self.ng = row
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        g = ca.vertcat(*g_parts)

        gi = np.concatenate(grad_idx)
        S = ca.DM(ca.Sparsity.triplet(nx, gi.size, gi.tolist(), list(range(gi.size))), 1.0)
        grad = ca.mtimes(S, ca.vertcat(*grad_vals))

        jsp, jwhere = _csc(row, nx, np.concatenate(jac_rows), np.concatenate(jac_cols))
        if len(np.unique(jwhere)) != jwhere.size:
            raise RuntimeError("internal error: two pieces claim the same constraint row")
        order = np.empty(jwhere.size, dtype=np.int64)
        order[jwhere] = np.arange(jwhere.size)
        jac = ca.MX(jsp, ca.vertcat(*jac_vals)[order.tolist()])

        hsp, hwhere = _csc(nx, nx, np.concatenate(hess_rows), np.concatenate(hess_cols))
        Sh = ca.DM(ca.Sparsity.triplet(hsp.nnz(), hwhere.size, hwhere.tolist(), list(range(hwhere.size))), 1.0)
        hess = ca.MX(hsp, ca.mtimes(Sh, ca.vertcat(*hess_vals)))

        self.problem = {"x": x, "p": p, "f": f, "g": g}
        self.options = {
            "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad"]),
            "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac"]),
            "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"]),
        }
