"""The roadmap planner (ocp.planner): statics, edges, queries, the roadmap's folder, the CLI."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import robot
from ocp import catalog
from ocp.cli import main
from ocp.cli.plan import parse_posture
from ocp.humanoid import GROUND_POINTS, foot_of, planning_task, posture
from ocp.planner import Roadmap, Statics, plan
from ocp.planner.roadmap import Edge, duration, solve_edge
from robot.postures import foot_load

pytestmark = pytest.mark.solve  # projections, edges and plans run Ipopt

CARTPOLE = Path(__file__).resolve().parents[1] / "robot" / "examples" / "cartpole.toml"


@pytest.fixture(scope="module")
def humanoid():
    model = robot.humanoid()
    return planning_task("supine", "standing", model=model), model


@pytest.fixture(scope="module")
def statics(humanoid):
    return Statics(*humanoid)


def test_every_kept_sample_can_be_held_still_by_an_independent_check(humanoid, statics):
    task, model = humanoid
    targets = statics.sample(12, np.random.default_rng(3))
    q, ok = statics.project(targets)
    assert ok.sum() >= 8
    before = [foot_load(model, t, GROUND_POINTS, task.contact, foot_of(task)).feasible for t in targets]
    assert not all(before)  # the projection had work to do
    for held in q[ok]:
        # robot.postures' own statics (numpy on the feet's margins), not the projection's rows
        assert foot_load(model, held, GROUND_POINTS, task.contact, foot_of(task)).feasible
        heights = np.array(model.points(held))[1]
        assert heights.min() >= -statics.deepest - 1e-9  # every point but the ankle is a contact here
        assert np.all(held >= model.q_lower) and np.all(held <= model.q_upper)
    # no deeper than the law sinks under the whole weight
    weight = model.total_mass * 9.81
    assert float(task.contact.normal_force(-statics.deepest)) == pytest.approx(weight, rel=1e-9)
    assert np.all(statics.violation(q[ok]) <= 1e-6)
    assert statics.violation(targets).max() > 1e-3


def test_a_feasible_posture_projects_onto_itself(humanoid, statics):
    task, _ = humanoid
    q, ok = statics.project(np.array([task.start, task.goal]))
    assert ok.all()
    assert np.abs(q - np.array([task.start, task.goal])).max() < 1e-4


def test_an_edge_is_a_validated_motion_between_its_postures(humanoid, statics):
    task, model = humanoid
    roadmap = Roadmap(task, model)
    q, ok = statics.project(statics.sample(6, np.random.default_rng(5)))
    i = roadmap.add(q[ok])[0]
    j = roadmap.nearest(i, 1)[0]
    out = solve_edge(roadmap.edge_task, model, roadmap.q[i], roadmap.q[j], duration(roadmap.distance(i, j)))
    assert out["success"], out["status"]
    assert out["q"].shape == (roadmap.edge_intervals + 1, model.nq)
    assert np.allclose(out["q"][0], roadmap.q[i]) and np.allclose(out["q"][-1], roadmap.q[j])
    assert out["cost"] > 0
    broken = solve_edge(roadmap.edge_task, model, roadmap.q[i], np.full(model.nq, 10.0), 1.0)
    assert not broken["success"] and "out of bounds" in broken["status"] and math.isinf(broken["cost"])


def _hand_made(humanoid, statics) -> Roadmap:
    """Four postures and edges of chosen costs: 0 -> 1 -> 2 -> 3 cheaper than 0 -> 3."""
    task, model = humanoid
    roadmap = Roadmap(task, model)
    q, ok = statics.project(statics.sample(8, np.random.default_rng(11)))
    roadmap.add(q[ok][:4])
    for (i, j, cost) in ((0, 1, 1.0), (1, 2, 1.0), (2, 3, 1.0), (0, 3, 5.0), (3, 0, 1.0)):
        n = roadmap.edge_intervals + 1
        path = np.linspace(roadmap.q[i], roadmap.q[j], n)
        roadmap.edges[(i, j)] = Edge(i, j, 1.0 + i, True, cost, "Solve_Succeeded", 0.1, path, np.zeros_like(path),
                                     np.zeros((n - 1, model.nq)))
    roadmap.edges[(1, 3)] = Edge(1, 3, 1.0, False, math.inf, "Maximum_Iterations_Exceeded")
    return roadmap


def test_the_query_takes_the_cheapest_route_over_the_edges_found(humanoid, statics):
    roadmap = _hand_made(humanoid, statics)
    assert roadmap.path(0, 3) == ([0, 1, 2, 3], 3.0)
    assert roadmap.routes(0, 3, 5) == [([0, 1, 2, 3], 3.0), ([0, 3], 5.0)]  # 1 -> 3 was not found
    assert roadmap.path(0, 3, without_nodes={2}) == ([0, 3], 5.0)
    assert roadmap.path(3, 2) == ([3, 0, 1, 2], 3.0)
    del roadmap.edges[(3, 0)]
    assert roadmap.path(3, 0) is None  # the edges are directed
    task = replace(humanoid[0], N=30, T=2.0)
    guess = roadmap.stitched([0, 1, 2, 3], task)
    assert guess["T_path"] == pytest.approx(1.0 + 2.0 + 3.0)
    assert guess["q"].shape == (31, 5) and guess["v"].shape == (31, 5)
    assert np.allclose(guess["q"][0], roadmap.q[0]) and np.allclose(guess["q"][-1], roadmap.q[3])
    # halfway through the route's 6 s is the end of its 2 s edge 1 -> 2
    assert np.allclose(guess["q"][15], roadmap.q[2])


def test_a_roadmap_comes_back_from_its_folder_and_refuses_another_task(humanoid, statics, tmp_path):
    roadmap = _hand_made(humanoid, statics)
    roadmap.save(tmp_path / "rm")
    again = Roadmap.load(tmp_path / "rm", *humanoid)
    assert np.array_equal(again.q, roadmap.q) and again.labels == roadmap.labels and again.contacts == roadmap.contacts
    assert set(again.edges) == set(roadmap.edges)
    for key, e in roadmap.edges.items():
        f = again.edges[key]
        assert (f.success, f.cost, f.T, f.status) == (e.success, e.cost, e.T, e.status)
        if e.success:
            assert np.array_equal(f.q, e.q) and np.array_equal(f.u, e.u)
    assert again.path(0, 3) == roadmap.path(0, 3)
    task, model = humanoid
    with pytest.raises(ValueError, match="other contacts, costs or constraints"):
        Roadmap.load(tmp_path / "rm", replace(task, contacts=("hand",)), model)
    cartpole, cart_model = catalog.resolve(CARTPOLE)
    with pytest.raises(ValueError, match="not of 'cartpole'"):
        Roadmap.load(tmp_path / "rm", cartpole, cart_model)
    with pytest.raises(FileNotFoundError, match="not a roadmap"):
        Roadmap.load(tmp_path / "none", task, model)


def test_an_end_too_far_from_any_posture_held_still_is_named(humanoid):
    task, model = humanoid
    upside_down = (math.radians(-80.0), math.radians(190.0), 0.0, 0.0, math.radians(190.0))
    with pytest.raises(ValueError, match=r"the start posture cannot be held still \(it breaks .*height"):
        plan(task, upside_down, task.goal, model=model, budget=5.0, workers=0, progress=False)
    with pytest.raises(ValueError, match="budget must be a positive"):
        plan(task, model=model, budget=float("nan"), workers=0)


def test_a_spent_budget_stops_the_solve_under_way_and_keeps_its_status(humanoid):
    """The budget bounds a solve once started, the straight line's first: prone -> all fours's
    needs minutes (BENCHMARKS.md, "planner"), here it gets half of 2 s."""
    task, model = humanoid
    result = plan(task, posture("prone", model), posture("all_fours", model), model=model, budget=2.0,
                  workers=0, progress=False)
    first = result.validation["planner"]["candidates"][0]
    assert first["source"] == "straight line" and first["status"] == "Maximum_WallTime_Exceeded"
    assert not result.success and result.phases[-1].status == "Maximum_WallTime_Exceeded"


def test_bad_start_and_goal_on_the_command_line(tmp_path, capsys):
    assert parse_posture("supine") == "supine"
    assert parse_posture("0, 90", 2, ("prismatic", "revolute")) == (0.0, math.pi / 2)
    for text, message in (("1,x", "neither"), ("nan,1", "not finite"), ("1,2,3", "3 joint values")):
        with pytest.raises(ValueError, match=message):
            parse_posture(text, 2)
    for argv, message in ((["handstand", "standing"], "unknown posture 'handstand'"),
                          (["supine", "10,20"], "2 joint values"),
                          (["supine", "standing", "--task", str(CARTPOLE)], "posture names are the humanoid's")):
        out = tmp_path / "out"
        assert main(["plan", *argv, "--out", str(out), "--workers", "0", "--quiet"]) == 2
        assert message in capsys.readouterr().err
        assert not out.exists()  # nothing solved, nothing written


def test_a_seeded_plan_on_a_robot_of_the_examples_is_reproducible_and_validated(tmp_path):
    """The cart-pole: its pole has no motor, so it is held still only hanging or upright."""
    runs = []
    for k in range(2):
        result = plan(CARTPOLE, (0.0, 0.0), (0.8, 0.0), budget=600.0, rounds=2, roadmap=tmp_path / f"rm{k}",
                      workers=0, seed=7, batch=4, progress=False)
        runs.append((result, Roadmap.load(tmp_path / f"rm{k}", *catalog.resolve(CARTPOLE))))
    (first, roadmap), (second, again) = runs
    assert first.success and np.allclose(first.q[-1], (0.8, 0.0), atol=1e-6)
    assert roadmap.labels[:2] == ["query", "query"] and 4 <= len(roadmap) - 2 <= 8  # two rounds of four samples
    assert first.validation["planner"]["ends"] == [0, 1]
    gravity = np.array(roadmap.model.gravity.map(len(roadmap))(roadmap.q.T))
    assert np.abs(gravity[1]).max() < 1e-6  # the pole's own weight holds no torque: hanging or upright
    assert np.array_equal(roadmap.q, again.q)
    assert set(roadmap.edges) == set(again.edges)
    assert np.array_equal(first.q, second.q)
    assert first.validation["planner"]["route"] == second.validation["planner"]["route"]


def test_getup_plan_writes_the_result_its_figures_and_the_roadmap(tmp_path, capsys):
    out = tmp_path / "plan"
    code = main(["plan", "0,0", "0.5,0", "--task", str(CARTPOLE), "--out", str(out), "--budget", "15",
                 "--workers", "1", "--batch", "4", "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    from ocp.result import Result

    result = Result.load(out)
    assert result.success and result.options[catalog.TASK_FILE] == str(CARTPOLE)
    info = result.validation["planner"]
    assert info["postures"] >= 2 and info["curve"] and info["curve"][0]["source"] == "straight line"
    assert np.allclose(info["goal_moved"], 0.0, atol=1e-6)
    for name in ("roadmap.png", "best_cost.png", "filmstrip.png", "animation.html", "roadmap/roadmap.json"):
        assert (out / name).is_file(), name
    assert Roadmap.load(out / "roadmap", *catalog.resolve(CARTPOLE)).edges
