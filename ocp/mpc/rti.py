"""The real-time iteration: one SQP step of a built NLP per control period.

:class:`RealTimeIteration` evaluates the NLP's compiled gradient, constraint Jacobian and (exact
or cost) Hessian at a point and solves one QP in the step, with ``ca.conic`` or, on the cost
Hessian, HPIPM on the stage-wise QP of :mod:`ocp.mpc.stagewise`. The re-planner
(:mod:`ocp.mpc.replan`) calls it every period after the first.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ocp.assembly import _csc, _summing
from ocp.mpc.stagewise import StageQP

#: The RTI's QP solver by Hessian, and each solver's settings (re-plans at N = 200, horizon 40:
#: 770 variables, 760 rows; BENCHMARKS.md, "Closed loop"). On the cost Hessian HPIPM, on the
#: stage-wise QP (ocp.mpc.stagewise), takes a few iterations of a Riccati recursion, linear in the
#: horizon; OSQP on the whole QP is slower and has a long tail (over-relaxation 1.8 and the
#: tolerance 3e-3 roughly halve its time). On the exact Hessian ProxQP is the only one of the
#: wheel's solvers that both converges and lands near Ipopt's re-solve (qrqp cycles; HiGHS,
#: OSQP and HPIPM need a convex Hessian: the exact one is indefinite, only its reduced Hessian
#: is positive).
QPSOL = {"exact": "proxqp", "cost": "hpipm"}
QPSOL_OPTIONS = {"proxqp": {"proxqp": {"eps_abs": 1e-6, "max_iter": 10000}},
                 "osqp": {"osqp": {"eps_abs": 3e-3, "eps_rel": 3e-3, "alpha": 1.8, "max_iter": 20000, "verbose": False,
                                   "polish": False}}}
HESSIANS = ("cost", "exact")
#: The cost Hessian's damping on the states and torques (one number against a cost whose
#: curvature reaches 3e3; the torques' own curvature is their weight): benchmarks/mpc.py
#: --dampings compares values.
DAMPING = 0.1


def rti_qpsol(qpsol: str | None, hessian: str, damping: float) -> str:
    """The RTI's QP solver for these settings; errors that start with the setting they name."""
    if hessian not in HESSIANS:
        raise ValueError(f"hessian must be one of {', '.join(HESSIANS)}, got {hessian!r}")
    if hessian == "cost" and not (isinstance(damping, (int, float)) and math.isfinite(damping) and damping > 0):
        raise ValueError(f"damping must be a positive number, got {damping}")
    qpsol = qpsol or QPSOL[hessian]
    if not ca.has_conic(qpsol):
        raise ValueError(f"qpsol {qpsol!r} is not a QP solver of this casadi")
    if qpsol == "hpipm" and hessian != "cost":
        raise ValueError("qpsol hpipm takes the cost Hessian only (its Riccati recursion needs positive pieces)")
    return qpsol


class CostCurvature:
    """The RTI's "cost" Hessian: each piece's cost Hessian (a stage's, in its own few variables)
    projected onto the positive semi-definite matrices, summed into the NLP's, plus ``damping``
    on the diagonal of the states and torques.

    Projected piece by piece because the cost's Hessian is indefinite (the hand height's W y^2
    curves with y's own curvature) and a convex QP solver needs it positive; a sum of positive
    pieces is. A stage whose cost Hessian does not depend on its variables (the torques' and
    accelerations' squares) is projected once per value of the parameters it reads, and kept,
    because moving arrays between casadi and numpy costs more than the projection.
    """

    def __init__(self, nlp, damping: float):
        block = nlp.block
        n, self.n_stage_parameters = block.nx, block.n_stage_parameters
        index = nlp.layout.unpack(np.arange(n))
        damped = np.concatenate([index[k].ravel() for k in ("q", "v", "u")])
        self.mask = np.zeros(n)  # 1 where the damping acts
        self.mask[damped] = 1.0
        self.damping = damping
        self.damped = ca.diag(ca.DM(self.diagonal()))  # every H starts from it (a fallback's damping aside)
        self.stages, total = [], ca.Sparsity.diag(n)
        for stage in nlp.stages:
            if not ca.depends_on(stage.c, stage.z):
                continue
            hessian = ca.hessian(stage.c, stage.z)[0]
            nz = stage.z.numel()
            rows = np.repeat(stage.index.T[:, :, None], nz, axis=2).ravel()  # entry (k, i, j) of the pieces
            cols = np.repeat(stage.index.T[:, None, :], nz, axis=1).ravel()
            # pieces overlap where they share variables (an interval's two nodes): summed as BlockNLP sums
            pattern, where = _csc(n, n, rows, cols)
            gather = _summing(pattern.nnz(), where)
            constant = not ca.depends_on(hessian, stage.z)
            reads = np.nonzero(np.array(ca.which_depends(ca.vec(hessian), stage.p, 1, False), dtype=bool))[0]
            self.stages.append({
                "stage": stage, "nz": nz, "pattern": pattern, "gather": gather, "constant": constant, "reads": reads,
                "hessian": ca.Function(f"{stage.name}_cost_hessian", [stage.z, stage.p, stage.d], [hessian])
                .map(stage.count), "cache": {}})
            total = total + pattern
        self.sparsity = total

    def diagonal(self, damping: float | None = None) -> np.ndarray:
        """The damping's diagonal (``damping``, or the default one, on the states and torques)."""
        return self.mask * (self.damping if damping is None else damping)

    def blocks(self, x, p) -> dict[str, np.ndarray]:
        """Each stage's projected pieces, (count, nz, nz) in the order of its ``z``, by stage name."""
        p = np.asarray(p, dtype=float)[:self.n_stage_parameters]
        return {entry["stage"].name: self._projected(entry, x, p)[0] for entry in self.stages}

    def _projected(self, entry, x, p) -> tuple[np.ndarray, ca.DM]:
        """The stage's projected pieces, as blocks and summed into its pattern (cached when constant)."""
        key = p[entry["reads"]].tobytes() if entry["constant"] else None
        if key is not None and key in entry["cache"]:
            return entry["cache"][key]
        stage, nz = entry["stage"], entry["nz"]
        count = stage.count
        blocks = np.array(entry["hessian"](x[stage.index], p, stage.data)).reshape(nz, count, nz).transpose(1, 0, 2)
        w, V = np.linalg.eigh((blocks + blocks.transpose(0, 2, 1)) / 2)
        blocks = (V * np.maximum(w, 0.0)[:, None, :]) @ V.transpose(0, 2, 1)
        out = blocks, ca.DM(entry["pattern"], entry["gather"] @ ca.DM(blocks.ravel()))
        if key is not None:
            entry["cache"] = {key: out}  # one value kept: p rarely changes
        return out

    def __call__(self, x, p, damping: float | None = None) -> ca.DM:
        p = np.asarray(p, dtype=float)[:self.n_stage_parameters]
        H = self.damped if damping is None else ca.diag(ca.DM(self.diagonal(damping)))
        for entry in self.stages:
            H = H + self._projected(entry, x, p)[1]
        return ca.DM(self.sparsity, H) if H.sparsity() != self.sparsity else H


class RealTimeIteration:
    """One SQP step of a built NLP per call: the real-time iteration's work of a period.

    At the point (x, lam_x, lam_g) it evaluates the NLP's compiled gradient, constraint Jacobian
    and Hessian in one call, solves the QP in the step d

        min 1/2 d' H d + grad' d   s.t.   lbg - g <= J d <= ubg - g,   lbx - x <= d <= ubx - x

    with ``ca.conic(qpsol)``, and returns x + d with the QP's multipliers as the new ones (no
    line search: the real-time iteration takes the full step). At a KKT point of the NLP the
    step is zero whichever H is used; H decides how the step moves off one.

    Why built here rather than with ``sqpmethod``: sqpmethod would re-evaluate these same
    Functions (through its ``cache``) and add its own bookkeeping, and its QP is the same; built
    here, the period's work is one Function call and one QP, and a failed QP is reported as it
    is.

    Parameters
    ----------
    nlp
        A built :class:`ocp.problem.NLP` (its ``block`` holds the Functions).
    qpsol, options
        The ``ca.conic`` plugin (None: ``QPSOL[hessian]``) and its options.
    hessian
        "cost": the cost's Hessian, stage piece by stage piece projected onto the positive
        semi-definite matrices (:class:`CostCurvature`), plus ``damping`` on the diagonal of
        the states and torques (the contact variables carry no cost and are fixed by the contact
        law's rows), so a convex QP solver takes it. "exact": the Lagrangian's, indefinite (its
        reduced Hessian on the constraints' null space is positive at the re-plans measured),
        given as it is to a QP solver that tolerates that (ProxQP).
    damping
        The cost Hessian's diagonal damping (see ``DAMPING``).
    """

    def __init__(self, nlp, qpsol: str | None = None, options: dict | None = None, hessian: str = "cost",
                 damping: float = DAMPING):
        qpsol = rti_qpsol(qpsol, hessian, damping)
        options = QPSOL_OPTIONS.get(qpsol, {}) if options is None else options
        block = nlp.block
        fns = block.options
        x, p, lam_g = ca.MX.sym("x", block.nx), ca.MX.sym("p", block.n_parameters), ca.MX.sym("lam_g", block.ng)
        _, grad = fns["grad_f"](x, p)
        g, jac = fns["jac_g"](x, p)
        self.hessian, self.damping = hessian, float(damping)
        self.qpsol, self.nx, self.ng = qpsol, block.nx, block.ng
        if hessian == "exact":
            hess = fns["hess_lag"](x, p, 1.0, lam_g)
            hess = hess + ca.triu(hess, False).T  # the full symmetric Hessian of the upper triangle
            sparsity, outputs = hess.sparsity(), [hess, grad, g, jac]
        else:
            self.curvature = CostCurvature(nlp, damping)
            sparsity, outputs = self.curvature.sparsity, [grad, g, jac]
        self.qp_data = ca.Function("rti_qp_data", [x, p, lam_g], outputs, ["x", "p", "lam_g"],
                                   ["H", "grad", "g", "J"][4 - len(outputs):])
        if qpsol == "hpipm":  # the stage-wise QP (ocp.mpc.stagewise)
            self.solver = StageQP(nlp, self.curvature, jac.sparsity(), options)
        else:
            self.solver = ca.conic("rti_qp", qpsol, {"h": sparsity, "a": jac.sparsity()},
                                   {"error_on_fail": False, **(options or {})})

    def step(self, point: dict, p, lbx, ubx, lbg, ubg, damping: float | None = None) -> dict:
        """The SQP step from ``point`` ({"x", "lam_x", "lam_g"}) with the NLP's numbers; the cost
        Hessian damped by ``damping`` (None: its own).

        Returns {"success", "status", "iterate" (the new point), "step" (d), "qp_time" (s, the QP alone)}.
        """
        x = np.asarray(point["x"], dtype=float)
        if self.hessian == "exact":
            H, grad, g, J = self.qp_data(x, p, point["lam_g"])
        else:
            grad, g, J = self.qp_data(x, p, point["lam_g"])
        g = np.array(g).ravel()
        t0 = time.perf_counter()
        if self.qpsol == "hpipm":
            sol = self.solver.solve(x, p, grad, g, J, lbg, ubg, lbx - x, ubx - x, damping=damping)
            success, status = sol["success"], sol["status"]
        else:
            if self.hessian == "cost":
                H = self.curvature(x, p, damping)
            sol = self.solver(h=H, g=grad, a=J, lba=lbg - g, uba=ubg - g, lbx=lbx - x, ubx=ubx - x,
                              x0=np.zeros(self.nx), lam_x0=point["lam_x"], lam_a0=point["lam_g"])
            stats = self.solver.stats()
            success, status = bool(stats.get("success", False)), str(stats.get("return_status", "unknown"))
            sol = {"x": sol["x"], "lam_x": sol["lam_x"], "lam_g": sol["lam_a"]}
        qp_time = time.perf_counter() - t0
        d = np.array(sol["x"]).ravel()
        success = success and bool(np.all(np.isfinite(d)))
        return {"success": success, "status": status, "step": d, "qp_time": qp_time,
                "iterate": {"x": x + d, "lam_x": np.array(sol["lam_x"]).ravel(), "lam_g": np.array(sol["lam_g"]).ravel()}}
