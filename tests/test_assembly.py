"""The block-structured NLP (ocp/assembly.py) on a small hand-made problem, without Ipopt.

Two stages share variables, as a collocation NLP's do: an "interval" stage over each pair of
neighbouring nodes and their input, and a "node" stage over each node. The same NLP is also
written directly in casadi, term by term, with its variables indexed by hand; every assembled
quantity (objective, constraints in order, their bounds, gradient, Jacobian, upper-triangular
Lagrangian Hessian, budget rows) must equal casadi's own derivatives of that direct NLP.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ocp.assembly import Block, BlockNLP, Layout, Stage

K = 4  # intervals; K + 1 nodes of two states each, one input per interval
NX = 2
WEIGHTS = [0, 1]  # p = [w_u, w_x, dt]: the two cost weights, then a parameter the constraints read
NP = 3


def layout() -> Layout:
    return Layout((Block("x", (K + 1, NX), "nodes"), Block("u", (K, 1), "intervals")))


# -- one formula per piece, shared by the stages and the direct NLP ---------------------------
# Chosen nonlinear in every variable, with cross terms between a piece's variables, so that each
# Hessian block is dense and each shared node gets contributions from three pieces.

def interval_g(x0, x1, u, tau, dt):
    return ca.vertcat(x1[0] - x0[0] - dt * x0[1] * ca.cos(x1[1]),
                      x1[1] - x0[1] - dt * (u - ca.sin(x0[0])) * (1 + tau))


def interval_c(x0, x1, u, tau, w_u, w_x):
    return w_u * u**2 * (1 + tau) + w_x * x0[0] * x1[1] ** 2


def node_g(x):
    return x[0] ** 2 + x[0] * x[1]


def node_c(x, omega, w_x):
    return w_x * omega * (x[0] ** 2 * x[1] + ca.exp(x[1] / 3))


# Per-piece data and bounds, all distinct, so that a piece or a row out of order shows.
TAU = np.array([0.1, 0.7, 0.3, 0.9])  # (K,)
OMEGA = np.array([0.5, 1.0, 1.5, 2.0, 2.5])  # (K + 1,)
INTERVAL_LBG = -(10.0 * np.arange(2)[:, None] + np.arange(K)[None, :]) - 1.0  # (2, K)
INTERVAL_UBG = -INTERVAL_LBG + 0.5
NODE_LBG = -np.arange(1.0, K + 2)[None, :]  # (1, K + 1)
NODE_UBG = 100.0 + np.arange(K + 1)[None, :]


def stages(interval_cost=interval_c, interval_constraint=interval_g) -> list[Stage]:
    p = ca.SX.sym("p", NP)
    w_u, w_x, dt = p[0], p[1], p[2]
    index = layout().unpack(np.arange(layout().n_variables))
    x0, x1, u, tau = ca.SX.sym("x0", NX), ca.SX.sym("x1", NX), ca.SX.sym("u"), ca.SX.sym("tau")
    g = interval_constraint(x0, x1, u, tau, dt)
    c = interval_cost(x0, x1, u, tau, w_u, w_x)
    interval = Stage(name="interval", z=ca.vertcat(x0, x1, u), p=p, d=tau, g=g, c=c,
                     index=np.hstack([index["x"][:-1], index["x"][1:], index["u"]]).T, data=TAU[None, :],
                     lbg=INTERVAL_LBG, ubg=INTERVAL_UBG, outputs={"defect": g, "cost": c}, grid="intervals")
    # The node lists its states backwards: its local upper triangle is partly the global lower
    # one, which the assembly must mirror (every scheme's pieces happen to list theirs in order).
    x, omega = ca.SX.sym("x", NX), ca.SX.sym("omega")
    node = Stage(name="node", z=x[::-1], p=p, d=omega, g=node_g(x), c=node_c(x, omega, w_x),
                 index=index["x"][:, ::-1].T,
                 data=OMEGA[None, :], lbg=NODE_LBG, ubg=NODE_UBG, outputs={"height": node_g(x)}, grid="nodes")
    return [interval, node]


def direct(X, P):
    """The same NLP's f and g written out whole, variables indexed by hand (not by the Layout
    under test): x_k = X[2k : 2k + 2], u_k = X[2 (K + 1) + k]; g interval by interval, then node
    by node."""
    w_u, w_x, dt = P[0], P[1], P[2]
    xs = [X[NX * k:NX * k + NX] for k in range(K + 1)]
    us = [X[NX * (K + 1) + k] for k in range(K)]
    f = sum(interval_c(xs[k], xs[k + 1], us[k], TAU[k], w_u, w_x) for k in range(K))
    f += sum(node_c(xs[k], OMEGA[k], w_x) for k in range(K + 1))
    g = [interval_g(xs[k], xs[k + 1], us[k], TAU[k], dt) for k in range(K)] + [node_g(x) for x in xs]
    return f, ca.vertcat(*g)


def reference(n_budgets=0):
    """casadi's automatic derivatives of :func:`direct`, with budget j's row the objective at
    weights W_j (p's last entries)."""
    X = ca.SX.sym("x", layout().n_variables)
    P = ca.SX.sym("p", NP + n_budgets * len(WEIGHTS))
    f, g = direct(X, P[:NP])
    budgets = [direct(X, ca.vertcat(P[NP + 2 * j:NP + 2 * j + 2], P[2]))[0] for j in range(n_budgets)]
    g = ca.vertcat(g, *budgets)
    lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", g.numel())
    hess = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), X)[0])
    return ca.Function("reference", [X, P, lam_f, lam_g], [f, g, ca.gradient(f, X), ca.jacobian(g, X), hess],
                       ["x", "p", "lam_f", "lam_g"], ["f", "g", "grad", "jac", "hess"])


def dense(m) -> np.ndarray:
    return np.array(ca.densify(ca.DM(m)))


def random_point(rng, n_budgets=0):
    n = layout().n_variables
    x = rng.uniform(-1.0, 1.0, n)
    p = rng.uniform(0.5, 2.0, NP + n_budgets * len(WEIGHTS))
    n_rows = 2 * K + (K + 1) + n_budgets
    return x, p, float(rng.uniform(0.5, 1.5)), rng.standard_normal(n_rows)


def assembled(block: BlockNLP, x, p, lam_f, lam_g) -> dict[str, np.ndarray]:
    f, grad = block.options["grad_f"](x, p)
    g, jac = block.options["jac_g"](x, p)
    hess = block.options["hess_lag"](x, p, lam_f, lam_g)
    problem = ca.Function("problem", [block.problem["x"], block.problem["p"]], [block.problem["f"], block.problem["g"]])
    f_nlp, g_nlp = problem(x, p)
    # nlpsol's f and g and the derivative Functions' own f and g are one NLP: all four must agree.
    np.testing.assert_allclose(float(f_nlp), float(f), rtol=1e-14)
    np.testing.assert_allclose(dense(g_nlp), dense(g), rtol=1e-14)
    return {"f": float(f), "g": dense(g).ravel(), "grad": dense(grad).ravel(), "jac": dense(jac), "hess": dense(hess),
            "jac_sparsity": ca.DM(jac).sparsity(), "hess_sparsity": ca.DM(hess).sparsity()}


# -- the layout --------------------------------------------------------------------------------

def test_the_layout_packs_and_unpacks_named_blocks(rng):
    lay = layout()
    assert lay.n_variables == (K + 1) * NX + K
    assert lay.sizes == {"x": (K + 1, NX), "u": (K, 1)}
    values = {"x": rng.standard_normal((K + 1, NX)), "u": rng.standard_normal((K, 1))}
    flat = lay.pack(values)
    assert flat.shape == (lay.n_variables,)
    back = lay.unpack(flat)
    assert list(back) == ["x", "u"]
    for name in values:
        np.testing.assert_array_equal(back[name], values[name])
    # Blocks are stored whole and time-major, in declaration order: node k's states are
    # consecutive, and the inputs come after every state.
    index = lay.unpack(np.arange(lay.n_variables))
    np.testing.assert_array_equal(index["x"][2], [4, 5])
    np.testing.assert_array_equal(index["u"].ravel(), np.arange(NX * (K + 1), NX * (K + 1) + K))
    np.testing.assert_array_equal(flat[index["x"][3]], values["x"][3])


def test_the_layout_rejects_blocks_of_the_wrong_shape():
    lay = layout()
    good = {"x": np.zeros((K + 1, NX)), "u": np.zeros((K, 1))}
    # A transposed block has the right number of entries but puts them in the wrong places.
    with pytest.raises(ValueError, match="x"):
        lay.pack({**good, "x": np.zeros((NX, K + 1))})
    with pytest.raises(ValueError, match="x"):
        lay.pack({**good, "x": np.zeros((K + 2, NX))})  # one node too many
    with pytest.raises(ValueError):
        lay.unpack(np.zeros(lay.n_variables + 1))  # a vector of another layout


# -- one stage ---------------------------------------------------------------------------------

def test_a_stage_differentiates_one_piece(rng):
    interval = stages()[0]
    assert interval.count == K
    fn = interval.functions()
    z, p, d = rng.uniform(-1, 1, 5), rng.uniform(0.5, 2.0, NP), 0.4
    lam, sigma = rng.standard_normal(2), 0.8
    Z, P = ca.SX.sym("z", 5), ca.SX.sym("p", NP)
    g = interval_g(Z[:2], Z[2:4], Z[4], d, P[2])
    c = interval_c(Z[:2], Z[2:4], Z[4], d, P[0], P[1])
    ref = ca.Function("ref", [Z, P], [g, c, ca.gradient(c, Z), ca.jacobian(g, Z),
                                      ca.triu(ca.hessian(sigma * c + ca.dot(ca.DM(lam), g), Z)[0])])
    g_ref, c_ref, grad_ref, jac_ref, hess_ref = ref(z, p)
    g_k, c_k = fn["eval"](z, p, d)
    np.testing.assert_allclose(dense(g_k), dense(g_ref), rtol=1e-14)
    np.testing.assert_allclose(float(c_k), float(c_ref), rtol=1e-14)
    np.testing.assert_allclose(dense(fn["grad"](z, p, d)), dense(grad_ref), rtol=1e-14)
    # jac and hess hand back their nonzeros as a column, in the order of the stage's sparsity.
    jac = ca.DM(interval.jac.sparsity(), fn["jac"](z, p, d))
    hess = ca.DM(interval.hess.sparsity(), fn["hess"](z, p, d, lam, sigma))
    np.testing.assert_allclose(dense(jac), dense(jac_ref), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(dense(hess), dense(hess_ref), rtol=1e-14, atol=1e-15)


def test_a_stage_reads_out_every_piece(rng):
    interval, node = stages()
    x, p = rng.uniform(-1, 1, layout().n_variables), rng.uniform(0.5, 2.0, NP)
    defect, cost = interval.readout()(x[interval.index], p, interval.data)
    height = node.readout(["height"])(x[node.index], p, node.data)  # one output: not a list
    X, P = ca.SX.sym("x", x.size), ca.SX.sym("p", NP)
    g_ref = dense(ca.Function("direct_g", [X, P], [direct(X, P)[1]])(x, p)).ravel()
    # One column per piece: interval k's two defects are rows 2k, 2k + 1 of the direct g.
    np.testing.assert_allclose(dense(defect), g_ref[:2 * K].reshape(K, 2).T, rtol=1e-14)
    np.testing.assert_allclose(dense(height).ravel(), g_ref[2 * K:], rtol=1e-14)
    assert dense(cost).shape == (1, K)


# -- the assembled NLP -------------------------------------------------------------------------

@pytest.mark.parametrize("parallel", [1, 2])
def test_the_assembled_nlp_is_the_direct_one(rng, parallel):
    """Objective, constraints, gradient, Jacobian and Hessian gathered from the pieces equal
    casadi's derivatives of the NLP written whole, at a random point, parameters and multipliers."""
    block = BlockNLP(layout().n_variables, NP, stages(), parallel=parallel)
    assert (block.nx, block.ng, block.n_parameters) == (layout().n_variables, 2 * K + K + 1, NP)
    x, p, lam_f, lam_g = random_point(rng)
    got = assembled(block, x, p, lam_f, lam_g)
    f_ref, g_ref, grad_ref, jac_ref, hess_ref = (dense(m) for m in reference()(x, p, lam_f, lam_g))
    np.testing.assert_allclose(got["f"], f_ref.item(), rtol=1e-13)
    np.testing.assert_allclose(got["g"], g_ref.ravel(), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["grad"], grad_ref.ravel(), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["jac"], jac_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["hess"], hess_ref, rtol=1e-13, atol=1e-14)
    # Ipopt is handed the upper triangle only, and only the entries the pieces can fill.
    rows, cols = got["hess_sparsity"].get_triplet()
    assert all(r <= c for r, c in zip(rows, cols))
    u0 = NX * (K + 1)  # no piece couples two inputs, nor an input with a node it does not touch
    assert not got["hess_sparsity"].has_nz(u0, u0 + 1)
    assert not got["hess_sparsity"].has_nz(0, u0 + 2)


def test_pieces_that_share_a_variable_add_up(rng):
    """Node 2's states are the end of interval 1, the start of interval 2 and node 2 itself:
    their gradient and Hessian entries are the three pieces' own, summed."""
    block = BlockNLP(layout().n_variables, NP, stages())
    interval, node = stages()
    fi, fn = interval.functions(), node.functions()
    x, p, lam_f, lam_g = random_point(rng)
    got = assembled(block, x, p, lam_f, lam_g)
    k = 2

    def grad(f, stage, piece):
        return dense(f["grad"](x[stage.index[:, piece]], p, stage.data[:, piece])).ravel()

    expected = grad(fi, interval, k - 1)[2:4] + grad(fi, interval, k)[0:2] + grad(fn, node, k)[::-1]
    index = layout().unpack(np.arange(layout().n_variables))
    np.testing.assert_allclose(got["grad"][index["x"][k]], expected, rtol=1e-13)
    # No single piece's share is the whole: the sum is what the test checks.
    assert not np.allclose(got["grad"][index["x"][k]], grad(fn, node, k)[::-1])

    def hess(f, stage, piece, lam):
        values = f["hess"](x[stage.index[:, piece]], p, stage.data[:, piece], lam, lam_f)
        return dense(ca.DM(stage.hess.sparsity(), values))

    def upper_in_global_order(h):  # the node's local upper triangle, its states in reverse
        full = h + h.T - np.diag(np.diag(h))
        return np.triu(full[::-1, ::-1])

    def rows(piece):  # interval `piece`'s multipliers
        return lam_g[2 * piece:2 * piece + 2]

    expected = hess(fi, interval, k - 1, rows(k - 1))[2:4, 2:4] + hess(fi, interval, k, rows(k))[0:2, 0:2] \
        + upper_in_global_order(hess(fn, node, k, lam_g[2 * K + k:2 * K + k + 1]))
    a, b = index["x"][k]
    np.testing.assert_allclose(got["hess"][np.ix_([a, b], [a, b])], expected, rtol=1e-13)


def test_constraint_bounds_come_in_the_order_of_g():
    """g is stage by stage, and within a stage piece by piece (each piece's rows together):
    lbg and ubg follow it row for row."""
    block = BlockNLP(layout().n_variables, NP, stages())
    expected_lbg = np.concatenate([INTERVAL_LBG.T.ravel(), NODE_LBG.ravel()])
    expected_ubg = np.concatenate([INTERVAL_UBG.T.ravel(), NODE_UBG.ravel()])
    np.testing.assert_array_equal(block.lbg, expected_lbg)
    np.testing.assert_array_equal(block.ubg, expected_ubg)
    assert block.lbg[:4].tolist() == [-1.0, -11.0, -2.0, -12.0]  # interval 0's two rows, then interval 1's
    lbg, ubg = block.bounds()
    np.testing.assert_array_equal(lbg, expected_lbg)
    np.testing.assert_array_equal(ubg, expected_ubg)


# -- budgets -----------------------------------------------------------------------------------

def test_budget_rows_are_the_objective_at_their_own_weights(rng):
    """Two budget rows after the stages' rows: each is the whole objective with the cost weights
    replaced by its own (p's last entries), and its Jacobian row and Hessian share are exact."""
    block = BlockNLP(layout().n_variables, NP, stages(), budget_rows=2, weights=WEIGHTS)
    assert block.ng == 2 * K + K + 1 + 2 and block.n_parameters == NP + 2 * len(WEIGHTS)
    x, p, lam_f, lam_g = random_point(rng, n_budgets=2)
    got = assembled(block, x, p, lam_f, lam_g)
    f_ref, g_ref, grad_ref, jac_ref, hess_ref = (dense(m) for m in reference(2)(x, p, lam_f, lam_g))
    np.testing.assert_allclose(got["f"], f_ref.item(), rtol=1e-13)
    np.testing.assert_allclose(got["g"], g_ref.ravel(), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["grad"], grad_ref.ravel(), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["jac"], jac_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["hess"], hess_ref, rtol=1e-12, atol=1e-13)
    # With its weights equal to the NLP's own, a budget is the objective itself.
    same = np.concatenate([p[:NP], p[WEIGHTS], p[NP + 2:]])
    assert assembled(block, x, same, lam_f, lam_g)["g"][2 * K + K + 1] == pytest.approx(got["f"], rel=1e-14)


def test_budget_bounds_are_given_per_solve():
    block = BlockNLP(layout().n_variables, NP, stages(), budget_rows=2, weights=WEIGHTS)
    lbg, ubg = block.bounds([3.0, np.inf])
    n_rows = 2 * K + K + 1
    np.testing.assert_array_equal(lbg[n_rows:], [-np.inf, -np.inf])
    np.testing.assert_array_equal(ubg[n_rows:], [3.0, np.inf])
    np.testing.assert_array_equal(ubg[:n_rows], np.concatenate([INTERVAL_UBG.T.ravel(), NODE_UBG.ravel()]))
    assert np.isinf(block.ubg[n_rows]), "a solve's limits must not stick to the NLP"
    with pytest.raises(ValueError, match="2 budget"):
        block.bounds([3.0])
    with pytest.raises(ValueError, match="numbers or inf"):
        block.bounds([3.0, np.nan])


def test_budgets_need_costs_linear_in_their_weights():
    with pytest.raises(ValueError, match="indices of the cost weights"):
        BlockNLP(layout().n_variables, NP, stages(), budget_rows=1)

    def quadratic(x0, x1, u, tau, w_u, w_x):
        return w_u**2 * u**2 + w_x * x0[0]

    def offset(x0, x1, u, tau, w_u, w_x):  # not zero at zero weights
        return w_u * u**2 + x0[0]

    for kind in (dict(interval_cost=quadratic), dict(interval_cost=offset)):
        with pytest.raises(ValueError, match="stage 'interval': budgets need costs linear"):
            BlockNLP(layout().n_variables, NP, stages(**kind), budget_rows=1, weights=WEIGHTS)
    # Without budgets the same stages build: only a budget needs the linearity.
    BlockNLP(layout().n_variables, NP, stages(interval_cost=quadratic))


def test_budgets_need_constraints_free_of_weights():
    p = ca.SX.sym("p", NP)
    x = ca.SX.sym("x", NX)
    index = layout().unpack(np.arange(layout().n_variables))["x"].T
    node = Stage(name="node", z=x, p=p, d=ca.SX.sym("d"), g=p[1] * x[0], c=p[1] * x[1] ** 2, index=index,
                 data=np.zeros((1, K + 1)), lbg=np.zeros((1, K + 1)), ubg=np.zeros((1, K + 1)), outputs={})
    with pytest.raises(ValueError, match="constraints without them"):
        BlockNLP(layout().n_variables, NP, [node], budget_rows=1, weights=WEIGHTS)
