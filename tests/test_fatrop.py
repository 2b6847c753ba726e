"""FATROP on the stage-wise form: the same NLP as the block one, and the same optimum as Ipopt's."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import Problem
from ocp.fatrop import NoStagewiseForm
from ocp.humanoid import humanoid_task


def _dense(matrix) -> np.ndarray:
    return np.array(ca.densify(ca.DM(matrix)))


def _symmetric(upper) -> np.ndarray:
    H = _dense(upper)
    return H + H.T - np.diag(np.diag(H))


@pytest.mark.parametrize("transcription", ["midpoint", "multibody"])
@pytest.mark.parametrize("contacts", ["augmented", "embedded"])
def test_the_stagewise_form_has_the_block_nlps_values_and_derivatives(models, rng, transcription, contacts):
    problem = Problem(humanoid_task("supine_to_standing").with_options(N=6), models["pinocchio"],
                      transcription=transcription, contacts=contacts)
    nlp = problem.nlp(pseudo_static=False)
    form = nlp.stagewise()
    n, ny = nlp.layout.n_variables, form.block.nx
    # y = P x: each block variable at its place, each copy of a next state equal to that state.
    P = np.zeros((ny, n))
    P[form.y_of_x, np.arange(n)] = 1.0
    P[form.copies.ravel(), form.copied.ravel()] = 1.0
    assert np.array_equal(form.variables(np.arange(n, dtype=float)), P @ np.arange(n))
    assert form.dims["N"] == 6 and sum(form.dims["nx"]) + sum(form.dims["nu"]) == ny

    x = problem.initial_point(pseudo_static=False) + 0.05 * rng.standard_normal(n)
    p = problem.numbers(pseudo_static=False)["p"]
    y = form.variables(x)
    block, staged = nlp.block.options, form.block.options
    f_x, grad_x = (np.array(v).ravel() for v in block["grad_f"](x, p))
    f_y, grad_y = (np.array(v).ravel() for v in staged["grad_f"](y, p))
    assert f_y == pytest.approx(f_x, rel=1e-12)
    assert np.allclose(P.T @ grad_y, grad_x, rtol=1e-10, atol=1e-9)

    g_x, J_x = block["jac_g"](x, p)
    g_y, J_y = staged["jac_g"](y, p)
    assert np.array_equal(form.block_rows(g_y), np.array(g_x).ravel())
    rows = np.empty(form.block.ng, dtype=int)
    rows[form.block.row_order] = np.arange(form.block.ng)  # FATROP's row of each stage row
    J = _dense(J_y)[rows[:nlp.block.ng]]
    assert np.allclose(J @ P, _dense(J_x), rtol=1e-10, atol=1e-9)
    gaps = _dense(J_y)[rows[nlp.block.ng:]] @ P  # x_{k+1} - copy_k vanishes wherever y = P x
    assert gaps.shape[0] == 6 * form.dims["nx"][0] and not gaps.any()

    lam = rng.standard_normal(nlp.block.ng)
    stage_lam = np.concatenate([lam, rng.standard_normal(form.block.ng - nlp.block.ng)])
    H_x = _symmetric(block["hess_lag"](x, p, 0.7, lam))
    H_y = _symmetric(staged["hess_lag"](y, p, 0.7, stage_lam[form.block.row_order]))
    assert np.allclose(P.T @ H_y @ P, H_x, rtol=1e-9, atol=1e-6 * np.abs(H_x).max())
    # FATROP drops every Hessian entry outside a stage's (x_k, u_k): there must be none.
    width = form.dims["nx"][0] + form.dims["nu"][0]
    stage = np.minimum(np.arange(ny) // width, 6)
    outside = (stage[:, None] != stage[None, :]) & (H_y != 0)
    assert not outside.any()


def test_the_convexified_hessian_clips_each_stages_block_and_nothing_else(models, rng):
    problem = Problem(humanoid_task("prone_to_standing").with_options(N=5), models["pinocchio"])
    nlp = problem.nlp(pseudo_static=False)
    form = nlp.stagewise()
    n, ny = nlp.layout.n_variables, form.block.nx
    y = form.variables(problem.initial_point(pseudo_static=False) + 0.05 * rng.standard_normal(n))
    p = problem.numbers(pseudo_static=False)["p"]
    lam = 100.0 * rng.standard_normal(form.block.ng)  # large multipliers: indefinite blocks
    margin = 1e-3
    exact = _symmetric(form.block.options["hess_lag"](y, p, 1.0, lam))
    form.solver("convexified", {"convexify_margin": margin})
    clipped = _dense(form.convexified[margin](y, p, 1.0, lam))

    widths = [a + b for a, b in zip(form.dims["nx"], form.dims["nu"])]
    starts = np.concatenate([[0], np.cumsum(widths)])
    inside = np.zeros((ny, ny), dtype=bool)
    indefinite = 0
    for a, b in zip(starts[:-1], starts[1:]):
        inside[a:b, a:b] = True
        eigenvalues, vectors = np.linalg.eigh(exact[a:b, a:b])
        indefinite += eigenvalues.min() < 0
        reference = vectors @ np.diag(np.maximum(eigenvalues, margin)) @ vectors.T
        assert np.allclose(clipped[a:b, a:b], reference, rtol=1e-10, atol=1e-9 * np.abs(reference).max())
        assert np.linalg.eigvalsh(clipped[a:b, a:b]).min() > margin * (1 - 1e-6)
    assert indefinite > 0, "the test needs an indefinite block to clip"
    assert not clipped[~inside].any() and not exact[~inside].any()


@pytest.fixture(scope="module")
def swing_up(pendulum):
    model, task = pendulum
    solved = {solver: Problem(task, model, solver=solver).solve(pseudo_static=False) for solver in ("ipopt", "fatrop")}
    solved["convexified"] = Problem(task, model, solver="fatrop", fatrop={"convexify_margin": 1e-6}).solve(
        pseudo_static=False)
    return solved


def test_fatrop_reaches_ipopts_optimum_with_its_multipliers(swing_up):
    ipopt, fatrop = swing_up["ipopt"], swing_up["fatrop"]
    assert ipopt.success and fatrop.success, fatrop.phases
    assert fatrop.options["solver"] == "fatrop" and "fatrop" in fatrop.options and "ipopt" not in fatrop.options
    assert fatrop.phases[0].status == "Solve_Succeeded"
    assert sum(fatrop.costs.values()) == pytest.approx(sum(ipopt.costs.values()), rel=1e-7)
    assert np.allclose(fatrop.q, ipopt.q, atol=1e-5) and np.allclose(fatrop.u, ipopt.u, atol=1e-4)
    # The multipliers come back in the block NLP's rows (a closed loop's warm start reads them).
    lam_i, lam_f = ipopt.iterate["lam_g"], fatrop.iterate["lam_g"]
    assert lam_f.shape == lam_i.shape and np.abs(lam_f - lam_i).max() <= 1e-4 * np.abs(lam_i).max()


def test_fatrop_on_convexified_blocks_reaches_the_same_optimum_more_slowly(swing_up):
    # Clipped blocks are a different Hessian wherever a block was indefinite: the steps stay
    # descent steps, and converge, but linearly (BENCHMARKS.md, "solvers-convexified").
    ipopt, convexified = swing_up["ipopt"], swing_up["convexified"]
    assert convexified.options["fatrop"]["convexify_margin"] == 1e-6
    assert convexified.phases[0].iterations > ipopt.phases[0].iterations
    assert sum(convexified.costs.values()) == pytest.approx(sum(ipopt.costs.values()), rel=1e-8)
    assert np.allclose(convexified.q, ipopt.q, atol=1e-4)


def test_fatrop_is_refused_where_it_cannot_run(models, pendulum):
    model, task = pendulum
    with pytest.raises(ValueError, match="unknown solver 'snopt'; choose one of ipopt, fatrop"):
        Problem(task, model, solver="snopt")
    with pytest.raises(ValueError, match="FATROP takes no budget rows"):
        Problem(task, model, solver="fatrop", budget_rows=1)
    with pytest.raises(ValueError, match="convexify_margin must be positive"):
        Problem(task, model, solver="fatrop", fatrop={"convexify_margin": 0.0})
    with pytest.raises(ValueError, match="convexify_margin must be positive"):
        Problem(task, model, solver="fatrop", fatrop={"convexify_margin": True})
    with pytest.raises(ValueError, match="FATROP option 'tol' must be a finite number"):
        Problem(task, model, solver="fatrop", fatrop={"tol": float("nan")})
    with pytest.raises(ValueError, match="warm_start starts the dynamic phase from multipliers"):
        Problem(task, model, solver="fatrop").solve(warm_start=True)
    # Hermite-Simpson's torques are piecewise linear: a node reads its interval's torque.
    hermite = Problem(task, model, solver="fatrop", transcription="hermite_simpson")
    with pytest.raises(NoStagewiseForm, match="the hermite_simpson transcription has no stage-wise form"):
        hermite.solve(pseudo_static=False)


def test_a_fatrop_solve_past_its_wall_time_stops_and_says_so(pendulum):
    model, task = pendulum
    result = Problem(task, model, solver="fatrop", fatrop={"max_wall_time": 0.0}).solve(pseudo_static=False)
    assert result.phases[0].status == "Maximum_WallTime_Exceeded" and not result.success
    assert "Maximum_WallTime_Exceeded" in result.failure
    # a solve's own time limit arms the same guard, the shorter of the two
    roomy = Problem(task, model, solver="fatrop", fatrop={"max_wall_time": 0.0}).solve(pseudo_static=False,
                                                                                       time_limit=600.0)
    assert roomy.phases[0].status == "Maximum_WallTime_Exceeded"


@pytest.mark.solve
def test_getup_solve_with_fatrop_writes_its_result(tmp_path):
    import subprocess
    import sys

    from ocp.result import Result

    out = tmp_path / "out"
    solved = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", str(robot.EXAMPLES / "acrobot.toml"),
                             "--solver", "fatrop", "--quiet", "--no-figures", "--out", str(out)],
                            capture_output=True, text=True, timeout=600)
    assert solved.returncode == 0, solved.stderr
    assert solved.stdout.startswith("acrobot_swing_up [pinocchio, augmented, minimal, D, fatrop]: success")
    result = Result.load(out)
    # FATROP finds a cheaper swing-up than Ipopt's (43.4 against 48.9), valid and re-integrated.
    assert result.success and result.options["solver"] == "fatrop" and result.phases[0].status == "Solve_Succeeded"
    assert sum(result.costs.values()) < 48.0 and np.isfinite(result.validation["fidelity"]["max_angle_error"])
