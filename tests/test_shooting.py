"""Direct multiple shooting beyond the contract suite: its sub-steps, its integrators (ERK4 and
Radau IIA) and the faithfulness of its plans."""

from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import fidelity
from ocp.assembly import threads
from ocp.humanoid import humanoid_task
from ocp.inputs import Guess
from ocp.problem import Problem
from ocp.transcriptions import MultipleShooting, transcription


def test_substeps_settle_from_the_longest_interval():
    task = humanoid_task("supine_to_standing")  # 100 intervals of 50 ms
    rk4 = MultipleShooting(integrator="rk4")
    assert Problem(task, robot.humanoid(), transcription=rk4).scheme.substeps == 63  # 50 / 0.8 ms, rounded up
    assert MultipleShooting(integrator="radau").for_task(task).substeps == 1  # one 50 ms step is accurate enough
    uneven = task.with_options(N=3, grid=(0.0, 0.1, 0.5, 1.0))  # the longest interval is 2.5 s
    assert MultipleShooting(max_step=0.01).for_task(uneven).substeps == 250
    assert MultipleShooting(substeps=7).for_task(uneven).substeps == 7  # given ones are kept


def test_a_longer_horizon_than_built_for_is_refused():
    task = humanoid_task("standing_to_supine").with_options(N=10)
    settled = MultipleShooting(max_step=0.05, integrator="rk4").for_task(task)
    settled.check(task)
    with pytest.raises(ValueError, match="T = 6 s gives Runge-Kutta steps of 60 ms, longer than max_step = 50 ms"):
        settled.check(task.with_options(T=6.0))
    MultipleShooting(substeps=1).check(task.with_options(T=6.0))  # the user's own choice is not second-guessed


@pytest.mark.parametrize("options, message", [
    ({"substeps": 0}, "substeps must be a positive integer"),
    ({"substeps": 2.5}, "substeps must be a positive integer"),
    ({"substeps": True}, "substeps must be a positive integer"),
    ({"max_step": float("nan")}, "max_step must be a positive time"),
    ({"max_step": -1e-3}, "max_step must be a positive time"),
    ({"steps": 3}, "transcription 'multiple_shooting': .*steps"),
    ({"integrator": "euler"}, "unknown integrator 'euler'; choose one of rk4, radau"),
    ({"split_tol": 0.0}, "split_tol must be a positive angle in rad or None"),
    ({"split_tol": float("nan")}, "split_tol must be a positive angle in rad or None"),
    ({"split_tol": True}, "split_tol must be a positive angle in rad or None"),
    ({"integrator": "rk4", "split_tol": 1e-3}, "for the radau integrator; got 0.001 for rk4"),
])
def test_bad_options_are_named(options, message):
    with pytest.raises(ValueError, match=message):
        transcription("multiple_shooting", **options)


def test_the_substeps_and_the_integrator_are_part_of_the_structure(pendulum):
    model, task = pendulum
    two, three, rk4 = (Problem(task, model=model, transcription=scheme, compiled=False)
                       for scheme in (MultipleShooting(substeps=2), MultipleShooting(substeps=3),
                                      MultipleShooting(substeps=2, integrator="rk4")))
    assert len({two._key(False), three._key(False), rk4._key(False)}) == 3
    assert two.nlp(False) is not three.nlp(False) and two.nlp(False) is not rk4.nlp(False)


def _interval_stage(model, task, substeps, integrator):
    problem = Problem(task, model=model, transcription=MultipleShooting(substeps=substeps, integrator=integrator),
                      compiled=False)
    nlp = problem.nlp(pseudo_static=False)
    stage = next(s for s in nlp.stages if s.name == "interval")
    return stage, nlp.form.spec.pack(nlp.form.parameter_values(task, problem.scheme.parameter_values(task)))


def _interval(model, task, substeps, integrator="rk4"):
    """(q0, v0, u) -> the interval's end state by the scheme's own continuity constraint."""
    stage, p = _interval_stage(model, task, substeps, integrator)
    fn = stage.readout(["continuity"])  # Newton's solution first for an implicit integrator
    nq = model.nq

    def end(q0, v0, u):
        z = np.concatenate([q0, np.zeros(nq), v0, np.zeros(nq), u, np.zeros(stage.z.numel() - 5 * nq)])
        return -np.array(fn(z, p, [0.0, 1.0]))[:, 0]  # x1 - F(x0, u) with x1 = 0

    return end


def test_an_implicit_stages_library_is_keyed_by_its_serialized_functions(pendulum):
    """A fingerprint stands for Functions a plain Stage derives; an implicit stage derives its own."""
    implicit, _ = _interval_stage(*pendulum, 1, "radau")
    explicit, _ = _interval_stage(*pendulum, 1, "rk4")
    assert implicit.fingerprint() is None and explicit.fingerprint() is not None


def test_the_interval_is_classical_rk4_on_the_forward_dynamics(pendulum, rng):
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    dt, n = task.T / task.N, 3
    f = lambda x: np.concatenate([x[2:], np.array(model.forward_dynamics(x[:2], x[2:], u)).ravel()])  # noqa: E731
    x, h = np.concatenate([q0, v0]), dt / n
    for _ in range(n):  # written out here, independently of the scheme
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(_interval(model, task, n)(q0, v0, u), x, rtol=1e-12, atol=1e-12)


def test_the_integrator_error_falls_as_the_fourth_power_of_the_step(pendulum, rng):
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    exact = _interval(model, task, 256)(q0, v0, u)
    coarse, fine = (np.abs(_interval(model, task, n)(q0, v0, u) - exact).max() for n in (2, 4))
    assert 10 < coarse / fine < 22  # 2^4 = 16 for a fourth-order method


# The 3-stage Radau IIA tableau (Hairer and Wanner, Table IV.5.6), written out independently of
# the scheme's own construction from the Radau points.
SQRT6 = np.sqrt(6.0)
RADAU_A = np.array([[(88 - 7 * SQRT6) / 360, (296 - 169 * SQRT6) / 1800, (-2 + 3 * SQRT6) / 225],
                    [(296 + 169 * SQRT6) / 1800, (88 + 7 * SQRT6) / 360, (-2 - 3 * SQRT6) / 225],
                    [(16 - SQRT6) / 36, (16 + SQRT6) / 36, 1 / 9]])


def test_the_interval_is_radau_iia_on_the_forward_dynamics(pendulum, rng):
    """Two Radau IIA steps in the first-order form X_r = x + h sum_j A_rj f(X_j), solved here by
    numpy's Newton iteration with a finite-difference Jacobian; the step ends at X_3."""
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    dt, n = task.T / task.N, 2
    f = lambda x: np.concatenate([x[2:], np.array(model.forward_dynamics(x[:2], x[2:], u)).ravel()])  # noqa: E731

    def stage_equations(X, x, h):
        stages = X.reshape(3, 4)
        slopes = np.array([f(stage) for stage in stages])
        return (stages - x - h * RADAU_A @ slopes).ravel()

    x, h = np.concatenate([q0, v0]), dt / n
    for _ in range(n):
        X = np.tile(x, 3)
        for _ in range(20):
            residual = stage_equations(X, x, h)
            jacobian = np.column_stack([(stage_equations(X + e, x, h) - stage_equations(X - e, x, h)) / 2e-7
                                        for e in 1e-7 * np.eye(12)])
            X = X - np.linalg.solve(jacobian, residual)
        x = X[-4:]
    np.testing.assert_allclose(_interval(model, task, n, "radau")(q0, v0, u), x, rtol=1e-10, atol=1e-10)


def test_radau_error_falls_as_the_fifth_power_of_the_step(pendulum, rng):
    model, task = pendulum
    q0, v0, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
    exact = _interval(model, task, 256)(q0, v0, u)  # RK4's error there is below 1e-13
    coarse, fine = (np.abs(_interval(model, task, n, "radau")(q0, v0, u) - exact).max() for n in (2, 4))
    assert 24 < coarse / fine < 40  # 2^5 = 32 for the 3-stage Radau IIA method (order 5)


def test_radau_errors_are_each_intervals_radau_steps_against_cvodes(pendulum):
    """fidelity.radau_errors (casadi's collocation integrator) against the scheme's own Radau IIA
    intervals (their continuity constraint) and CVODES, from each interval's start on the midpoint
    rule's plan; two steps per interval are far closer than one."""
    model, task = pendulum
    plan = Problem(task, model).solve(pseudo_static=False)
    assert MultipleShooting(integrator="rk4").split_tol is None  # RK4's steps are set by stability
    sim = fidelity.simulator(model, ())
    dt = task.T / task.N
    errors = {}
    for steps in (1, 2):
        errors[steps] = fidelity.radau_errors(plan, model, steps=steps)
        ours = _interval(model, task, steps, "radau")
        for i in range(task.N):
            cvodes = sim.run(np.concatenate([plan.q[i], plan.v[i]]), np.concatenate([plan.u[i], plan.u[i], np.array(
                [task.contact.values()[k] for k in robot.contact.ContactModel.names()]), [dt]]))
            assert errors[steps][i] == pytest.approx(np.abs(ours(plan.q[i], plan.v[i], plan.u[i])[:2] - cvodes[:2]).max(),
                                                     rel=1e-6, abs=1e-9)  # Newton and CVODES tolerances
    assert errors[2].max() < errors[1].max() / 10
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        fidelity.radau_errors(plan, model, steps=0)


@pytest.mark.solve
def test_ocp_solve_halves_the_intervals_whose_radau_step_misses_cvodes(pendulum):
    """With split_tol at the median of the errors of the scheme's Radau steps (2 per interval of
    67 ms) on the midpoint rule's plan, about half the intervals are halved before the shooting's
    dynamic phase: exactly those above it, each at its middle; the plan is solved on that grid.
    split_tol=None keeps the task's grid."""
    import ocp

    model, task = pendulum
    plan = Problem(task, model).solve(pseudo_static=False)
    steps = Problem(task, model, transcription=MultipleShooting()).scheme.substeps
    errors = fidelity.radau_errors(plan, model, steps=steps)
    tol = float(np.median(errors))
    over = np.flatnonzero(errors > tol)
    assert 0 < over.size < task.N
    result = ocp.solve(task, model=model, transcription=MultipleShooting(split_tol=tol), pseudo_static=False,
                       fidelity=False)
    assert result.success and result.options["halved"] == {"tol": tol, "intervals": task.N, "halved": over.size,
                                                           "largest_error": pytest.approx(errors.max())}
    expected = np.sort(np.concatenate([plan.t, 0.5 * (plan.t[over] + plan.t[over + 1])]))
    np.testing.assert_allclose(result.t, expected, atol=1e-12)
    assert result.options["N"] == task.N + over.size
    assert f"on {task.N + over.size} intervals ({over.size} of {task.N} halved)" in result.summary()
    kept = ocp.solve(task, model=model, transcription=MultipleShooting(split_tol=None), pseudo_static=False,
                     fidelity=False)
    assert kept.success and "halved" not in kept.options and len(kept.t) == task.N + 1


def _dense(sparsity, nonzeros):
    return np.array(ca.densify(ca.DM(sparsity, np.asarray(nonzeros).ravel())))


def _at(fns, name, z, p, d, *rest):
    """An implicit stage's Function ``name`` at z: its unknowns solved first, as BlockNLP does."""
    return fns[name](fns["unknowns"](z, p, d), z, p, d, *rest)


def test_radau_derivatives_match_finite_differences(models, rng):
    """The implicit function theorem's gradient, Jacobian and Lagrangian Hessian of a humanoid
    interval (two steps, the stiff contact law on the hand) against central differences of the
    interval's own values and first derivatives."""
    task = humanoid_task("supine_to_standing").with_options(N=100)
    stage, p = _interval_stage(models["closed_form"], task, 2, "radau")
    fns = stage.solving(stage.functions())
    nq = 5
    z = np.zeros(stage.z.numel())
    z[:nq] = np.asarray(task.start) + 0.05 * rng.standard_normal(nq)
    z[nq:2 * nq] = z[:nq] + 0.01 * rng.standard_normal(nq)
    z[2 * nq:4 * nq] = 0.3 * rng.standard_normal(2 * nq)
    z[4 * nq:5 * nq] = 20 * rng.standard_normal(nq)
    z[5 * nq:] = 100 * rng.standard_normal(z.size - 5 * nq)
    d = [0.3, 1.0]
    lam, sigma = rng.standard_normal(stage.g.numel()), 0.7

    def values(x):
        g, c = _at(fns, "eval", x, p, d)
        return np.array(g).ravel(), float(c)

    def lagrangian_gradient(x):
        grad = np.array(_at(fns, "grad", x, p, d)).ravel()
        return sigma * grad + _dense(stage.jac.sparsity(), _at(fns, "jac", x, p, d)).T @ lam

    eps = 1e-6 * np.maximum(1.0, np.abs(z))
    fd_jac, fd_grad, fd_hess = (np.zeros((stage.g.numel(), z.size)), np.zeros(z.size), np.zeros((z.size, z.size)))
    for i in range(z.size):
        e = np.zeros(z.size)
        e[i] = eps[i]
        (gp, cp), (gm, cm) = values(z + e), values(z - e)
        fd_jac[:, i], fd_grad[i] = (gp - gm) / (2 * eps[i]), (cp - cm) / (2 * eps[i])
        fd_hess[:, i] = (lagrangian_gradient(z + e) - lagrangian_gradient(z - e)) / (2 * eps[i])
    jac = _dense(stage.jac.sparsity(), _at(fns, "jac", z, p, d))
    grad = np.array(_at(fns, "grad", z, p, d)).ravel()
    hess = _dense(stage.hess.sparsity(), _at(fns, "hess", z, p, d, lam, sigma))
    np.testing.assert_allclose(jac, fd_jac, rtol=1e-5, atol=1e-5 * np.abs(jac).max())
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-5, atol=1e-5 * np.abs(grad).max())
    np.testing.assert_allclose(hess, np.triu(fd_hess), rtol=1e-4, atol=1e-5 * np.abs(hess).max())


def test_an_interval_whose_stages_newton_cannot_solve_is_nan_not_an_error(models, capfd):
    """Ipopt cuts its step back at a NaN as after an evaluation error; casadi's own error would
    print every input of every Function around the rootfinder."""
    task = humanoid_task("supine_to_standing").with_options(N=5)  # one Radau step of a second
    stage, p = _interval_stage(models["closed_form"], task, 1, "radau")
    fns = stage.solving(stage.functions())
    z = np.zeros(stage.z.numel())
    z[:5] = z[5:10] = np.asarray(task.start)
    g, _ = _at(fns, "eval", z, p, [0.0, 1.0])
    assert np.isfinite(np.array(g)).all()  # at rest: solved
    z[20:25] = 1e9  # torques no step of a second survives
    g, c = _at(fns, "eval", z, p, [0.0, 1.0])
    assert np.isnan(np.array(g)[:10]).all() and np.isnan(float(c))  # the continuity rows read the stages
    assert "Input 0" not in capfd.readouterr().err


def test_the_nlp_solves_for_an_implicit_stages_unknowns_once_per_point(pendulum, rng):
    """Ipopt evaluates f, g, their derivatives and the Hessian at one point in turn: the stages'
    Newton solve runs once there (and again at a new point), and every value is the one a fresh
    solve gives."""
    model, task = pendulum
    problem = Problem(task, model=model, transcription=MultipleShooting(substeps=1, integrator="radau"),
                      compiled=False)
    nlp = problem.nlp(pseudo_static=False)
    block = nlp.block
    remembered = next(r for r in block._remembered if r is not None)
    calls = []
    solve = remembered.function
    remembered.function = lambda *args: calls.append(1) or solve(*args)
    try:
        _count_the_solves(problem, nlp, remembered, calls, rng)
    finally:  # the NLP stays in the process's cache
        remembered.function = solve


def _count_the_solves(problem, nlp, remembered, calls, rng):
    block = nlp.block
    p = problem.numbers()["p"]
    x = problem.initial_point() + 0.01 * rng.standard_normal(nlp.layout.n_variables)
    lam_g = rng.standard_normal(block.ng)
    fns = block.options

    def everything(x):
        return [np.array(v) for v in (*fns["grad_f"](x, p), *fns["jac_g"](x, p), fns["hess_lag"](x, p, 1.0, lam_g))]

    first = everything(x)
    assert len(calls) == 1
    assert all(np.array_equal(a, b) for a, b in zip(everything(x), first)) and len(calls) == 1
    moved = x + 1e-3
    other = everything(moved)
    assert len(calls) == 2 and not np.array_equal(other[1], first[1])
    remembered.last = None  # forgotten: solved afresh, the same numbers
    assert all(np.array_equal(a, b) for a, b in zip(everything(moved), other)) and len(calls) == 3


def test_an_interval_runs_newtons_method_once(pendulum):
    """The unknowns' Function calls the rootfinder once and has no branch: casadi's
    short-circuiting if_else (NaN where unsolved) ran Newton's method a second time in its branch."""
    model, task = pendulum
    problem = Problem(task, model=model, transcription=MultipleShooting(substeps=1, integrator="radau"),
                      compiled=False)
    unknowns = problem.nlp(False).block.functions["interval"]["unknowns"]
    called = [unknowns.instruction_MX(i).which_function().class_name() for i in range(unknowns.n_instructions())
              if unknowns.instruction_id(i) == ca.OP_CALL]
    assert called.count("Newton") == 1 and "Switch" not in called, called


def test_a_solve_through_unsolved_intervals_prints_no_nan_warnings(pendulum, capfd):
    """Where Newton's method finds no stages the interval is NaN by design: Ipopt backs off, and
    casadi's evaluation warnings would read as a failure."""
    model, task = pendulum
    problem = Problem(task, model=model, transcription=MultipleShooting(substeps=1, integrator="radau"),
                      compiled=False, ipopt={"max_iter": 3})
    blocks = problem.solve(pseudo_static=False).blocks()
    blocks["u"] = np.full_like(blocks["u"], 1e9)  # torques no step of a second survives
    capfd.readouterr()
    result = problem.solve(guess=Guess(blocks=blocks), pseudo_static=False)
    assert not result.success and result.status == "Invalid_Number_Detected"
    assert "NaN detected" not in "".join(capfd.readouterr())


def test_an_implicit_stages_pieces_run_on_every_core_by_default_with_the_serial_numbers(pendulum, rng):
    """parallel=None threads the implicit intervals (their Newton solves) and nothing else; the
    values are the serial ones."""
    model, task = pendulum
    scheme = MultipleShooting(substeps=1, integrator="radau")
    problems = {n: Problem(task, model=model, transcription=scheme, compiled=False, parallel=n) for n in (None, 1)}
    built = {n: problem.nlp(False) for n, problem in problems.items()}
    hidden = {n: next(r for r in nlp.block._remembered if r is not None).function for n, nlp in built.items()}
    assert hidden[None].class_name() == ("ThreadMap" if threads() > 1 else "Map") and hidden[1].class_name() == "Map"
    assert built[None].block.threads == {"interval": threads(), "node": 1}
    assert set(Problem(task, model=model, compiled=False).nlp(False).block.threads.values()) == {1}  # the midpoint rule's
    x = problems[1].initial_point()
    x = x + 0.01 * rng.standard_normal(x.size)
    p = problems[1].numbers()["p"]
    lam_g = rng.standard_normal(built[1].block.ng)
    values = {n: [np.array(v) for v in (*nlp.block.options["jac_g"](x, p), nlp.block.options["hess_lag"](x, p, 1.0, lam_g))]
              for n, nlp in built.items()}
    assert all(np.array_equal(a, b) for a, b in zip(values[None], values[1]))
    with pytest.raises(ValueError, match="parallel must be a number of threads"):
        Problem(task, model=model, transcription=scheme, parallel=0)


@pytest.mark.solve
def test_ocp_solve_starts_the_shooting_from_the_midpoint_rules_solution(pendulum):
    """Its dynamic phase starts from the midpoint rule's dynamic solution, whose phases lead the
    Result's; without the start (start_scheme=None) the same optimum, from the linear guess."""
    import ocp

    model, task = pendulum
    scheme = MultipleShooting(integrator="radau")
    started = ocp.solve(task, model=model, transcription=scheme, pseudo_static=False, fidelity=False)
    assert started.success and started.options["scheme_start"] == "midpoint"
    assert [ph.name for ph in started.phases] == ["midpoint_dynamic", "dynamic"]
    midpoint = Problem(task, model).solve(pseudo_static=False)
    assert started.phases[0].iterations == midpoint.phases[0].iterations
    plain = ocp.solve(task, model=model, transcription=scheme, pseudo_static=False, fidelity=False, start_scheme=None)
    assert [ph.name for ph in plain.phases] == ["dynamic"] and "scheme_start" not in plain.options
    assert plain.success and started.total_cost == pytest.approx(plain.total_cost, rel=1e-6)
    with pytest.raises(ValueError, match="start_scheme"):
        ocp.solve(task, model=model, transcription=scheme, pseudo_static=False, start_scheme="midpoint", coarse=10)
    with pytest.raises(ValueError, match="names no scheme"):
        ocp.strategies.coarse.scheme_start(Problem(task, model), pseudo_static=False)


@pytest.mark.solve
@pytest.mark.parametrize("integrator, faithful", [("rk4", 1e-6), ("radau", 1e-4)])
def test_its_plans_are_what_the_dynamics_produce(pendulum, integrator, faithful):
    """The plan re-integrates (CVODES, ocp.fidelity) within a micro-radian with RK4's 84 steps per
    interval, within 0.1 mrad with Radau IIA's 2, where the midpoint rule's plan on the same grid
    is off by more than a milliradian. All swing up with the same torque and velocity costs; the
    shooting's acceleration cost integrates the true |a|^2 along each interval, which is never
    below the midpoint rule's |dv / dt|^2 of the interval's mean acceleration (Jensen), and here it
    is well above it (0.46 against 0.17)."""
    model, task = pendulum
    scheme = MultipleShooting(integrator=integrator)
    shooting = Problem(task, model, transcription=scheme).solve(pseudo_static=False)
    midpoint = Problem(task, model).solve(pseudo_static=False)
    assert shooting.success and midpoint.success
    assert fidelity.check(shooting, model)["max_angle_error"] < faithful
    assert fidelity.check(midpoint, model)["max_angle_error"] > 1e-3
    for term in ("L_u", "L_qd"):
        assert shooting.costs[term] == pytest.approx(midpoint.costs[term], rel=0.03)
    assert shooting.costs["L_qdd"] > midpoint.costs["L_qdd"]
    loaded_scheme = shooting.transcription  # rebuilt from the Result's options
    assert loaded_scheme.integrator == integrator
    assert loaded_scheme.substeps == Problem(task, model=model, transcription=scheme).scheme.substeps


@pytest.mark.parametrize("option, value", [("--substeps", "8"), ("--integrator", "rk4"), ("--split-tol", "1e-3")])
def test_shooting_options_without_multiple_shooting_are_bad_input(tmp_path, option, value):
    out = subprocess.run([sys.executable, "-m", "ocp.cli", "solve", "standing_to_supine", option, value,
                          "--out", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert f"{option} applies to --transcription multiple_shooting, not midpoint" in out.stderr
    assert not (tmp_path / "x").exists()


def test_path_constraints_can_hold_at_every_substep():
    """With ``path_at_substeps`` the foot constraint (5 rows) holds at the start of each of the
    2 inner sub-steps too: 10 more rows per interval, at the integrator's own states."""
    task = humanoid_task("standing_to_supine").with_options(N=4)
    nlps = [Problem(task, robot.humanoid(), transcription=MultipleShooting(substeps=3, path_at_substeps=flag, integrator="rk4"),
                    compiled=False).nlp(False)
            for flag in (False, True)]
    rows = [next(s for s in nlp.stages if s.name == "interval").outputs for nlp in nlps]
    assert "foot@substeps" not in rows[0] and rows[1]["foot@substeps"].numel() == 2 * rows[1]["foot"].numel() == 10
    assert nlps[1].block.ng - nlps[0].block.ng == 4 * 10
