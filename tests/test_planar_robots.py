"""Any planar robot a user brings: continuous and prismatic joints, any plane, joints without a
motor, URDF limits; the acrobot and cart-pole swing-ups through the same builder, schemes and viz."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402
import pytest  # noqa: E402

import ocp  # noqa: E402
import robot  # noqa: E402
from ocp.formulation import limit_bounds  # noqa: E402
from ocp.problem import Problem  # noqa: E402
from robot.pinocchio_backend import numeric_model  # noqa: E402
from robot.urdf import example_robot_urdf  # noqa: E402

ACROBOT = robot.EXAMPLES / "acrobot.urdf"
CARTPOLE = robot.EXAMPLES / "cartpole.urdf"
ACROBOT_POINTS = ["shoulder", "elbow", "tip"]
CARTPOLE_POINTS = ["cart", "tip"]


def acrobot():
    return robot.load_urdf(ACROBOT, points=ACROBOT_POINTS)


def cartpole():
    return robot.load_urdf(CARTPOLE, points=CARTPOLE_POINTS)


def continuous_pendulum_urdf():
    return example_robot_urdf("double_pendulum_description", "double_pendulum_continuous.urdf")


def acrobot_task(**changes):
    values = dict(name="acrobot_swing_up", start=(0.0, 0.0), goal=(np.pi, 0.0), contacts=(), ground=False,
                  costs=(ocp.Torque(weight=(1.0, 1.0)), ocp.Velocity(0.1)), N=40, T=4.0)
    return ocp.Task(**{**values, **changes})


def cartpole_task(**changes):
    values = dict(name="cartpole_swing_up", start=(0.0, 0.0), goal=(0.0, np.pi), contacts=(), ground=False,
                  costs=(ocp.Torque(weight=(1.0, 1.0)),), N=40, T=3.0)
    return ocp.Task(**{**values, **changes})


def pinocchio_q(model, ref: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of our q: (cos q, sin q) for a continuous joint."""
    out = []
    for j, kind in enumerate(model.joint_kinds):
        out += [np.cos(q[j]), np.sin(q[j])] if kind == "continuous" else [q[j]]
    assert len(out) == ref.nq
    return np.array(out)


def assert_matches_numeric_pinocchio(model, path, frames, rng, gravity=(0.0, 0.0, -9.81)):
    """Our model (q the angle, plane coordinates) against numeric Pinocchio on the user's own
    URDF (continuous joints as (cos, sin), world coordinates) at seeded random states."""
    basis = model.extras["plane_basis"]
    ref = numeric_model(path.read_text(), gravity)
    data = ref.createData()
    for _ in range(20):
        q, v, a = rng.uniform(-np.pi, np.pi, model.nq), rng.normal(0, 2, model.nq), rng.normal(0, 5, model.nq)
        qp = pinocchio_q(model, ref, q)
        np.testing.assert_allclose(np.array(model.inverse_dynamics(q, v, a)).ravel(), pin.rnea(ref, data, qp, v, a),
                                   atol=1e-10)
        M = pin.crba(ref, data, qp)
        np.testing.assert_allclose(np.array(model.mass_matrix(q)), np.triu(M) + np.triu(M, 1).T, atol=1e-10)
        np.testing.assert_allclose(np.array(model.forward_dynamics(q, v, a)).ravel(), pin.aba(ref, data, qp, v, a),
                                   rtol=1e-9, atol=1e-9)
        pin.computeJointJacobians(ref, data, qp)
        pin.framesForwardKinematics(ref, data, qp)
        for k, frame in enumerate(frames):
            fid = ref.getFrameId(frame)
            np.testing.assert_allclose(np.array(model.points(q))[:, k], basis @ data.oMf[fid].translation, atol=1e-12)
            J = pin.getFrameJacobian(ref, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            np.testing.assert_allclose(np.array(model.point_jacobian(q, k)), basis @ J, atol=1e-12)
        np.testing.assert_allclose(np.array(model.com(q)).ravel(), basis @ pin.centerOfMass(ref, data, qp), atol=1e-12)


# -- loading ---------------------------------------------------------------------------------------


def test_continuous_double_pendulum_matches_numeric_pinocchio(rng):
    path = continuous_pendulum_urdf()
    model = robot.load_urdf(path, points=["joint1", "joint2", "link2"])
    assert model.nq == 2 and model.joint_kinds == ("continuous", "continuous")
    # Its <limit> entries are all 0 (the exporter's placeholder): no bounds, both joints driven.
    np.testing.assert_array_equal(model.q_lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(model.q_upper, [np.inf, np.inf])
    assert model.actuated == (True, True) and np.all(np.isinf(model.u_max)) and np.all(np.isinf(model.v_max))
    np.testing.assert_array_equal(model.extras["plane_basis"], [[0, 1, 0], [0, 0, 1]])
    assert_matches_numeric_pinocchio(model, path, ["joint1", "joint2", "link2"], rng)


def test_acrobot_in_the_xz_plane(rng):
    model = acrobot()
    assert model.joint_names == ("shoulder", "elbow") and model.joint_kinds == ("continuous", "continuous")
    # About +y: plane coordinates (-x, z), z up, so gravity (world -z) points down in the plane.
    np.testing.assert_array_equal(model.extras["plane_basis"], [[-1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.81])
    assert model.actuated == (False, True)  # shoulder effort limit 0: no motor
    np.testing.assert_array_equal(model.u_max, [np.inf, 30.0])
    np.testing.assert_array_equal(model.v_max, [30.0, 30.0])
    np.testing.assert_array_equal(model.q_lower, [-np.inf, -np.inf])
    np.testing.assert_allclose(np.array(model.points([0.0, 0.0])), [[0, 0, 0], [0, -1, -2]], atol=1e-15)
    # A positive shoulder angle turns the arm counterclockwise in (e1, e2): from down towards +e1.
    np.testing.assert_allclose(np.array(model.points([np.pi / 2, 0.0])), [[0, 1, 2], [0, 0, 0]], atol=1e-12)
    # Upright and at rest is an equilibrium: no torque needed.
    np.testing.assert_allclose(np.array(model.gravity([np.pi, 0.0])).ravel(), 0.0, atol=1e-12)
    assert_matches_numeric_pinocchio(model, ACROBOT, ACROBOT_POINTS, rng)


def test_cartpole_prismatic_cart(rng):
    model = cartpole()
    assert model.joint_kinds == ("prismatic", "continuous") and model.actuated == (True, False)
    np.testing.assert_array_equal(model.q_lower, [-2.0, -np.inf])
    np.testing.assert_array_equal(model.q_upper, [2.0, np.inf])
    np.testing.assert_array_equal(model.u_max, [40.0, np.inf])
    np.testing.assert_array_equal(model.v_max, [5.0, 30.0])
    # The cart slides along world +x, which is -e1.
    np.testing.assert_allclose(np.array(model.points([0.3, 0.0])), [[-0.3, -0.3], [0.0, -1.0]], atol=1e-12)
    # The cart's force moves the total mass: M[0, 0] = 1 + 0.5 kg.
    assert float(model.mass_matrix([0.0, 0.7])[0, 0]) == pytest.approx(1.5)
    assert_matches_numeric_pinocchio(model, CARTPOLE, CARTPOLE_POINTS, rng)


def test_a_tilted_plane_is_found_and_gravity_projected_into_it(tmp_path, rng):
    # The acrobot turned by 0.4 rad about x: its joints turn about (0, cos 0.4, sin 0.4).
    text = ACROBOT.read_text().replace(
        '<link name="base">',
        '<link name="stand"/>\n  <joint name="tilt" type="fixed"><parent link="stand"/><child link="base"/>'
        '<origin xyz="0 0 0" rpy="0.4 0 0"/></joint>\n  <link name="base">')
    path = tmp_path / "tilted.urdf"
    path.write_text(text)
    model = robot.load_urdf(path, points=ACROBOT_POINTS)
    np.testing.assert_allclose(model.extras["normal"], [0.0, np.cos(0.4), np.sin(0.4)], atol=1e-12)
    # Only the in-plane part of world -z acts: 9.81 cos 0.4, straight down the plane.
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.81 * np.cos(0.4)], atol=1e-12)
    projected = np.array([0.0, 0.0, -9.81]) - (-9.81 * np.sin(0.4)) * model.extras["normal"]
    assert_matches_numeric_pinocchio(model, path, ACROBOT_POINTS, rng, gravity=projected)


# -- bad input ----------------------------------------------------------------------------------------


def _edited(tmp_path, old: str, new: str, source=ACROBOT):
    text = source.read_text()
    assert old in text
    path = tmp_path / "robot.urdf"
    path.write_text(text.replace(old, new))
    return path


LINK = ('<link name="{name}"><inertial><origin xyz="0 0 -0.5"/><mass value="1"/>'
        '<inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>')


@pytest.mark.parametrize("old, new, message", [
    ('<link name="tip"/>', '<link name="tip"/>\n  <joint name="second_arm" type="continuous"><parent link="base"/>'
     '<child link="extra"/><axis xyz="0 1 0"/></joint>' + LINK.format(name="extra"),
     "not a serial chain: it branches at link 'base', which carries the moving joints 'shoulder', 'second_arm'"),
    ('name="shoulder" type="continuous"', 'name="shoulder" type="floating"', "joint 'shoulder' is floating; a planar chain"),
    ('name="elbow" type="continuous"', 'name="elbow" type="planar"', "joint 'elbow' is planar; a planar chain"),
    ('<axis xyz="0 1 0"/>\n    <limit effort="30"', '<axis xyz="1 0 0"/>\n    <limit effort="30"',
     "not planar: joint 'elbow' rotates about x, joint 'shoulder' before it about y"),
    ('<axis xyz="0 1 0"/>\n    <limit effort="30"', '<axis xyz="0 -1 0"/>\n    <limit effort="30"',
     "joint 'elbow' rotates about -y, joint 'shoulder' about y; flip its axis"),
    ('<mass value="1"/>\n      <inertia ixx="0.0833" ixy="0" ixz="0" iyy="0.0833" iyz="0" izz="0.001"/>\n    </inertial>\n'
     '    <visual>\n      <origin xyz="0 0 -0.5" rpy="0 0 0"/>\n      <geometry><box size="0.05',
     '<mass value="0"/>\n      <inertia ixx="0.0833" ixy="0" ixz="0" iyy="0.0833" iyz="0" izz="0.001"/>\n    </inertial>\n'
     '    <visual>\n      <origin xyz="0 0 -0.5" rpy="0 0 0"/>\n      <geometry><box size="0.05',
     r"link 'lower_link' \(child of joint 'elbow'\) and the links fixed to it \(tip\) have mass 0"),
    ('iyy="0.0833" iyz="0" izz="0.001"/>\n    </inertial>\n    <visual>\n      <origin xyz="0 0 -0.5" rpy="0 0 0"/>\n'
     '      <geometry><box size="0.06', 'iyy="-0.0833" iyz="0" izz="0.001"/>\n    </inertial>\n    <visual>\n'
     '      <origin xyz="0 0 -0.5" rpy="0 0 0"/>\n      <geometry><box size="0.06',
     r"link 'upper_link' \(child of joint 'shoulder'\) has negative inertia iyy=-0.0833"),
    ('<limit effort="30" velocity="30"/>', '<limit effort="-30" velocity="30"/>',
     "joint 'elbow' has a negative effort limit -30"),
])
def test_bad_urdf_names_the_joint_or_link(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        robot.load_urdf(_edited(tmp_path, old, new), points=ACROBOT_POINTS)


@pytest.mark.parametrize("old, new, message", [
    ('<axis xyz="1 0 0"/>', '<axis xyz="0 1 0"/>',
     "not planar: prismatic joint 'slider' slides along y, out of the plane perpendicular to y"),
    ('lower="-2" upper="2"', 'lower="2" upper="-2"',
     "prismatic joint 'slider' has limits lower=2, upper=-2: it cannot move"),
    ('<limit lower="-2" upper="2" effort="40" velocity="5"/>', '',
     "prismatic joint 'slider' has no <limit>"),
])
def test_bad_cartpole_names_the_joint(tmp_path, old, new, message):
    with pytest.raises(ValueError, match=message):
        robot.load_urdf(_edited(tmp_path, old, new, CARTPOLE), points=CARTPOLE_POINTS)


def test_bad_actuation_in_the_task():
    model = acrobot()
    with pytest.raises(ValueError, match=r"acrobot has no joint 'wrist'; its joints are \['shoulder', 'elbow'\]"):
        Problem(acrobot_task(actuated=("wrist",)), model=model)
    with pytest.raises(ValueError, match=r"Task.u_max\[1\] must be a number > 0 or inf"):
        acrobot_task(u_max=(np.inf, -1.0))
    with pytest.raises(ValueError, match="Task.actuated must be a sequence of joint names"):
        acrobot_task(actuated="elbow")
    with pytest.raises(ValueError, match=r"humanoid \(closed_form backend\) has no joint names"):
        Problem(ocp.humanoid_task("supine_to_standing").with_options(actuated=("knee",)), robot.humanoid("closed_form"))


def test_the_multibody_scheme_names_a_prismatic_joint():
    with pytest.raises(ValueError, match="the multibody scheme has revolute joints only: joint 'slider'"):
        Problem(cartpole_task(), model=cartpole(), transcription="multibody").solve(pseudo_static=False)


def test_limits_become_variable_bounds():
    model = acrobot()
    task = acrobot_task(N=4)
    problem = Problem(task, model=model)
    layout = problem.layout()
    lbx, ubx = problem.scheme.bounds(layout, *ocp.formulation.joint_bounds(model, task), task.start, task.goal)
    lo, hi = (layout.unpack(b) for b in limit_bounds(layout, lbx, ubx, model, task))
    np.testing.assert_array_equal(lo["u"][:, 0], 0.0)  # the shoulder has no motor
    np.testing.assert_array_equal(hi["u"][:, 0], 0.0)
    np.testing.assert_array_equal(hi["u"][:, 1], 30.0)
    np.testing.assert_array_equal(hi["v"][1:-1], 30.0)
    np.testing.assert_array_equal(hi["v"][[0, -1]], 0.0)  # at rest at both ends, as before
    np.testing.assert_array_equal(lo["q"][1:-1], -np.inf)  # continuous joints: unbounded
    # The task overrides: both joints driven, the shoulder up to 5 N m, no speed limit.
    task = acrobot_task(N=4, actuated=("shoulder", "elbow"), u_max=(5.0, np.inf), v_max=(np.inf, np.inf))
    lo, hi = (layout.unpack(b) for b in limit_bounds(layout, lbx, ubx, model, task))
    np.testing.assert_array_equal(hi["u"], np.tile([5.0, np.inf], (4, 1)))
    np.testing.assert_array_equal(lo["v"][1:-1], -np.inf)


def test_task_limits_survive_json():
    import json

    from ocp.storage import dumps_json

    task = acrobot_task(actuated=("elbow",), u_max=(np.inf, 12.0), v_max=(20.0, np.inf))  # inf is null in JSON
    assert ocp.Task.from_dict(json.loads(dumps_json(task.to_dict()))) == task


# -- swing-ups -----------------------------------------------------------------------------------------


def tip_height(result) -> float:
    return float(result.points[-1, 1, result.point_names.index("tip")])


@pytest.mark.solve
@pytest.mark.parametrize("transcription", ["midpoint", "hermite_simpson", "multibody"])
def test_acrobot_swings_up_with_a_passive_shoulder(transcription):
    result = Problem(acrobot_task(), model=acrobot(), transcription=transcription).solve(pseudo_static=False)
    assert result.success, result.summary()
    assert result.validation["ok"], result.validation["notes"]
    np.testing.assert_allclose(result.q[-1], [np.pi, 0.0], atol=1e-9)
    np.testing.assert_array_equal(result.v[-1], 0.0)
    assert tip_height(result) == pytest.approx(2.0, abs=1e-9)  # upright
    assert np.all(result.u[:, 0] == 0.0)  # exactly: the shoulder has no motor
    assert 0.5 < np.abs(result.u[:, 1]).max() <= 30.0 + 1e-6  # the elbow does the work, within its limit
    assert np.abs(result.v).max() <= 30.0 + 1e-6


@pytest.mark.solve
@pytest.mark.parametrize("transcription", ["midpoint", "hermite_simpson"])
def test_cartpole_swings_up_with_a_passive_pole(transcription):
    result = Problem(cartpole_task(), model=cartpole(), transcription=transcription).solve(pseudo_static=False)
    assert result.success, result.summary()
    assert result.validation["ok"], result.validation["notes"]
    np.testing.assert_allclose(result.q[-1], [0.0, np.pi], atol=1e-9)
    np.testing.assert_array_equal(result.v[-1], 0.0)
    assert tip_height(result) == pytest.approx(1.0, abs=1e-9)
    assert np.all(result.u[:, 1] == 0.0)
    assert np.abs(result.u[:, 0]).max() <= 40.0 + 1e-6 and np.abs(result.q[:, 0]).max() <= 2.0 + 1e-6


@pytest.mark.solve
def test_a_task_velocity_limit_binds():
    model = cartpole()
    free = Problem(cartpole_task(), model=model).solve(pseudo_static=False)
    limited = Problem(cartpole_task(v_max=(1.8, np.inf)), model=model).solve(pseudo_static=False)
    assert free.success and limited.success, limited.summary()
    assert np.abs(free.v[:, 0]).max() > 2.0  # without it the cart goes faster ...
    assert np.abs(limited.v[:, 0]).max() <= 1.8 + 1e-6  # ... with it, it does not
    assert sum(limited.costs.values()) > sum(free.costs.values())


@pytest.mark.solve
def test_continuous_double_pendulum_swings_up_as_an_acrobot():
    """The task takes the shoulder's motor away (``actuated=``): example-robot-data's pendulum
    becomes an acrobot, swung up from hanging to upright."""
    model = robot.load_urdf(continuous_pendulum_urdf(), points=["joint1", "joint2"])
    task = ocp.Task("pendulum_swing_up", start=(np.pi, 0.0), goal=(0.0, 0.0), contacts=(), ground=False,
                    costs=(ocp.Torque(weight=(1.0, 1.0)), ocp.Velocity(0.01)), N=40, T=3.0, actuated=("joint2",))
    result = Problem(task, model=model).solve(pseudo_static=False)
    assert result.success, result.summary()
    assert np.all(result.u[:, 0] == 0.0) and np.abs(result.u[:, 1]).max() > 0.01
    top = result.points[:, 1, 1]
    assert top[0] == pytest.approx(-0.065) and top[-1] == pytest.approx(0.135)


# -- viz --------------------------------------------------------------------------------------------


@pytest.mark.solve
def test_figures_and_animation_of_the_swing_ups(tmp_path):
    from test_viz import not_blank, orange_pixels, screenshot

    from viz import write_outputs

    for name, model, task in (("acrobot", acrobot(), acrobot_task()), ("cartpole", cartpole(), cartpole_task())):
        result = Problem(task, model=model).solve(pseudo_static=False)
        paths = write_outputs(result, tmp_path / name)
        # No heel or hand figure: these robots have neither feet nor hands.
        assert {p.name for p in paths} == {"filmstrip.png", "states_inputs.png", "costs.png", "fidelity.png",
                                           "animation.html"}
        for path in paths[:-1]:
            assert not_blank(path), path
        page = tmp_path / name / "animation.html"
        # These robots are thin (about 200 orange pixels): on a loaded machine headless Chromium can
        # take its screenshot before the scene is drawn (under 50, as an empty page), so the best
        # of three shots counts; a page that never draws the robot still fails.
        drawn = 0
        for shot in range(3):
            screenshot(page, tmp_path / f"{name}{shot}.png")
            drawn = max(drawn, orange_pixels(tmp_path / f"{name}{shot}.png"))
            if drawn > 100:
                break
        assert drawn > 100, name  # the orange lower link or pole


@pytest.mark.solve
def test_any_frame_is_a_contact_point(tmp_path):
    """The acrobot mounted 2 cos(0.4) m above the ground, both joints driven, its tip on the
    ground at the start and the goal: the smooth ground model acts on the tip, at height e2 = 0."""
    height = float(2 * np.cos(0.4))
    path = _edited(tmp_path, '<link name="base">',
                   f'<link name="stand"/>\n  <joint name="mount" type="fixed"><parent link="stand"/><child link="base"/>'
                   f'<origin xyz="0 0 {height!r}"/></joint>\n  <link name="base">')
    model = robot.load_urdf(path, points=ACROBOT_POINTS)
    task = ocp.Task("tip_on_the_ground", start=(0.4, -0.8), goal=(-0.4, 0.8), contacts=("tip",),
                    actuated=("shoulder", "elbow"), costs=(ocp.Torque(weight=(1.0, 1.0)),), N=30, T=2.0)
    result = Problem(task, model=model).solve()
    assert result.success and result.validation["ok"], result.summary()
    k = result.point_names.index("tip")
    assert result.points[0, 1, k] == pytest.approx(0.0, abs=1e-12)
    normal = result.forces[:, k, 1]
    tip = (result.points[1:, 1, k] + result.points[:-1, 1, k]) / 2  # over each interval
    assert normal.max() > 10.0  # the ground pushes on the tip where it touches ...
    assert np.all(normal[tip > 0.2] < 1e-3 * normal.max())  # ... and not where it is well off it
