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

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np


@dataclass
class Stage:
    """One kind of piece, repeated ``count`` times.

    Attributes
    ----------
    name
        Used to name the generated Functions.
    z, p
        SX symbols: the piece's variables and its parameters.
    g, c
        SX expressions: the piece's constraints (column) and its cost (scalar).
    index
        (nz, count) integers: global variable index of each local variable in each piece.
    params
        (np, count) values of ``p`` in each piece.
    lbg, ubg
        (ng, count) constraint bounds.
    """

    name: str
    z: ca.SX
    p: ca.SX
    g: ca.SX
    c: ca.SX
    index: np.ndarray
    params: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray

    def __post_init__(self) -> None:
        self.lam, self.sigma = ca.SX.sym("lam", self.g.numel()), ca.SX.sym("sigma")
        self.jac = ca.jacobian(self.g, self.z)
        self.hess = ca.triu(ca.hessian(self.sigma * self.c + ca.dot(self.lam, self.g), self.z)[0])

    @property
    def count(self) -> int:
        return self.index.shape[1]

    def functions(self) -> dict[str, ca.Function]:
        """eval, grad, jac and hess of one piece; jac and hess return their nonzeros as a column."""
        z, p, n = self.z, self.p, self.name
        return {
            "eval": ca.Function(f"{n}_eval", [z, p], [self.g, self.c], ["z", "p"], ["g", "c"]),
            "grad": ca.Function(f"{n}_grad", [z, p], [ca.gradient(self.c, z)], ["z", "p"], ["grad"]),
            "jac": ca.Function(f"{n}_jac", [z, p], [_nonzeros(self.jac)], ["z", "p"], ["jac"]),
            "hess": ca.Function(f"{n}_hess", [z, p, self.lam, self.sigma], [_nonzeros(self.hess)],
                                ["z", "p", "lam", "sigma"], ["hess"]),
        }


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

    def __init__(self, n_variables: int, stages: list[Stage], functions: dict[str, dict[str, ca.Function]] | None = None,
                 parallel: int = 1):
        self.nx = nx = n_variables
        self.stages = stages
        self.x = x = ca.MX.sym("x", nx)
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
            P = ca.DM(stage.params)
            g_k, c_k = fn["eval"].map(K, *mapping)(Z, P)
            f += ca.sum2(c_k)
            g_parts.append(ca.vec(g_k))
            lbg.append(stage.lbg.T.ravel())
            ubg.append(stage.ubg.T.ravel())
            # Gradient: every piece adds into its variables.
            grad_vals.append(ca.vec(fn["grad"].map(K, *mapping)(Z, P)))
            grad_idx.append(stage.index.T.ravel())
            # Jacobian: local rows are offset by the piece's position in g.
            jr, jc = (np.asarray(t, dtype=np.int64) for t in stage.jac.sparsity().get_triplet())
            pieces = np.arange(K)
            jac_rows.append((row + pieces[:, None] * ng + jr[None, :]).ravel())
            jac_cols.append(stage.index[jc, :].T.ravel())
            jac_vals.append(ca.vec(fn["jac"].map(K, *mapping)(Z, P)))
            # Hessian: local upper triangle to global upper triangle; shared entries add up.
            hr, hc = (np.asarray(t, dtype=np.int64) for t in stage.hess.sparsity().get_triplet())
            a, b = stage.index[hr, :].T.ravel(), stage.index[hc, :].T.ravel()
            hess_rows.append(np.minimum(a, b))
            hess_cols.append(np.maximum(a, b))
            LAM = ca.reshape(lam_g[row:row + ng * K], ng, K)
            hess_vals.append(ca.vec(fn["hess"].map(K, *mapping)(Z, P, LAM, ca.repmat(lam_f, 1, K))))
            row += ng * K
        self.ng = row
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        g = ca.vertcat(*g_parts)
        p = ca.MX.sym("p", 0)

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

        self.problem = {"x": x, "f": f, "g": g}
        self.options = {
            "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad"]),
            "jac_g": ca.Function("nlp_jac_g", [x, p], [g, jac], ["x", "p"], ["g", "jac"]),
            "hess_lag": ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess], ["x", "p", "lam_f", "lam_g"], ["hess"]),
        }


def cache_root() -> Path:
    """Where compiled stage derivatives are kept: $GETUP_CACHE or ~/.cache/getup."""
    if os.environ.get("GETUP_CACHE"):
        return Path(os.environ["GETUP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "getup"


def compile_functions(functions: dict[str, dict[str, ca.Function]], flags: tuple[str, ...] = ("-O1",),
                      log=None) -> dict[str, dict[str, ca.Function]]:
    """The same Functions, generated as C, compiled once into a shared library and loaded.

    The library is cached under :func:`cache_root` by a hash of the generated source and the
    compiler flags, so a task compiles the first time it is built and never again. ``eval`` stays
    an SX Function: it is cheap, and nlpsol differentiates it once to report multipliers.
    """
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("compiling the NLP derivatives needs a C compiler (cc or gcc, or $CC); "
                           "pass compiled=False to evaluate them in casadi's virtual machine instead")
    with tempfile.TemporaryDirectory(prefix="getup-codegen-") as tmp:
        cg = ca.CodeGenerator("stages.c", {"with_header": False})
        for group in functions.values():
            for kind, f in group.items():
                if kind != "eval":
                    cg.add(f)
        cg.generate(tmp + os.sep)
        source = Path(tmp, "stages.c").read_bytes()
        key = hashlib.sha256(source + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:16]
        target = cache_root() / "ocp" / key / "stages.so"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            if log:
                log(f"compiling NLP derivatives ({len(source) / 1e6:.1f} MB of C) into {target.parent}")
            t0 = time.perf_counter()
            partial = target.with_suffix(f".{os.getpid()}.tmp")
            done = subprocess.run([compiler, *flags, "-fPIC", "-shared", str(Path(tmp, "stages.c")), "-o", str(partial), "-lm"],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                raise RuntimeError(f"compiling the NLP derivatives failed:\n{done.stderr[-2000:]}")
            partial.replace(target)  # atomic: a concurrent run never loads a half-written library
            if log:
                log(f"compiled in {time.perf_counter() - t0:.1f} s")
    return {stage: {kind: f if kind == "eval" else ca.external(f.name(), str(target)) for kind, f in group.items()}
            for stage, group in functions.items()}
