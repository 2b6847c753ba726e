"""Task files: a URDF and an ocp.Task in TOML, loaded as test_planar_robots builds them by hand,
and every bad file refused in one line that names the file and the problem."""

from __future__ import annotations

import shutil
from dataclasses import fields

import numpy as np
import pytest

import ocp
import robot
from ocp import catalog, task_file
from ocp.humanoid import FootConstraint
from robot.contact import ContactModel
from robot.foot import Foot
from test_planar_robots import acrobot, acrobot_task, cartpole, cartpole_task

ACROBOT_TOML = robot.EXAMPLES / "acrobot.toml"


@pytest.fixture
def acrobot_copy(tmp_path):
    """The example acrobot.toml and its URDF in a folder of their own, to edit."""
    for name in ("acrobot.toml", "acrobot.urdf"):
        shutil.copy(robot.EXAMPLES / name, tmp_path)
    return tmp_path / "acrobot.toml"


def edited(path, old: str, new: str):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new))
    return path


def test_every_task_field_is_a_key():
    assert list(task_file.TASK_KEYS) == [f.name for f in fields(ocp.Task)]


@pytest.mark.parametrize("name, task, model", [("acrobot.toml", acrobot_task, acrobot),
                                               ("cartpole.toml", cartpole_task, cartpole)])
def test_the_examples_are_the_swing_ups_of_test_planar_robots(name, task, model):
    loaded, loaded_model = task_file.load(robot.EXAMPLES / name)
    expected, expected_model = task(), model()
    for f in fields(ocp.Task):
        assert getattr(loaded, f.name) == getattr(expected, f.name), f.name
    assert loaded == expected
    assert loaded_model.name == expected_model.name and loaded_model.backend == "pinocchio"
    assert loaded_model.point_names == expected_model.point_names
    assert loaded_model.joint_names == expected_model.joint_names
    assert loaded_model.urdf == expected_model.urdf
    np.testing.assert_array_equal(loaded_model.gravity_vector, expected_model.gravity_vector)


def test_every_field_and_the_long_form_of_terms(acrobot_copy):
    edited(acrobot_copy, "[costs]\nL_u = [1.0, 1.0]", """\
q_lower = [-7.0, -3.0]
q_upper = [7.0, 3.0]
u_max = [5.0, inf]
v_max = [inf, 20.0]
actuated = ["shoulder", "elbow"]
gravity = [0.0, 0.0, -9.0]
grid = [0.0, 0.25, 0.5, 1.0]

[contact]
F0 = 300.0
mu = 0.5

[constraints.feet]
type = "FootConstraint"
foot = {mu = 0.4}

[costs]
L_u = {weight = [1.0, 2.0]}
tip = {type = "PointHeight", point = "tip", weight = 3.0, relaxed = false}
L_qdd = 0.01""")
    edited(acrobot_copy, "N = 40", "N = 3")
    task, model = task_file.load(acrobot_copy)
    assert task == ocp.Task(
        name="acrobot_swing_up", start=(0.0, 0.0), goal=(np.pi, 0.0), contacts=(), ground=False, N=3, T=4.0,
        q_lower=(-7.0, -3.0), q_upper=(7.0, 3.0), u_max=(5.0, np.inf), v_max=(np.inf, 20.0),
        actuated=("shoulder", "elbow"), grid=(0.0, 0.25, 0.5, 1.0), contact=ContactModel(F0=300.0, mu=0.5),
        constraints=(FootConstraint(Foot(mu=0.4), name="feet"),),
        costs=(ocp.Torque((1.0, 2.0)), ocp.PointHeight("tip", 3.0, relaxed=False, name="tip"), ocp.Acceleration(0.01),
               ocp.Velocity(0.1)))  # in the order written
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.0])


def test_a_file_without_name_or_contacts_takes_its_file_name_and_none(acrobot_copy):
    edited(edited(acrobot_copy, 'name = "acrobot_swing_up"\n', ""), "contacts = []\n", "")
    task, _ = task_file.load(acrobot_copy)
    assert task.name == "acrobot" and task.contacts == ()


BAD = [
    ("missing URDF", 'urdf = "acrobot.urdf"', 'urdf = "missing.urdf"',
     "urdf 'missing.urdf': no such file {dir}/missing.urdf"),
    ("unknown key", "ground = false", 'ground = false\ncolour = "red"',
     "unknown key 'colour'; the keys are urdf, points, gravity, name, start, goal, contacts, costs, constraints, "
     "contact, N, T, q_lower, q_upper, ground, grid, u_max, v_max, actuated"),
    ("wrong length", "start = [0.0, 0.0]", "start = [0.0, 0.0, 0.0]",
     "start has 3 entries, expected 2 (one per joint of acrobot: shoulder, elbow)"),
    ("weight length", "L_u = [1.0, 1.0]", "L_u = [1.0, 1.0, 1.0]", "costs.L_u: L_u weight has 3 entries for 2 joints"),
    ("bad TOML", "N = 40", "N = ", "not valid TOML: Invalid value (at line {line}, column 5)"),
    ("missing key", "start = [0.0, 0.0]", "", "missing key(s) start; a task file needs urdf, start, goal, costs"),
    ("unknown term type", "L_qd = 0.1", 'L_qd = {type = "Jerk", weight = 1.0}',
     "costs.L_qd: unknown type 'Jerk'; the types: Torque, Velocity, Acceleration, PointHeight"),
    ("a weight alone", "L_qd = 0.1", "L_yH = 1000.0", "costs.L_yH: only L_u, L_qd, L_qdd are a weight alone"),
    ("unknown term field", "L_qd = 0.1", "L_qd = {weight = 0.1, colour = 1}",
     "costs.L_qd: term Velocity has no field(s) ['colour']"),
    ("unknown point", "L_qd = 0.1", 'L_yH = {type = "PointHeight", point = "hand", weight = 1.0}',
     "costs.L_yH: acrobot has no point 'hand'"),
    ("unknown contact key", "N = 40", "N = 40\ncontact = {stiffness = 3.0}",
     "unknown key 'contact.stiffness'; the keys of [contact] are F0, kappa, mu, xdot_ref"),
    ("no limit as a string", "N = 40", 'N = 40\nu_max = ["inf", 1.0]', "Task.u_max[0] must be a number > 0 or inf"),
    ("unknown joint", "N = 40", 'N = 40\nactuated = ["wrist"]', "acrobot has no joint 'wrist'"),
    ("unknown frame", '"elbow", "tip"]', '"nose"]', "has no frame named 'nose'"),
]


@pytest.mark.parametrize("old, new, message", [case[1:] for case in BAD], ids=[case[0] for case in BAD])
def test_a_bad_file_is_named_in_one_line(acrobot_copy, old, new, message):
    edited(acrobot_copy, old, new)
    with pytest.raises(ValueError) as err:
        task_file.load(acrobot_copy)
    text = str(err.value)
    assert text.startswith(f"{acrobot_copy}: ") and "\n" not in text
    line = next((k + 1 for k, text_line in enumerate(acrobot_copy.read_text().splitlines())
                 if new and text_line.startswith(new.splitlines()[0])), None)  # where the edit is
    assert message.format(dir=acrobot_copy.parent, line=line) in text


def test_another_backend_than_pinocchio_is_named(acrobot_copy):
    with pytest.raises(ValueError, match="only the pinocchio backend loads, not closed_form"):
        task_file.load(acrobot_copy, backend="closed_form")


def test_resolve_takes_a_task_a_name_or_a_file():
    task, model = catalog.resolve(ACROBOT_TOML)
    assert task.name == "acrobot_swing_up" and model.name == "acrobot"
    assert catalog.resolve(task, model=model) == (task, model)
    assert catalog.resolve(task)[1] is robot.humanoid()  # a Task without a model: the humanoid
    with pytest.raises(ValueError, match="a task file brings its own robot"):
        catalog.resolve(ACROBOT_TOML, model=model)
    message = ("unknown task 'nope'; choose one of prone_to_standing, standing_to_prone, supine_to_standing, "
               "standing_to_supine or give a .toml task file")
    with pytest.raises(ValueError, match=message):
        catalog.resolve("nope")
