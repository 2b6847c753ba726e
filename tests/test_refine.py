"""Mesh refinement: non-uniform grids, splitting where the dynamics are not reproduced."""

from __future__ import annotations

import numpy as np
import pytest

from ocp.humanoid import humanoid_task
from ocp.problem import Problem
from ocp.strategies.refine import START_PUSH, refine, split


def test_split_cuts_only_the_intervals_above_the_tolerance():
    nodes = np.linspace(0, 1, 5)
    grid = split(nodes, np.array([0.5e-3, 2e-3, 100e-3, 0.0]), tol=1e-3)
    # 2 mrad asks for 2 pieces (the local error falls like h^3), 100 mrad for the most, 4.
    np.testing.assert_allclose(grid, [0, 0.25, 0.375, 0.5, 0.5625, 0.625, 0.6875, 0.75, 1.0])
    assert grid[-1] == 1.0 and np.all(np.diff(grid) > 0)
    assert len(split(nodes, np.array([np.inf, 0, 0, 0]), tol=1e-3)) == 5 + 3  # a failed interval: the most


def test_a_bad_grid_is_refused():
    task = humanoid_task("standing_to_supine").with_options(N=4)
    with pytest.raises(ValueError, match="Task.grid has 3 entries, expected 5"):
        task.with_options(grid=(0.0, 0.5, 1.0))
    with pytest.raises(ValueError, match="must increase strictly from 0 to 1"):
        task.with_options(grid=(0.0, 0.5, 0.4, 0.8, 1.0))


@pytest.mark.solve
def test_an_explicit_uniform_grid_gives_the_uniform_solution(models):
    task = humanoid_task("standing_to_supine").with_options(N=20)
    uniform = Problem(task, model=models["pinocchio"]).solve()
    explicit = Problem(task.with_options(grid=tuple(np.linspace(0, 1, 21))), models["pinocchio"]).solve()
    assert uniform.success and explicit.success
    np.testing.assert_allclose(explicit.q, uniform.q, atol=1e-7)
    assert explicit.costs == pytest.approx(uniform.costs, rel=1e-7)


@pytest.mark.solve
def test_refinement_reaches_its_tolerance_and_reports_each_round(models):
    task = humanoid_task("standing_to_supine").with_options(N=40)
    result = refine(Problem(task, models["pinocchio"]), 5e-3)
    report = result.validation["refinement"]
    assert report["reached"] and result.success, result.summary()
    assert report["rounds"][0]["max_angle_error"] > 5e-3 >= report["rounds"][-1]["max_angle_error"]
    assert result.validation["fidelity"]["max_angle_error"] <= 5e-3
    assert result.definition.grid is not None and result.q.shape[0] == result.definition.N + 1 > 41
    np.testing.assert_allclose(result.t, result.definition.T * np.array(result.definition.grid))
    np.testing.assert_allclose(result.q[[0, -1]], [task.start, task.goal], atol=1e-7)
    # the finer grid started where the coarse solution was: Ipopt pushed it off its bounds by 1e-6 only
    assert {k: result.options["ipopt"][k] for k in START_PUSH} == START_PUSH


@pytest.mark.solve
def test_refinement_says_when_it_stops_short(models):
    task = humanoid_task("standing_to_supine").with_options(N=40)
    result = refine(Problem(task, models["pinocchio"]), 1e-4, max_intervals=60)
    report = result.validation["refinement"]
    assert not report["reached"] and "more than max_intervals = 60" in report["reason"]
    assert not result.success and "refinement to 0.1 mrad stopped" in result.summary()
