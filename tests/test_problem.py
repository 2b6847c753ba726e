"""A Problem built once and solved many times: named parameters, nothing rebuilt, same answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ocp
import robot
from ocp import problem as problem_module
from ocp.humanoid import Weights, humanoid_task, studies
from ocp.inputs import Boundary, Guess, Values
from ocp.parameters import ParameterSpec
from ocp.problem import Problem
from ocp.strategies.coarse import coarse_start
from robot import postures
from robot.contact import ContactModel

N = 20


@pytest.fixture(scope="module")
def task():
    return humanoid_task("standing_to_supine").with_options(N=N)


def test_parameters_are_declared_once_by_name():
    spec = ParameterSpec()
    spec.add("dt")
    spec.add("L_u.weight", 3)
    np.testing.assert_array_equal(spec.pack({"L_u.weight": [1, 2, 3], "dt": 0.5}), [0.5, 1, 2, 3])
    assert spec.unpack([0.5, 1, 2, 3])["L_u.weight"].tolist() == [1, 2, 3]
    with pytest.raises(ValueError, match="declared twice"):
        spec.add("dt")
    with pytest.raises(ValueError, match=r"missing \['dt'\]"):
        spec.pack({"L_u.weight": [1, 2, 3]})
    with pytest.raises(ValueError, match="'L_u.weight' needs 3 values, got 2"):
        spec.pack({"dt": 1.0, "L_u.weight": [1, 2]})
    with pytest.raises(ValueError, match="'dt' must be finite"):
        spec.pack({"dt": float("nan"), "L_u.weight": [1, 2, 3]})


def test_the_humanoid_problem_declares_its_parameters(models, task):
    nlp = Problem(task, models["pinocchio"]).nlp(pseudo_static=False)
    assert set(nlp.form.spec.names) == {
        "dt", "contact.F0", "contact.kappa", "contact.mu", "contact.xdot_ref", "L_u.weight", "L_qd.weight",
        "L_qdd.weight", "L_yH.weight", "foot.a01", "foot.a02", "foot.mu"}


@pytest.mark.solve
def test_new_values_rebuild_nothing_and_equal_a_fresh_build(models, task):
    problem = Problem(task, models["pinocchio"])
    problem.solve()
    built = {static: problem.nlp(static) for static in (True, False)}
    solvers = {static: dict(nlp.solvers) for static, nlp in built.items()}
    w = Weights(u=(0.2, 0.05, 0.05, 0.01, 0.01), qd=20.0, qdd=200.0, hand=300.0)
    kappa = ContactModel(kappa=3e4)
    again = problem.solve(Values(weights=w, contact=kappa, T=4.5))
    assert again.success, again.summary()
    assert all(problem.nlp(static) is nlp and nlp.solvers == solvers[static] for static, nlp in built.items())
    assert again.definition.contact == kappa and again.options["T"] == 4.5
    assert again.definition.weights["L_yH"] == 300.0

    problem_module.clear_cache()  # a fresh build, from the task with these values as its own
    fresh_problem = Problem(task.with_options(weights=w, contact=kappa, T=4.5), models["pinocchio"])
    assert not fresh_problem.is_built(False)
    fresh = fresh_problem.solve()
    assert fresh.iterations == again.iterations
    np.testing.assert_allclose(fresh.q, again.q, atol=1e-10)
    assert fresh.costs == pytest.approx(again.costs, rel=1e-10)


@pytest.mark.solve
def test_a_solution_restarts_the_solve(models, task):
    problem = Problem(task, models["pinocchio"])
    first = problem.solve()
    again = problem.solve(guess=Guess(first), pseudo_static=False)
    assert again.success and again.iterations < first.iterations / 2
    with pytest.raises(ValueError, match="Guess.blocks has 20 intervals, the problem 10"):
        Problem(task.with_options(N=10), models["pinocchio"]).solve(guess=Guess(first))


def test_structure_changes_need_a_new_problem(models, task):
    problem = Problem(task, models["pinocchio"])
    with pytest.raises(ValueError, match="has no cost term"):
        problem.solve(Values(weights={"L_jerk": 1.0}))
    with pytest.raises(ValueError, match="change the structure of task"):
        problem.task_with(Values(terms={"foot": {"joint": 2}}))  # the foot's joint is structural
    with pytest.raises(ValueError, match="term 'foot' \\(FootConstraint\\) has no parameter \\['width'\\]"):
        problem.task_with(Values(terms={"foot": {"width": 0.1}}))
    with pytest.raises(ValueError, match="has no term 'toe'"):
        problem.task_with(Values(terms={"toe": {"foot": None}}))


def test_the_solve_inputs_check_themselves(models, task):
    """Each input object names its bad field when made; a solve names a wrong kind of input."""
    with pytest.raises(ValueError, match="Values.T must be"):
        Values(T=-1.0)
    with pytest.raises(ValueError, match="Values.clock must be two finite numbers"):
        Values(clock=(0.0, float("nan")))
    with pytest.raises(ValueError, match="Values.weights must be a mapping"):
        Values(weights=3.0)
    with pytest.raises(ValueError, match="Boundary.q_lower must not hold NaN"):
        Boundary(q_lower=(0.0, float("nan")))
    with pytest.raises(ValueError, match="Boundary.goal_node must be a node number >= 1"):
        Boundary(goal_node=0)
    with pytest.raises(ValueError, match="Guess.blocks must hold the joint angles 'q'"):
        Guess(blocks={"v": np.zeros((3, 5))})
    with pytest.raises(ValueError, match="Guess.iterate must hold x, lam_x and lam_g; it lacks lam_g"):
        Guess(iterate={"x": [], "lam_x": []})
    problem = Problem(task, models["pinocchio"])
    with pytest.raises(ValueError, match="expected an ocp.Values \\(or None\\), got dict"):
        problem.solve({"weights": {"L_u": 1.0}})
    with pytest.raises(ValueError, match="model must be a robot.Model"):
        Problem(task, "pinocchio")
    # the boundary and values a solve would hand Ipopt, without solving
    numbers = problem.numbers(Values(T=4.0), Boundary(q_upper=(10.0,) * 5))
    assert set(numbers) == {"p", "lbx", "ubx", "lbg", "ubg"}
    q_upper = problem.nlp(False).layout.unpack(numbers["ubx"])["q"]
    assert np.all(q_upper[1:-1] == 10.0)  # the interior nodes take the new bounds, the ends stay fixed
    np.testing.assert_array_equal(q_upper[-1], task.goal)
    assert problem.initial_point().shape == (problem.nlp(True).layout.n_variables,)


@pytest.mark.solve
def test_a_time_limit_bounds_the_whole_solve_and_says_so(models, task):
    """A limit the pseudo-static phase uses up ends the solve there; a limit past its end leaves
    the dynamic phase what is left; neither keeps a solver per limit."""
    problem = Problem(task, models["pinocchio"])
    free = problem.solve()
    assert free.success and [p.name for p in free.phases] == ["pseudo_static", "dynamic"]
    kept = {static: len(problem.nlp(static).solvers) for static in (True, False)}
    spent = problem.solve(time_limit=1e-3)
    assert [(p.name, p.status) for p in spent.phases] == [("pseudo_static", "Maximum_WallTime_Exceeded")]
    assert not spent.success and spent.failure == "Maximum_WallTime_Exceeded"
    roomy = problem.solve(time_limit=600.0)
    assert roomy.success and np.array_equal(roomy.q, free.q)  # a limit that never binds changes nothing
    assert {static: len(problem.nlp(static).solvers) for static in (True, False)} == kept
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "10"):
        with pytest.raises(ValueError, match="time_limit must be a positive number of seconds"):
            problem.solve(time_limit=bad)


@pytest.mark.solve
def test_kappa_sweep_searches_its_postures_with_the_swept_kappa(models, task):
    rows = studies.contact_sweep(task, models["closed_form"], "kappa", [2e4, 5e4])
    for row in rows:
        contact = ContactModel(kappa=row["value"])
        q, _ = postures.nearest_feasible(models["closed_form"], postures.nominal("supine"), ("hip", "hand"), contact)
        np.testing.assert_allclose(row["goal"], q, atol=1e-12)
        np.testing.assert_allclose(row["result"].q[-1], q, atol=1e-7)
        assert row["result"].definition.contact.kappa == row["value"]
    # A softer ground sinks the resting body deeper: its posture turns further about the ankle.
    assert abs(rows[0]["goal"][0] - rows[1]["goal"][0]) > math.radians(1e-3)


@pytest.mark.solve
def test_a_coarse_start_solves_the_task(models):
    """coarse_start(problem, M): the task on M intervals first (PS+D), sampled onto N to start D
    there; its phases lead the Result's, and it ends within 1 % of the plain PS+D solve's cost
    (0.2 % here: a neighbouring optimum)."""
    task = humanoid_task("standing_to_supine").with_options(N=40)
    problem = Problem(task, models["pinocchio"])
    plain = problem.solve()
    started = coarse_start(problem, 10)
    assert started.success, started.summary()
    assert [p.name for p in started.phases] == ["coarse_pseudo_static", "coarse_dynamic", "dynamic"]
    assert started.options["coarse"] == 10 and started.q.shape == plain.q.shape
    assert sum(started.costs.values()) == pytest.approx(sum(plain.costs.values()), rel=1e-2)
    for bad in (0, 40, 2.5, True):
        with pytest.raises(ValueError, match="coarse must be a number of intervals between 1 and N - 1 = 39"):
            coarse_start(problem, bad)
    with pytest.raises(ValueError, match="a coarse start takes ends at rest: it does not take start_velocity$"):
        coarse_start(problem, 10, boundary=Boundary(start_velocity=np.zeros(5)))
    with pytest.raises(ValueError, match="coarse .* takes neither refine nor warm_start"):
        ocp.solve(task, model=models["pinocchio"], coarse=10, warm_start=True)


@pytest.mark.solve
def test_long_grids_start_from_a_coarse_solve_by_default(models, monkeypatch):
    """ocp.solve(coarse="auto"): above LONG_GRID intervals (lowered here to keep the test short)
    a solve starts from N // 10 intervals; coarse=None does not."""
    from ocp.strategies import coarse

    monkeypatch.setattr(coarse, "LONG_GRID", 99)
    task = humanoid_task("standing_to_supine").with_options(N=100)
    started = ocp.solve(task, model=models["pinocchio"], fidelity=False)
    assert started.success, started.summary()
    assert started.options["coarse"] == 10
    assert [p.name for p in started.phases] == ["coarse_pseudo_static", "coarse_dynamic", "dynamic"]
    # the long grid's full dynamics start from the coarse motion, with the contact law's forces
    assert started.options["from_coarse"] == ["q", "v", "u"]
    plain = ocp.solve(task, model=models["pinocchio"], fidelity=False, coarse=None)
    assert "coarse" not in plain.options and not any(p.name.startswith("coarse_") for p in plain.phases)
    monkeypatch.setattr(coarse, "LONG_GRID", 100)
    assert "coarse" not in ocp.solve(task, model=models["pinocchio"], fidelity=False).options
    problem = Problem(task, models["pinocchio"])
    assert coarse_start(problem, 10).options["from_coarse"] == ["q", "v", "u", "forces"]


@pytest.mark.solve
def test_a_long_phase_shows_its_progress_on_stderr_without_verbose(models, monkeypatch, capsys):
    """Every phase above ocp.progress.VARIABLES variables prints a line every EVERY s and one at
    its end (both made 0 here, and a structure no other test builds: its NLP keeps the callback)."""
    from ocp import progress

    assert Problem(humanoid_task("standing_to_supine"), models["pinocchio"]).nlp(False).progress is None
    monkeypatch.setattr(progress, "VARIABLES", 0)
    monkeypatch.setattr(progress, "EVERY", 0.0)
    task = humanoid_task("standing_to_supine").with_options(N=13)
    result = Problem(task, models["pinocchio"]).solve()
    assert result.success, result.summary()
    lines = capsys.readouterr().err.splitlines()
    for phase in result.phases:
        label = f"standing_to_supine: {phase.name.replace('_', '-')} phase on 13 intervals: "
        mine = [line[len(label):] for line in lines if line.startswith(label)]
        assert mine[-1] == f"Solve_Succeeded after {phase.iterations} iterations, 0 s"
        assert mine[0].startswith("iteration 1, 0 s, objective ") and len(mine) >= phase.iterations + 1


def test_the_lagrange_backend_is_refused_on_long_grids(tmp_path):
    """Measured not to converge at N = 2000 (README, "N = 2000"): refused when built, by name."""
    from ocp.cli import BAD_INPUT, main

    lagrange = robot.humanoid("lagrange")
    with pytest.raises(ValueError, match="the lagrange backend takes at most 1000 intervals, not 2000: at N = 2000"):
        Problem(humanoid_task("supine_to_standing").with_options(N=2000), lagrange)
    out = tmp_path / "out"
    assert main(["solve", "supine_to_standing", "--N", "2000", "--backend", "lagrange", "--out", str(out)]) == BAD_INPUT
    assert not out.exists()
    assert Problem(humanoid_task("supine_to_standing").with_options(N=1000), lagrange).task.N == 1000
