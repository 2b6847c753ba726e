"""The real-time iteration's QP in the stage-wise form HPIPM solves, for the midpoint rule.

HPIPM's Riccati recursion makes a QP's cost linear in the horizon, but it needs explicit stages,
x_{k+1} = A_k x_k + B_k u_k + b_k. The midpoint rule's interval rows (dynamics, kinematics,
contact law) hold at the midpoint, so they are implicit in the next state. On every interval
those equality rows are exactly as many as the next state and the contact variables together,
Z_k = (x_{k+1}, f_k), and their Jacobian S_k in Z_k is invertible, so each interval's rows solve
for Z_k in terms of Y_k = (x_k, u_k):

    dZ_k = T_k dY_k + t_k,   T_k = -S_k^-1 J_EY,   t_k = S_k^-1 b_E.

Its first rows are the explicit gap (A_k, B_k, b_k); its last ones give the contact variables,
which leave the QP. The interval's inequality rows, and its piece of the cost Hessian (in
W_k = (Y_k, Z_k)), are rewritten in Y_k with the same map; the nodes' pieces and the damping
stay on x_k. On the QP's feasible set nothing changes: the same step. The start x_0 is fixed,
so it is folded into the first stage rather than given to HPIPM as a box of zero width.

Only for the cost Hessian (:class:`ocp.mpc.rti.CostCurvature`): its pieces are positive, which the
Riccati recursion needs. The multipliers of the rows kept and of the bounds are HPIPM's; those
of the eliminated rows (and of the fixed start) follow from stationarity in Z_k, interval by
interval backwards, so the step comes with a full primal-dual point.
"""

from __future__ import annotations

import numpy as np

import casadi as ca

#: HPIPM's settings. casadi stands 1e8 in for infinite bounds, which HPIPM then carries as boxes;
#: 1e4 (rad, rad/s, N m: never reached by a step) lets its modes converge. "robust": "speed_abs"
#: (stopping on its barrier parameter alone) stopped at its minimum step on the stiff contact
#: law's badly scaled QPs, or not, by the rounding of the BLAS kernels the CPU gets (the tests'
#: closed loop failed with OPENBLAS_CORETYPE=Haswell, Zen or Nehalem, hit its iteration limit with
#: Sandybridge, passed with Prescott); "robust" took the same steps under all five.
SOLVER_OPTIONS = {"mode": "robust", "iter_max": 100}
INFINITY = 1e4


def _places(index: np.ndarray, wanted: np.ndarray, name: str) -> np.ndarray:
    """Where each of ``wanted``'s variables (count, m) sits in the stage's z (``index``: (nz, count)),
    the same in every piece."""
    places = np.array([[int(np.flatnonzero(index[:, k] == v)[0]) if np.any(index[:, k] == v) else -1 for v in row]
                       for k, row in enumerate(wanted)])
    if np.any(places < 0) or np.any(places != places[:1]):
        raise ValueError(f"the {name} stage's variables are not the ones HPIPM's stage-wise QP expects")
    return places[0]


class StageQP:
    """HPIPM on the RTI's QP of a midpoint-rule NLP with the cost Hessian (see the module).

    Parameters
    ----------
    nlp
        A built :class:`ocp.problem.NLP` of the midpoint rule: stages "interval" and "node",
        no rows on the nodes, no budget rows, the same equality rows on every interval.
    curvature
        The :class:`ocp.mpc.rti.CostCurvature` of ``nlp``.
    jac
        Sparsity of the constraint Jacobian.
    options
        HPIPM's own options (``SOLVER_OPTIONS`` by default).
    """

    def __init__(self, nlp, curvature, jac: ca.Sparsity, options: dict | None = None):
        names = [s.name for s in nlp.stages]
        if names != ["interval", "node"] or nlp.block.budget_rows:
            raise ValueError(f"HPIPM's stage-wise QP needs the midpoint rule's interval and node stages and no "
                             f"budget rows; this NLP has stages {names} and {nlp.block.budget_rows} budget row(s)")
        interval, node = nlp.stages
        if node.g.numel():
            raise ValueError(f"HPIPM's stage-wise QP takes no rows on the nodes; this NLP has {node.g.numel()}")
        self.curvature = curvature
        layout = nlp.layout
        index = layout.unpack(np.arange(layout.n_variables))
        N, nu = index["u"].shape
        X = np.hstack([index["q"], index["v"]])  # (N + 1, nx)
        F = np.hstack([index[b.name].reshape(N, -1) for b in layout.blocks if b.name not in ("q", "v", "u")])
        nx = X.shape[1]
        self.N, self.nx, self.nu, self.nY = N, nx, nu, nx + nu
        self.n, self.ng = layout.n_variables, nlp.block.ng
        self.X, self.F = X, F
        self.Y = np.hstack([X[:-1], index["u"]])  # (N, nY)
        self.Z = np.hstack([X[1:], F])  # (N, nZ)
        self.W = W = np.hstack([self.Y, self.Z])  # (N, nW): the interval's variables, Y first

        ng = interval.g.numel()
        equal = interval.lbg == interval.ubg
        if not np.all(equal == equal[:, :1]):
            raise ValueError("HPIPM's stage-wise QP needs the same equality rows on every interval")
        self.equal = equal[:, 0]
        if self.equal.sum() != self.Z.shape[1]:
            raise ValueError(f"HPIPM's stage-wise QP needs as many equality rows per interval ({self.equal.sum()}) "
                             f"as next-state and contact variables ({self.Z.shape[1]})")
        rows = np.arange(N)[:, None] * ng + np.arange(ng)[None, :]  # BlockNLP: the interval stage's rows first
        self.E, self.I = rows[:, self.equal], rows[:, ~self.equal]
        nI = self.I.shape[1]
        self.nI = nI

        # Where each Jacobian nonzero goes in the intervals' blocks J[rows of k, W_k].
        r, c = jac.get_triplet()
        r, c = np.asarray(r), np.asarray(c)
        if np.any(r >= N * ng):
            raise ValueError("HPIPM's stage-wise QP takes only the intervals' rows")
        k = r // ng
        local = np.full((N, self.n), -1)
        local[np.arange(N)[:, None], W] = np.arange(W.shape[1])[None, :]
        self.jac_at = (k, r % ng, local[k, c])
        if np.any(self.jac_at[2] < 0):
            raise ValueError("an interval's row reads a variable outside its interval")
        # The cost Hessian's pieces come in each stage's own order (its z): W's and x_k's places in it.
        self.z_of_w = _places(interval.index, W, "interval")
        self.z_of_x = _places(node.index, X, "node")
        self.ng_interval, self.nW = ng, W.shape[1]

        # HPIPM's variables y = [u_0 x_1 u_1 ... x_N] and rows [gap_0 con_0 gap_1 con_1 ...].
        width = nx + nu
        y_of_Y = nu + (np.arange(N)[:, None] - 1) * width + np.arange(width)[None, :]
        y_of_Y[0, :nx] = -1
        self.keep = y_of_Y >= 0  # (N, nY): all but stage 0's x_0
        self.y_of_Y = np.where(self.keep, y_of_Y, 0)
        self.y_of_xN = nu + (N - 1) * width + np.arange(nx)
        self.ny = nu + (N - 1) * width + nx
        height = nx + nI
        self.row_gap = np.arange(N)[:, None] * height + np.arange(nx)[None, :]
        self.row_con = np.arange(N)[:, None] * height + nx + np.arange(nI)[None, :]
        self.nrow = N * height
        # The patterns: dense stage blocks in H; [A B] and [C D] blocks and each gap's -I in A.
        hs = np.zeros((self.ny, self.ny), dtype=bool)
        As = np.zeros((self.nrow, self.ny), dtype=bool)
        nxt = np.vstack([self.y_of_Y[1:, :nx], self.y_of_xN[None, :]])
        for k in range(N):
            own = self.y_of_Y[k][self.keep[k]]
            hs[np.ix_(own, own)] = True
            As[np.ix_(np.concatenate([self.row_gap[k], self.row_con[k]]), own)] = True
            As[self.row_gap[k], nxt[k]] = True
        hs[np.ix_(self.y_of_xN, self.y_of_xN)] = True
        self.nxt = nxt
        self.h_sparsity = ca.sparsify(ca.DM(hs.astype(float))).sparsity()
        self.a_sparsity = ca.sparsify(ca.DM(As.astype(float))).sparsity()
        self.h_nz, self.a_nz = self.h_sparsity.get_triplet(), self.a_sparsity.get_triplet()
        self.solver = ca.conic("rti_hpipm", "hpipm", {"h": self.h_sparsity, "a": self.a_sparsity}, {
            "N": N, "nx": [0] + [nx] * N, "nu": [nu] * N + [0], "ng": [nI] * N + [0], "inf": INFINITY,
            "error_on_fail": False, "hpipm": {**SOLVER_OPTIONS, **(options or {})}})

    def solve(self, x, p, grad, g, J: ca.DM, lbg, ubg, lbx, ubx, damping: float | None = None) -> dict:
        """The step d of min 1/2 d' H d + grad' d s.t. lbg - g <= J d <= ubg - g, lbx <= d <= ubx
        (bounds on the step), H the cost Hessian at (x, p) damped by ``damping`` (None: the
        curvature's own).

        Returns {"success", "status", "x" (d), "lam_x", "lam_g"}.
        """
        N, nx, nY = self.N, self.nx, self.nY
        grad, g = np.asarray(grad, dtype=float).ravel(), np.asarray(g, dtype=float).ravel()
        lbg, ubg, lbx, ubx = (np.asarray(a, dtype=float).ravel() for a in (lbg, ubg, lbx, ubx))
        X0, XN, Y, F = self.X[0], self.X[-1], self.Y, self.F
        if np.any(lbx[X0] != ubx[X0]):
            raise ValueError("HPIPM's stage-wise QP needs the start state fixed (its lower and upper bounds equal)")
        if np.isfinite(lbx[F]).any() or np.isfinite(ubx[F]).any():
            raise ValueError("HPIPM's stage-wise QP eliminates the contact variables: they cannot have bounds")

        JW = np.zeros((N, self.ng_interval, self.nW))
        JW[self.jac_at] = np.array(J.nonzeros())
        JE, JI = JW[:, self.equal], JW[:, ~self.equal]
        S = JE[:, :, nY:]
        rhs = np.concatenate([-JE[:, :, :nY], (lbg[self.E] - g[self.E])[:, :, None]], axis=2)
        sol = np.linalg.solve(S, rhs)
        T, t = sol[:, :, :nY], sol[:, :, nY]
        L = np.concatenate([np.broadcast_to(np.eye(nY), (N, nY, nY)), T], axis=1)  # W_k = L Y_k + l
        l = np.concatenate([np.zeros((N, nY)), t], axis=1)

        pieces = self.curvature.blocks(x, p)
        Hw = pieces["interval"][:, self.z_of_w[:, None], self.z_of_w[None, :]] if "interval" in pieces else \
            np.zeros((N, self.nW, self.nW))
        Lt = L.transpose(0, 2, 1)
        Q = Lt @ Hw @ L
        q = (Lt @ (Hw @ l[:, :, None]))[:, :, 0] + grad[Y]
        q += (T[:, nx:, :].transpose(0, 2, 1) @ grad[F][:, :, None])[:, :, 0]
        nodes = pieces["node"][:, self.z_of_x[:, None], self.z_of_x[None, :]] if "node" in pieces else \
            np.zeros((N + 1, nx, nx))
        diagonal = self.curvature.diagonal(damping)
        Q[:, :nx, :nx] += nodes[:-1]
        Q[:, np.arange(nY), np.arange(nY)] += diagonal[Y]
        QN = nodes[-1] + np.diag(diagonal[XN])
        CD = JI @ L
        shift = (JI @ l[:, :, None])[:, :, 0]

        # The first stage with x_0 fixed: its terms in x_0 move into the constants.
        dx0 = lbx[X0]
        q[0, nx:] += Q[0, nx:, :nx] @ dx0
        b_gap, b_con = t[:, :nx].copy(), shift
        b_gap[0] += T[0, :nx, :nx] @ dx0
        b_con[0] += CD[0, :, :nx] @ dx0

        keep, yY = self.keep, self.y_of_Y
        Hy = np.zeros((self.ny, self.ny))
        Ay = np.zeros((self.nrow, self.ny))
        Hy[yY[1:, :, None], yY[1:, None, :]] = Q[1:]
        u0 = yY[0, nx:]
        Hy[u0[:, None], u0[None, :]] = Q[0, nx:, nx:]
        Hy[self.y_of_xN[:, None], self.y_of_xN[None, :]] = QN
        Ay[self.row_gap[1:, :, None], yY[1:, None, :]] = T[1:, :nx, :]
        Ay[self.row_con[1:, :, None], yY[1:, None, :]] = CD[1:]
        Ay[self.row_gap[0][:, None], u0[None, :]] = T[0, :nx, nx:]
        Ay[self.row_con[0][:, None], u0[None, :]] = CD[0][:, nx:]
        Ay[self.row_gap, self.nxt] = -1.0  # gap k: A_k x_k + B_k u_k - x_{k+1} = -b_k
        gy, lby, uby = np.zeros(self.ny), np.zeros(self.ny), np.zeros(self.ny)
        gy[yY[keep]], gy[self.y_of_xN] = q[keep], grad[XN]
        lby[yY[keep]], uby[yY[keep]] = lbx[Y][keep], ubx[Y][keep]
        lby[self.y_of_xN], uby[self.y_of_xN] = lbx[XN], ubx[XN]
        lba, uba = np.zeros(self.nrow), np.zeros(self.nrow)
        lba[self.row_gap] = uba[self.row_gap] = -b_gap
        lba[self.row_con], uba[self.row_con] = lbg[self.I] - g[self.I] - b_con, ubg[self.I] - g[self.I] - b_con

        out = self.solver(h=ca.DM(self.h_sparsity, Hy[self.h_nz]), g=gy, a=ca.DM(self.a_sparsity, Ay[self.a_nz]),
                          lba=lba, uba=uba, lbx=lby, ubx=uby)
        stats = self.solver.stats()
        y = np.array(out["x"]).ravel()
        lam_y, lam_a = np.array(out["lam_x"]).ravel(), np.array(out["lam_a"]).ravel()
        d, lam_x, lam_g = np.zeros(self.n), np.zeros(self.n), np.zeros(self.ng)
        d[Y[keep]], d[XN], d[X0] = y[yY[keep]], y[self.y_of_xN], dx0
        d[F] = (T[:, nx:, :] @ d[Y][:, :, None])[:, :, 0] + t[:, nx:]
        lam_x[Y[keep]], lam_x[XN] = lam_y[yY[keep]], lam_y[self.y_of_xN]
        lam_g[self.I] = lam_a[self.row_con]
        self._eliminated_multipliers(d, grad, Hw, nodes, diagonal, JW, S, lam_x, lam_g)
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(d)))
        return {"success": success, "status": str(stats.get("return_status", "unknown")), "x": d,
                "lam_x": lam_x, "lam_g": lam_g}

    def _eliminated_multipliers(self, d, grad, Hw, nodes, diagonal, JW, S, lam_x, lam_g) -> None:
        """The eliminated rows' multipliers (and the fixed start's), from stationarity of the full
        QP, H d + grad + J' lam_g + lam_x = 0, in Z_k = (x_{k+1}, f_k): backwards over the
        intervals, because x_{k+1} is also the next interval's first state. Filled in place."""
        N, nx, W = self.N, self.nx, self.W
        r = grad + diagonal * d + lam_x
        np.add.at(r, W, (Hw @ d[W][:, :, None])[:, :, 0])
        np.add.at(r, self.X, (nodes @ d[self.X][:, :, None])[:, :, 0])
        known = lam_g[np.arange(N)[:, None] * self.ng_interval + np.arange(self.ng_interval)[None, :]]  # E rows 0
        np.add.at(r, W, (JW.transpose(0, 2, 1) @ known[:, :, None])[:, :, 0])
        JE_x = JW[:, self.equal, :nx]  # the equality rows' columns at the interval's first state
        after = np.zeros(self.Z.shape[1])
        for k in range(N - 1, -1, -1):
            lam = np.linalg.solve(S[k].T, -(r[self.Z[k]] + after))
            lam_g[self.E[k]] = lam
            after = np.zeros(self.Z.shape[1])
            after[:nx] = JE_x[k].T @ lam
        lam_x[self.X[0]] = -(r[self.X[0]] + after[:nx])  # (HPIPM has no x_0: its lam_x was 0 in r)
