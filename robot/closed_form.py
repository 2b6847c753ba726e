"""The thesis's hand-derived dynamics (Sections 3.3 and 3.5) as casadi SX Functions.

Everything is written the way the thesis writes it, so the graph sizes compare with its account:
absolute link angles are partial sums of q, positions and Jacobians are closed-form sums of
cosines and sines, J_vC_i uses the "a^i trick" (a_i replaced by a_i - c_i for the last link), the
mass matrix is the sum of the closed-form M_l and I_l, C comes from the Christoffel symbols of B,
and the CoM acceleration from differentiating J_vC(q) v (eq. 3.1).
"""

from __future__ import annotations

import casadi as ca

from robot.model import Model
from robot.params import HumanoidParams
from robot.symbolic import humanoid_model


class ClosedForm:
    """Symbolic pieces of the closed-form derivation, for one set of parameters.

    Attributes are SX expressions in the symbols ``q``, ``v`` and ``a`` (each shape (n,)).
    Indices follow the thesis but start at 0 in code: link k (0-based) is the thesis's link k+1.
    """

    def __init__(self, params: HumanoidParams):
        self.params = p = params
        n = p.n
        self.q, self.v, self.a = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
        # theta_k = sum_{j <= k} q_j: absolute angle of link k.
        theta = [sum(self.q[j] for j in range(k + 1)) for k in range(n)]
        self.cos = [ca.cos(t) for t in theta]
        self.sin = [ca.sin(t) for t in theta]

    # -- Section 3.3: geometry ------------------------------------------------------------------

    def transform(self, i: int) -> ca.SX:
        """T_{0,i}: homogeneous transform (3 x 3) of the frame at O_i, for i = 1 ... n."""
        a = self.params.a
        x = sum(a[k] * self.cos[k] for k in range(i))
        y = sum(a[k] * self.sin[k] for k in range(i))
        c, s = self.cos[i - 1], self.sin[i - 1]
        return ca.vertcat(ca.horzcat(c, -s, x), ca.horzcat(s, c, y), ca.horzcat(0, 0, 1))

    def _lengths(self, i: int, com: bool) -> list[float]:
        """The array a^i of the thesis: a_k for k < i, and a_i - c_i at k = i if ``com``."""
        a = list(self.params.a[:i])
        if com:
            a[i - 1] -= self.params.c[i - 1]
        return a

    def position(self, i: int, com: bool = False) -> ca.SX:
        """O_i (or C_i if ``com``) in the plane, i = 0 ... n (C_i needs i >= 1)."""
        a = self._lengths(i, com)
        return ca.vertcat(
            sum((a[k] * self.cos[k] for k in range(i)), ca.SX(0)),
            sum((a[k] * self.sin[k] for k in range(i)), ca.SX(0)),
        )

    def jacobian(self, i: int, com: bool = False) -> ca.SX:
        """J_vO_i (or J_vC_i): column j <= i is [-sum_{k=j}^i a_k sin, sum_{k=j}^i a_k cos]."""
        n = self.params.n
        a = self._lengths(i, com)
        J = ca.SX.zeros(2, n)
        for j in range(i):
            J[0, j] = -sum(a[k] * self.sin[k] for k in range(j, i))
            J[1, j] = sum(a[k] * self.cos[k] for k in range(j, i))
        return J

    def com_jacobian(self) -> ca.SX:
        """J_vC = (1/m) sum_i m_i J_vC_i."""
        p = self.params
        return sum(p.m[i - 1] * self.jacobian(i, com=True) for i in range(1, p.n + 1)) / p.total_mass

    def com_position(self) -> ca.SX:
        p = self.params
        return sum(p.m[i - 1] * self.position(i, com=True) for i in range(1, p.n + 1)) / p.total_mass

    def com_acceleration(self) -> ca.SX:
        """a_C = d(J_vC v)/dq v + J_vC a (eq. 3.1)."""
        vc = self.com_jacobian() @ self.v
        return ca.jacobian(vc, self.q) @ self.v + self.com_jacobian() @ self.a

    # -- Section 3.5: dynamics ------------------------------------------------------------------

    def mass_matrix(self) -> ca.SX:
        """B = sum_l (M_l + I_l), with the closed forms of M_l[r, s] and I_l[r, s]."""
        p = self.params
        n = p.n
        B = ca.SX.zeros(n, n)
        for r in range(n):
            for s in range(r, n):
                entry = ca.SX(0)
                for l in range(max(r, s), n):  # M_l[r, s] = 0 unless r, s <= l
                    al = self._lengths(l + 1, com=True)
                    squares = sum(al[i] ** 2 for i in range(max(r, s), l + 1))
                    cross = sum(
                        al[i] * al[j] * self._cos_between(i, j)
                        for i in range(r, l + 1)
                        for j in range(s, l + 1)
                        if i != j
                    )
                    entry += p.m[l] * (squares + cross) + p.i[l]
                B[r, s] = entry
                B[s, r] = entry
        return B

    def _cos_between(self, i: int, j: int) -> ca.SX:
        """cos(sum_{k=min(i,j)+1}^{max(i,j)} q_k): cosine of the angle between links i and j."""
        lo, hi = min(i, j), max(i, j)
        return ca.cos(sum(self.q[k] for k in range(lo + 1, hi + 1)))

    def coriolis_matrix(self, B: ca.SX) -> ca.SX:
        """C[i, j] = sum_k Gamma^i_jk v_k with the Christoffel symbols of B."""
        n = self.params.n
        dB = [ca.jacobian(B[:, k], self.q) for k in range(n)]  # dB[k][i, l] = dB[i, k]/dq_l
        C = ca.SX.zeros(n, n)
        for i in range(n):
            for j in range(n):
                C[i, j] = sum(
                    0.5 * (dB[j][i, k] + dB[k][i, j] - dB[k][j, i]) * self.v[k] for k in range(n)
                )
        return C

    def gravity(self) -> ca.SX:
        """G_j = -sum_i m_i J_vC_i[:, j]^T g with g = [0, -g]."""
        p = self.params
        g = ca.DM(p.gravity)
        return -sum(p.m[i - 1] * self.jacobian(i, com=True).T @ g for i in range(1, p.n + 1))


def build(params: HumanoidParams | None = None) -> Model:
    """The closed-form backend as a :class:`~robot.model.Model`."""
    p = params or HumanoidParams()
    cf = ClosedForm(p)
    q, v, a = cf.q, cf.v, cf.a
    B = cf.mass_matrix()
    C = cf.coriolis_matrix(B)
    G = cf.gravity()
    h = C @ v + G
    points = ca.horzcat(*[cf.position(i) for i in range(p.n + 1)])
    jacobians = [cf.jacobian(i) for i in range(p.n + 1)]

    transforms = ca.Function("transforms", [q], [cf.transform(i) for i in range(1, p.n + 1)], ["q"],
                             [f"T0{i}" for i in range(1, p.n + 1)])
    com_jacobian = ca.Function("com_jacobian", [q], [cf.com_jacobian()], ["q"], ["J_c"])
    return humanoid_model("closed_form", p, q, v, a, B, h, G, C, points, jacobians, cf.com_position(),
                          cf.com_acceleration(), extras={"transforms": transforms, "com_jacobian": com_jacobian})
