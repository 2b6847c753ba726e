"""The shipped URDF, the generic Pinocchio backend, and clear errors for bad input."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robot
from robot.params import HumanoidParams
from robot.pinocchio_backend import numeric_model
from robot.urdf import HUMANOID_URDF, humanoid_urdf


def test_shipped_urdf_is_generated_from_params():
    assert HUMANOID_URDF.read_text() == humanoid_urdf(HumanoidParams()), (
        "robot/humanoid.urdf is out of date: run `python -m robot.urdf`"
    )


def test_urdf_carries_table_31_and_41():
    model = pin.buildModelFromUrdf(str(HUMANOID_URDF))
    p = HumanoidParams()
    assert model.nq == 5
    np.testing.assert_allclose(model.lowerPositionLimit, p.q_lower)
    np.testing.assert_allclose(model.upperPositionLimit, p.q_upper)
    for k in range(5):
        inertia = model.inertias[k + 1]
        assert inertia.mass == pytest.approx(p.m[k])
        assert inertia.lever[0] == pytest.approx(p.a[k] - p.c[k])
        assert inertia.inertia[2, 2] == pytest.approx(p.i[k])


def test_custom_params_reach_both_backends():
    p = HumanoidParams(m=(7.0, 20.0, 30.0, 4.0, 3.0))
    q, v, a = np.full(5, 0.4), np.full(5, 0.3), np.full(5, -0.2)
    cf, pn = robot.humanoid("closed_form", p), robot.humanoid("pinocchio", p)
    assert cf.urdf_path is None and pn.urdf_path is None
    assert pn.total_mass == pytest.approx(64.0)
    np.testing.assert_allclose(np.array(cf.inverse_dynamics(q, v, a)), np.array(pn.inverse_dynamics(q, v, a)), atol=1e-9)
    default = robot.humanoid("closed_form")
    assert not np.allclose(np.array(default.inverse_dynamics(q, v, a)), np.array(cf.inverse_dynamics(q, v, a)))


def test_double_pendulum_against_numeric_pinocchio(double_pendulum_urdf, rng):
    model = robot.load_urdf(double_pendulum_urdf, points=["link3"])
    assert model.nq == 2 and model.extras["plane"] == (1, 2)
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.81])
    ref = numeric_model(double_pendulum_urdf.read_text(), (0.0, 0.0, -9.81))
    data = ref.createData()
    tip = ref.getFrameId("link3")
    for _ in range(30):
        q, v, a = rng.uniform(-np.pi, np.pi, 2), rng.normal(0, 2, 2), rng.normal(0, 5, 2)
        np.testing.assert_allclose(np.array(model.inverse_dynamics(q, v, a)).ravel(), pin.rnea(ref, data, q, v, a), atol=1e-10)
        M = pin.crba(ref, data, q)
        np.testing.assert_allclose(np.array(model.mass_matrix(q)), np.triu(M) + np.triu(M, 1).T, atol=1e-10)
        np.testing.assert_allclose(np.array(model.forward_dynamics(q, v, a)).ravel(), pin.aba(ref, data, q, v, a), atol=1e-9)
        pin.framesForwardKinematics(ref, data, q)
        np.testing.assert_allclose(np.array(model.points(q)).ravel(), data.oMf[tip].translation[[1, 2]], atol=1e-12)
        np.testing.assert_allclose(np.array(model.com(q)).ravel(), pin.centerOfMass(ref, data, q)[[1, 2]], atol=1e-12)


def test_default_points_are_the_joints(double_pendulum_urdf):
    model = robot.load_urdf(double_pendulum_urdf)
    assert model.point_names == ("joint1", "joint2")


# -- bad input -------------------------------------------------------------------------------

CHAIN = """<robot name="r">
  <link name="base"/>
  <joint name="j1" type="{type1}"><parent link="base"/><child link="l1"/><axis xyz="{axis1}"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="{parent2}"/><child link="l2"/><origin xyz="1 0 0"/>
    <axis xyz="{axis2}"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""


def write_chain(tmp_path, type1="revolute", axis1="0 0 1", axis2="0 0 1", parent2="l1"):
    path = tmp_path / "chain.urdf"
    path.write_text(CHAIN.format(type1=type1, axis1=axis1, axis2=axis2, parent2=parent2))
    return path


def test_a_valid_chain_loads(tmp_path):
    model = robot.load_urdf(write_chain(tmp_path))
    assert model.nq == 2 and model.extras["plane"] == (0, 1)


def test_missing_urdf(tmp_path):
    with pytest.raises(FileNotFoundError, match="URDF file not found: .*nothing.urdf"):
        robot.load_urdf(tmp_path / "nothing.urdf")


def test_malformed_urdf(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ValueError, match="malformed URDF .*broken.urdf"):
        robot.load_urdf(path)


def test_not_a_robot(tmp_path):
    path = tmp_path / "other.urdf"
    path.write_text("<sdf/>")
    with pytest.raises(ValueError, match="root element is <sdf>"):
        robot.load_urdf(path)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"axis2": "0 1 0"}, "not planar: joint 'j2' rotates about world axis y"),
        ({"axis2": "0 0.6 0.8"}, "not planar: joint 'j2' rotates about"),
        ({"axis2": "0 0 -1"}, "rotates about -z"),
        ({"parent2": "base"}, "not a serial chain: joint 'j2' hangs from"),
        ({"type1": "prismatic"}, "joint 'j1' is JointModelPZ, not revolute"),
        ({"type1": "continuous"}, "joint 'j1' .* has nq=2"),
    ],
)
def test_not_a_planar_serial_chain(tmp_path, change, message):
    with pytest.raises(ValueError, match=message):
        robot.load_urdf(write_chain(tmp_path, **change))


def test_unknown_point(tmp_path):
    with pytest.raises(ValueError, match="has no frame named 'toe'"):
        robot.load_urdf(write_chain(tmp_path), points=["toe"])


def test_unknown_backend():
    with pytest.raises(ValueError, match="unknown backend 'kane'; choose one of closed_form, pinocchio, lagrange"):
        robot.humanoid("kane")


def test_wrong_shaped_state(model):
    with pytest.raises(RuntimeError, match="mass_matrix"):
        model.mass_matrix(np.zeros(3))


def test_bad_params():
    with pytest.raises(ValueError, match="HumanoidParams.m must be finite and positive"):
        HumanoidParams(m=(1.0, 2.0, float("nan"), 1.0, 1.0))
    with pytest.raises(ValueError, match="HumanoidParams.c has 4 entries, expected 5"):
        HumanoidParams(c=(0.1, 0.1, 0.1, 0.1))
