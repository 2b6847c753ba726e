"""The multibody scheme (thesis Section 3.7) beyond the contract suite: its link data, its
initial guess, and agreement with the minimal-coordinate midpoint rule."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import robot
from ocp.humanoid import humanoid_task
from ocp.inputs import Guess
from ocp.problem import Problem
from ocp.transcriptions.multibody import _from_params, _from_urdf, links_of


def test_link_data_from_the_parameters_and_from_the_urdf_agree(models):
    model = models["pinocchio"]
    a, b = _from_params(model, model.params), _from_urdf(model)
    for name in ("mass", "inertia", "com", "joint", "point", "gravity"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-12, err_msg=name)
    assert a.point_link == b.point_link == (-1, 0, 1, 2, 3, 4)


def test_link_data_of_any_planar_urdf_reproduce_its_kinematics(double_pendulum_urdf):
    model = robot.load_urdf(double_pendulum_urdf, points=["joint1", "link3"])
    links = links_of(model)  # checks points and CoM against the model at random postures
    assert links.n == 2 and np.all(links.mass > 0)


def test_a_model_without_link_geometry_is_named(models):
    bare = replace(models["closed_form"], params=None, urdf=None)
    with pytest.raises(ValueError, match="multibody scheme needs the link geometry"):
        links_of(bare)


@pytest.mark.parametrize("contacts", ["augmented", "embedded"])
def test_the_initial_guess_is_a_congruent_chain(models, contacts):
    task = humanoid_task("supine_to_standing").with_options(N=6)
    problem = Problem(task, model=models["closed_form"], transcription="multibody", contacts=contacts, compiled=False)
    nlp = problem.nlp(pseudo_static=False)
    p = nlp.form.spec.pack(nlp.form.parameter_values(task, problem.scheme.parameter_values(task)))
    x0 = problem.initial_point()
    node = nlp.readout(x0, p)["node"]
    for name in ("link_angles", "link_rates", "congruence"):
        assert np.abs(node[name]).max() < 1e-12, name


@pytest.mark.solve
def test_multibody_and_midpoint_find_the_same_motion(models):
    task = humanoid_task("standing_to_supine").with_options(N=20)
    mid = Problem(task, model=models["pinocchio"]).solve()
    problem = Problem(task, model=models["pinocchio"], transcription="multibody")
    multi = problem.solve()
    assert mid.success and multi.success, multi.summary()
    np.testing.assert_allclose(multi.q, mid.q, atol=0.02)
    np.testing.assert_allclose(multi.base_reaction, mid.base_reaction, atol=0.02 * 697.0)
    assert sum(multi.costs.values()) == pytest.approx(sum(mid.costs.values()), rel=0.01)
    # Started from the midpoint solution, the dynamic stage alone lands on the same optimum.
    again = problem.solve(guess=Guess(mid), pseudo_static=False)
    assert again.success and sum(again.costs.values()) == pytest.approx(sum(mid.costs.values()), rel=0.01)
