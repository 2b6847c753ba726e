"""Receding-horizon re-planning: a short closed loop tracks its plan and recovers from a push."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import mpc
from ocp.cli import BAD_INPUT, main
from ocp.humanoid import humanoid_task
from ocp.inputs import Boundary, Guess, Values
from ocp.problem import Problem
from ocp.result import Result
from ocp.fidelity.simulate import GOAL_TOL, Push
from ocp.transcriptions import Midpoint


@pytest.fixture(scope="module")
def plan(raise_arms):
    """The raise-arms task planned."""
    result = Problem(raise_arms(), model=robot.humanoid("pinocchio")).solve()
    assert result.success, result.summary()
    return result


def _deviation(plan, run) -> float:
    """Largest joint-angle gap (rad) between a run and the plan (held at its end)."""
    planned = plan.sample(np.clip(run.t, 0, plan.t[-1]), names=("q",))["q"]
    return float(np.abs(planned - run.q).max())


def test_the_shift_moves_every_stage_one_interval_later(models, rng):
    """The constraints of the shifted point are the original's one piece later: the shift reads
    the NLP's row order right (BlockNLP: stage by stage, piece by piece)."""
    task = humanoid_task("supine_to_standing").with_options(N=6)
    problem = Problem(task, model=models["pinocchio"], transcription=Midpoint(clock=True))
    nlp = problem.nlp(False)
    x = rng.normal(size=nlp.layout.n_variables)
    p = nlp.form.spec.pack(nlp.form.parameter_values(task, problem.scheme.parameter_values(task)))
    g = ca.Function("g", [nlp.block.problem["x"], nlp.block.problem["p"]], [nlp.block.problem["g"]])
    shifted = mpc.shift(nlp, {"x": x, "lam_x": x, "lam_g": np.arange(nlp.block.ng, dtype=float)})
    before, after = np.array(g(x, p)).ravel(), np.array(g(shifted["x"], p)).ravel()
    row = 0
    for stage in nlp.stages:
        ng, K = stage.g.numel(), stage.count
        b, a = before[row:row + ng * K].reshape(K, ng), after[row:row + ng * K].reshape(K, ng)
        np.testing.assert_allclose(a[:-1], b[1:], rtol=1e-10, atol=1e-10)
        lam = shifted["lam_g"][row:row + ng * K].reshape(K, ng)
        np.testing.assert_array_equal(lam[:-1], np.arange(row, row + ng * K).reshape(K, ng)[1:])
        row += ng * K
    blocks = nlp.layout.unpack(shifted["x"])
    np.testing.assert_array_equal(blocks["q"][:-1], nlp.layout.unpack(x)["q"][1:])


@pytest.mark.solve
def test_a_re_plan_from_the_plans_own_state_is_the_plan(plan, models):
    """Started on the plan at period k with its velocity, the clocked re-plan over the remainder
    finds the plan's own remainder again (Bellman): start velocity, goal node and clock are right."""
    replanner = mpc.Replanner(plan, models["pinocchio"])
    k = 8
    target = replanner.targets(k)
    assert target["goal_node"] == plan.q.shape[0] - 1 - k
    start = np.clip(plan.q[k], replanner.lower, replanner.upper)  # Ipopt's bound relaxation: 1e-8
    again = replanner.problem.solve(Values(clock=(k / replanner.N, 1.0)),
                                    Boundary(start=start, start_velocity=plan.v[k], goal_node=target["goal_node"]),
                                    Guess(mpc.window(plan, k, replanner.N)), pseudo_static=False)
    assert again.success, again.summary()
    np.testing.assert_allclose(again.q[:target["goal_node"] + 1], plan.q[k:], atol=1e-5)
    np.testing.assert_allclose(again.q[target["goal_node"]:], np.broadcast_to(plan.q[-1], again.q[target["goal_node"]:].shape),
                               atol=1e-9)  # held at the goal after it


@pytest.mark.solve
def test_the_closed_loop_tracks_the_plan_and_recovers_from_a_small_push(plan, models, tmp_path):
    model = models["pinocchio"]
    calm = mpc.closed_loop(plan, model, horizon=10, settle=0.5)
    closed, open_loop = calm["closed_loop"], calm["open_loop"]
    assert closed.success, mpc.summary(closed)
    assert _deviation(plan, closed) < np.radians(3.0)  # tracks the plan throughout
    assert np.abs(closed.q[-1] - plan.q[-1]).max() < GOAL_TOL
    # the same torques without feedback leave the plan and break the foot constraint
    assert not open_loop.success and open_loop.validation["simulation"]["failure"] is not None
    periods = closed.validation["mpc"]["periods"]
    assert len(periods) == 30 and all(p["success"] and p["solve_time"] > 0 for p in periods)

    push = Push("trunk", (-60.0, 0.0), 0.3, 0.1)
    pushed = mpc.closed_loop(plan, model, push=push, horizon=10, settle=0.5, open_loop=False)["closed_loop"]
    assert pushed.success, mpc.summary(pushed)  # every joint within 2 degrees of the goal, at rest
    assert _deviation(plan, pushed) > _deviation(plan, closed) + np.radians(1.0)  # the push did move it
    pushed.save(tmp_path / "closed_loop")
    loaded = Result.load(tmp_path / "closed_loop")
    assert loaded.success and loaded.validation["simulation"]["push"]["force"] == [-60.0, 0.0]
    assert [p["solve_time"] for p in loaded.validation["mpc"]["periods"]] == \
        [p["solve_time"] for p in pushed.validation["mpc"]["periods"]]


@pytest.mark.solve
def test_a_plan_with_a_foot_margin_re_plans_with_the_room_it_kept(models):
    """Standing -> supine planned with the feet's centre of pressure 2 cm inside the sole rides
    that margin from its start: a re-plan from a state 0.05 deg off the plan (what MuJoCo measures
    after 25 ms) is infeasible under the plan's own margin, and solves on the whole sole."""
    from ocp.humanoid import with_foot_margin

    whole_sole = humanoid_task("standing_to_supine")
    plan = Problem(with_foot_margin(whole_sole, 0.02), model=models["pinocchio"]).solve()
    assert plan.success, plan.summary()
    q = plan.q[1] + np.radians([0.05, 0, 0, 0, 0])
    tight = mpc.Replanner(plan, models["pinocchio"])
    with pytest.raises(mpc.replan.simulate.Violation, match="the re-plan failed"):
        tight(plan.t[1], q, plan.v[1])
    roomy = mpc.Replanner(plan, models["pinocchio"], task=whole_sole)
    roomy(plan.t[1], q, plan.v[1])
    assert roomy.records[-1]["success"]
    with pytest.raises(ValueError, match="the re-plans' task has N = 10"):
        mpc.Replanner(plan, models["pinocchio"], task=whole_sole.with_options(N=10))


@pytest.mark.solve
def test_bad_horizons_are_named(plan, models):
    with pytest.raises(ValueError, match="horizon must be 1 ... 20 intervals"):
        mpc.Replanner(plan, models["pinocchio"], horizon=21)


@pytest.mark.parametrize("push, message", [
    ("trunk,-80,0,2.5", "--push must be LINK,FX,FY,T0,DT"),
    ("head,-80,0,2.5,0.2", "unknown link 'head'"),
    ("trunk,-80,0,2.5,-0.2", "push duration must be positive"),
    ("trunk,-80,zero,2.5,0.2", "--push FY must be a number"),
])
def test_the_cli_names_a_bad_push_before_any_work(push, message, tmp_path, capsys):
    assert main(["mpc", "supine_to_standing", "--push", push, "--out", str(tmp_path / "out")]) == BAD_INPUT
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing was written


def _re_plan(plan, replanner, k: int):
    """The re-plan at period k from the plan's own state, solved by Ipopt: (q, v, target, Result)."""
    q, v = np.clip(plan.q[k], replanner.lower, replanner.upper), plan.v[k]
    target = replanner.targets(k)
    target["clock"] = (k / replanner.N, replanner.horizon / replanner.N)
    target["q_lower"], target["q_upper"] = replanner.lower, replanner.upper
    values, boundary = replanner.inputs(q, v, target)
    solved = replanner.problem.solve(values, boundary, Guess(mpc.window(plan, k, replanner.horizon)),
                                     pseudo_static=False)
    assert solved.success, solved.summary()
    return q, v, target, solved


@pytest.mark.solve
def test_a_re_plan_that_holds_the_goal_is_not_overconstrained(plan, models, capfd):
    """Near the task's end the re-plan reaches the goal at node 10 and holds it: only the angles
    are fixed there, so casadi counts no more equalities than variables (it warned on every such
    re-plan when the held velocities were fixed too), and the velocities come out zero all the same."""
    replanner = mpc.Replanner(plan, models["pinocchio"])
    q, v, target, solved = _re_plan(plan, replanner, k=15)
    assert target["goal_node"] == 10
    numbers = replanner.problem.numbers(*replanner.inputs(q, v, target))
    equalities = np.sum(numbers["lbx"] == numbers["ubx"]) + np.sum(numbers["lbg"] == numbers["ubg"])
    assert equalities <= len(numbers["lbx"])
    assert "overconstrained" not in capfd.readouterr().err
    np.testing.assert_allclose(solved.v[10:], 0.0, atol=1e-9)
    np.testing.assert_allclose(solved.q[10:], np.broadcast_to(plan.q[-1], solved.q[10:].shape), atol=1e-9)


# OSQP tightened: this checks the QP's numbers, not the solver's speed.
TIGHT_OSQP = {"osqp": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 200000, "verbose": False, "polish": True}}


@pytest.mark.solve
@pytest.mark.parametrize("hessian, qpsol, options", [("cost", "hpipm", None), ("cost", "osqp", TIGHT_OSQP),
                                                     ("exact", "proxqp", None)])
def test_an_rti_step_from_a_converged_re_plan_does_not_move(plan, models, hessian, qpsol, options):
    """The RTI's QP at an Ipopt re-plan's own primal-dual solution, with the numbers the RTI
    computes for that re-plan, has a zero step whichever its Hessian and solver: its p, bounds,
    Jacobian and gradient are the ones Ipopt solved (a wrong bound, clock or multiplier sign, or a
    wrong stage-wise reduction, would move it)."""
    replanner = mpc.Replanner(plan, models["pinocchio"], horizon=10, mode="rti", hessian=hessian, qpsol=qpsol,
                              qpsol_options=options)
    q, v, target, solved = _re_plan(plan, replanner, k=5)
    step = replanner.rti.step(solved.iterate, **replanner.problem.numbers(*replanner.inputs(q, v, target)))
    assert step["success"], step["status"]
    u = replanner.problem.nlp(False).layout.unpack(step["step"])["u"]
    assert np.abs(u).max() < 5e-3  # N m (ProxQP's and Ipopt's tolerances), against torques of tens of N m
    # the same point with another clock (the hand-height term's time) is not a solution: 0.07 N m
    other_clock = replanner.problem.numbers(*replanner.inputs(q, v, {**target, "clock": (0.0, 0.5)}))
    wrong = replanner.rti.step(solved.iterate, **other_clock)
    assert wrong["success"] and np.abs(replanner.problem.nlp(False).layout.unpack(wrong["step"])["u"]).max() > 0.03


@pytest.mark.solve
def test_the_rti_closed_loop_tracks_the_plan_and_recovers_from_a_small_push(plan, models):
    model = models["pinocchio"]
    calm = mpc.closed_loop(plan, model, horizon=10, settle=0.5, open_loop=False, mode="rti")["closed_loop"]
    assert calm.success, mpc.summary(calm)
    assert _deviation(plan, calm) < np.radians(3.0)
    report = calm.validation["mpc"]
    periods = report["periods"]
    assert report["mode"] == "rti" and report["hessian"] == "cost" and report["qpsol"] == "hpipm"
    assert report["damping"] == mpc.DAMPING and len(periods) == 30
    # one Ipopt solve to start from, then one SQP step (one QP) per period
    assert periods[0]["solver"] == "ipopt" and all(p["solver"] == "rti" and p["iterations"] == 1 for p in periods[1:])
    assert all(p["success"] for p in periods)

    push = Push("trunk", (-60.0, 0.0), 0.3, 0.1)
    pushed = mpc.closed_loop(plan, model, push=push, horizon=10, settle=0.5, open_loop=False, mode="rti")["closed_loop"]
    assert pushed.success, mpc.summary(pushed)  # within 2 degrees of the goal, at rest
    assert _deviation(plan, pushed) > _deviation(plan, calm) + np.radians(1.0)


# HPIPM stopped after one iteration: every RTI QP fails (status 1, its iteration limit).
FAILING_QP = {"mode": "robust", "iter_max": 1}


@pytest.mark.solve
def test_a_failed_rti_qp_falls_back_to_an_ipopt_re_plan_and_is_counted(plan, models):
    """Every QP fails and so does every damping retry: each period then re-plans with Ipopt from
    the shifted previous point, the run reaches the goal all the same, and the report counts each one."""
    run = mpc.closed_loop(plan, models["pinocchio"], horizon=10, settle=0.5, open_loop=False, mode="rti",
                          qpsol_options=FAILING_QP)["closed_loop"]
    assert run.success, mpc.summary(run)
    report = run.validation["mpc"]
    steps = report["periods"][1:]
    assert all(p["fallback"] == "ipopt" and p["qp_status"] == "hpipm: 1" and p["iterations"] > 1 for p in steps)
    assert report["fallbacks"] == {"damping": 0, "ipopt": len(steps), "previous": 0} and report["failed"] == 0
    assert f"failed QPs replaced by {len(steps)} ipopt" in mpc.summary(run)


@pytest.mark.solve
def test_without_fallbacks_a_failed_rti_qp_ends_the_run_and_the_previous_plan_is_one(plan, models):
    model = models["pinocchio"]
    strict = mpc.closed_loop(plan, model, horizon=10, settle=0.5, open_loop=False, mode="rti",
                             qpsol_options=FAILING_QP, fallbacks=())["closed_loop"]
    failure = strict.validation["simulation"]["failure"]
    assert not strict.success and failure["time"] == pytest.approx(plan.t[1])  # the first RTI period
    assert "the RTI's QP failed (hpipm: 1)" in failure["what"]
    # with the previous plan as the only fallback, each period applies the first re-plan's next torques
    held = mpc.Replanner(plan, model, horizon=10, mode="rti", qpsol_options=FAILING_QP, fallbacks=("previous",))
    held(0.0, plan.q[0], plan.v[0])  # the Ipopt solve to start from
    first = held.problem.nlp(False).layout.unpack(held.previous["x"])["u"]
    for k in (1, 2, 3):
        np.testing.assert_array_equal(held(k * held.dt, plan.q[k], plan.v[k]), first[k])
    assert [r.get("fallback") for r in held.records] == [None, "previous", "previous", "previous"]
    assert held.report()["fallbacks"]["previous"] == 3 and held.report()["failed"] == 0


@pytest.mark.solve
def test_bad_modes_and_qp_solvers_are_named(plan, models):
    with pytest.raises(ValueError, match="mode must be one of ipopt, rti, got 'sqp'"):
        mpc.Replanner(plan, models["pinocchio"], mode="sqp")
    with pytest.raises(ValueError, match="qpsol 'nope' is not a QP solver"):
        mpc.Replanner(plan, models["pinocchio"], mode="rti", qpsol="nope")
    with pytest.raises(ValueError, match="hessian must be one of cost, exact, got 'gn'"):
        mpc.Replanner(plan, models["pinocchio"], mode="rti", hessian="gn")
    with pytest.raises(ValueError, match="damping must be a positive number, got nan"):
        mpc.Replanner(plan, models["pinocchio"], mode="rti", damping=float("nan"))
    with pytest.raises(ValueError, match="qpsol hpipm takes the cost Hessian only"):
        mpc.Replanner(plan, models["pinocchio"], mode="rti", hessian="exact", qpsol="hpipm")
    with pytest.raises(ValueError, match="fallbacks must be a tuple of damping, ipopt, previous, got 'ipopt'"):
        mpc.Replanner(plan, models["pinocchio"], mode="rti", fallbacks="ipopt")


@pytest.mark.parametrize("args, message", [(["--qpsol", "nope"], "--qpsol 'nope' is not a QP solver"),
                                           (["--hessian", "exact", "--qpsol", "hpipm"],
                                            "--qpsol hpipm takes the cost Hessian only")])
def test_the_cli_names_a_bad_qp_solver_before_any_work(tmp_path, capsys, args, message):
    assert main(["mpc", "supine_to_standing", "--mode", "rti", *args, "--out", str(tmp_path / "o")]) == BAD_INPUT
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_the_rti_cost_hessian_is_the_costs_made_convex_piece_by_piece(models):
    """The cost's Hessian is indefinite (the hand height's curvature); the RTI's is positive
    semi-definite, with the damping on its diagonal, and equal to the cost's wherever a piece is
    convex already (the torques' rows: their squares)."""
    task = humanoid_task("supine_to_standing").with_options(N=10, T=0.25)
    problem = Problem(task, model=models["pinocchio"], transcription=Midpoint(clock=True))
    nlp = problem.nlp(False)
    p = nlp.form.spec.pack(nlp.form.parameter_values(problem.task, nlp.scheme.parameter_values(problem.task)))
    x = np.random.default_rng(7).standard_normal(nlp.block.nx)
    cost = nlp.block.options["hess_lag"](x, p, 1.0, np.zeros(nlp.block.ng))
    cost = np.array(ca.DM(cost + ca.triu(cost, False).T))
    convex = np.array(ca.DM(mpc.CostCurvature(nlp, 0.0)(x, p)))
    damped = np.array(ca.DM(mpc.CostCurvature(nlp, 0.5)(x, p)))
    assert np.linalg.eigvalsh(cost).min() < -1.0
    assert np.linalg.eigvalsh(convex).min() > -1e-9 * np.abs(convex).max()
    index = nlp.layout.unpack(np.arange(nlp.block.nx))
    u = index["u"].ravel()
    assert np.allclose(convex[u], cost[u], rtol=0, atol=1e-9 * np.abs(cost).max())
    assert not np.allclose(convex, cost)
    expected = np.zeros(nlp.block.nx)
    expected[np.concatenate([index[k].ravel() for k in ("q", "v", "u")])] = 0.5  # not the contact forces
    assert np.allclose(damped - convex, np.diag(expected), rtol=0, atol=1e-12)
    # the fallback's stronger damping replaces the default on the same diagonal
    stronger = np.array(ca.DM(mpc.CostCurvature(nlp, 0.5)(x, p, 5.0)))
    assert np.allclose(stronger - convex, np.diag(10 * expected), rtol=0, atol=1e-12)


DQ, DV = 1e-3, 1e-2  # rad, rad/s: the measured start's offset from the re-plan's


@pytest.mark.solve
def test_hpipms_stage_wise_step_is_the_full_qps(plan, models):
    """From a re-plan's solution with the measured start moved (DQ, DV), HPIPM's step
    on the stage-wise QP is the step of the full QP with the same cost Hessian, solved tightly by
    ProxQP: eliminating the next states and contact forces changes the QP's form only."""
    replanner = mpc.Replanner(plan, models["pinocchio"], horizon=10, mode="rti")
    q, v, target, solved = _re_plan(plan, replanner, k=5)
    moved = np.clip(q + DQ, replanner.lower, replanner.upper)
    numbers = replanner.problem.numbers(*replanner.inputs(moved, v + DV, target))
    x, rti = solved.iterate["x"], replanner.rti
    grad, g, J = rti.qp_data(x, numbers["p"], solved.iterate["lam_g"])
    g = np.array(g).ravel()
    lbx, ubx = numbers["lbx"] - x, numbers["ubx"] - x
    step = rti.solver.solve(x, numbers["p"], grad, g, J, numbers["lbg"], numbers["ubg"], lbx, ubx)
    assert step["success"], step["status"]
    H = rti.curvature(x, numbers["p"])
    full = ca.conic("full", "proxqp", {"h": H.sparsity(), "a": J.sparsity()},
                    {"proxqp": {"eps_abs": 1e-9, "max_iter": 100000}})
    reference = np.array(full(h=H, g=grad, a=J, lba=numbers["lbg"] - g, uba=numbers["ubg"] - g, lbx=lbx,
                              ubx=ubx)["x"]).ravel()
    u = replanner.problem.nlp(False).layout.unpack(np.arange(len(x)))["u"].ravel()
    assert np.abs(reference[u]).max() > 1.0  # a real step, N m
    assert np.abs(step["x"] - reference).max() < 1e-3 * np.abs(reference).max()
    # its multipliers, the eliminated rows' recovered, make the full QP's stationarity hold
    Hn, Jn = np.array(ca.DM(H)), np.array(ca.DM(J))
    residual = Hn @ step["x"] + np.array(grad).ravel() + Jn.T @ step["lam_g"] + step["lam_x"]
    scale = np.abs(Jn.T @ step["lam_g"]).max()
    assert np.abs(step["lam_g"][rti.solver.E]).max() > 1.0 and np.abs(residual).max() < 1e-4 * scale
