"""The shipped URDF, the generic Pinocchio backend, and clear errors for bad input."""

from __future__ import annotations

import os
import re
import resource
import signal
import subprocess
import sys
import warnings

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
    # Joints about +x: the plane coordinates are (y, z), z up.
    assert model.nq == 2
    np.testing.assert_array_equal(model.extras["plane_basis"], [[0, 1, 0], [0, 0, 1]])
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

INERTIAL = '<inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>'

CHAIN = """<robot name="r">
  <link name="base"/>
  <joint name="j1" type="{type1}"><parent link="base"/><child link="l1"/><axis xyz="{axis1}"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l1">{l1}</link>
  <joint name="j2" type="revolute"><parent link="{parent2}"/><child link="l2"/><origin xyz="1 0 0"/>
    <axis xyz="{axis2}"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="l2">{l2}</link>{extra}
</robot>
"""

# The chain moves in the x-y plane: gravity has to be given (the default, world -z, is
# perpendicular to that plane).
G_XY = (0.0, -9.81, 0.0)


def write_chain(tmp_path, type1="revolute", axis1="0 0 1", axis2="0 0 1", parent2="l1", l1=INERTIAL,
                l2=INERTIAL, extra=""):
    path = tmp_path / "chain.urdf"
    path.write_text(CHAIN.format(type1=type1, axis1=axis1, axis2=axis2, parent2=parent2, l1=l1, l2=l2,
                                 extra=extra))
    return path


def fixed_link(name, parent, inertial="", xyz="1 0 0"):
    """A link attached to `parent` by a fixed joint named `name`_mount."""
    return (f'\n  <joint name="{name}_mount" type="fixed"><parent link="{parent}"/><child link="{name}"/>'
            f'<origin xyz="{xyz}"/></joint>\n  <link name="{name}">{inertial}</link>')


def inertial(mass="1", com="0 0 0", ixx="1", iyy="1", izz="1"):
    return (f'<inertial><origin xyz="{com}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" iyy="{iyy}" izz="{izz}" ixy="0" ixz="0" iyz="0"/></inertial>')


def test_a_valid_chain_loads(tmp_path):
    model = robot.load_urdf(write_chain(tmp_path), gravity=G_XY)
    assert model.nq == 2
    np.testing.assert_array_equal(model.extras["plane_basis"], [[1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.81])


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


def test_a_directory_is_not_a_urdf(tmp_path):
    with pytest.raises(ValueError, match=f"URDF path is not a file: {re.escape(str(tmp_path))}$"):
        robot.load_urdf(tmp_path)


PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010806000000 1f15c4890000000d49444154789c63f8cfc0f01f00"
    "05000201 a5f6450a0000000049454e44ae426082".replace(" ", "")
)


@pytest.mark.parametrize(
    "content",
    [np.random.default_rng(7).bytes(1024), PNG, b"\0" * 1024, "<robot/>".encode("utf-16")],
    ids=["random", "png", "nul", "utf16"],
)
def test_binary_file_is_not_a_urdf(tmp_path, content):
    path = tmp_path / "robot.urdf"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=rf"^not a URDF \(not UTF-8 text\): {re.escape(str(path))}$"):
        robot.load_urdf(path)


@pytest.mark.parametrize("content", [b"", b" \n\t\n"], ids=["empty", "blank"])
def test_empty_file_is_not_a_urdf(tmp_path, content):
    path = tmp_path / "robot.urdf"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=rf"^not a URDF \(empty file\): {re.escape(str(path))}$"):
        robot.load_urdf(path)


def test_a_urdf_with_a_byte_order_mark_loads(tmp_path):
    path = write_chain(tmp_path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert robot.load_urdf(path, gravity=G_XY).nq == 2


@pytest.mark.parametrize(
    "change, message",
    [
        ({"axis2": "0 1 0"}, "not planar: joint 'j2' rotates about y, joint 'j1' before it about z"),
        ({"axis2": "0 0.6 0.8"}, r"not planar: joint 'j2' rotates about \(0, 0.6, 0.8\)"),
        ({"axis2": "0 0 -1"}, "joint 'j2' rotates about -z, joint 'j1' about z; flip its axis"),
        ({"parent2": "base"}, "not a serial chain: it branches at link 'base', which carries the moving joints 'j1', 'j2'"),
        ({"type1": "prismatic"}, "not planar: prismatic joint 'j1' slides along z, out of the plane perpendicular to z"),
        ({"type1": "floating"}, "joint 'j1' is floating; a planar chain has only revolute, continuous, prismatic"),
        ({"type1": "planar"}, "joint 'j1' is planar; a planar chain has only"),
    ],
)
def test_not_a_planar_serial_chain(tmp_path, change, message):
    with pytest.raises(ValueError, match=message):
        robot.load_urdf(write_chain(tmp_path, **change))


@pytest.mark.parametrize("change, joint", [
    ({"axis1": "0 0 0"}, "j1"),
    ({"axis1": "0 0 0", "type1": "prismatic"}, "j1"),
    ({"axis1": "0 0 0", "type1": "continuous"}, "j1"),
    ({"axis2": "0 0 0"}, "j2"),
])
def test_a_zero_axis_is_named_without_a_warning(tmp_path, change, joint):
    message = rf"chain\.urdf: joint '{joint}' has a zero axis \(<axis xyz=\"0 0 0\"/>\)"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division by the zero length on the way
        with pytest.raises(ValueError, match=message):
            robot.load_urdf(write_chain(tmp_path, **change))


def test_unknown_point(tmp_path):
    with pytest.raises(ValueError, match="has no frame named 'toe'"):
        robot.load_urdf(write_chain(tmp_path), points=["toe"], gravity=G_XY)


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


# -- gravity in the plane of motion ------------------------------------------------------------

# One link about +y hanging from the origin, its centre of mass at (0, 0, -L) for q = 0: the
# pendulum/acrobot convention, drawn in the x-z plane.
PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <joint name="swing" type="revolute"><parent link="base"/><child link="bob"/><axis xyz="0 1 0"/>
    <limit lower="-4" upper="4" effort="1" velocity="1"/></joint>
  <link name="bob"><inertial><origin xyz="0 0 -{L}"/><mass value="{m}"/>
    <inertia ixx="0.01" iyy="{I}" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
</robot>
"""
L, M, I_COM = 0.5, 2.0, 0.03


@pytest.fixture
def pendulum_urdf(tmp_path):
    path = tmp_path / "pendulum.urdf"
    path.write_text(PENDULUM.format(L=L, m=M, I=I_COM))
    return path


def test_xz_pendulum_falls_along_world_minus_z(pendulum_urdf):
    model = robot.load_urdf(pendulum_urdf)
    # Plane coordinates are (-x, z) (right-handed about y, z up): world -z is (0, -9.81) there.
    np.testing.assert_array_equal(model.extras["plane_basis"], [[-1, 0, 0], [0, 0, 1]])
    np.testing.assert_allclose(model.gravity_vector, [0.0, -9.81])
    # Hanging straight down: no gravity torque.
    assert float(model.gravity([0.0])) == pytest.approx(0.0, abs=1e-12)
    # Rotated by +pi/2 about +y the bob is at (-L, 0, 0); gravity's torque about +y is
    # r x F = (-L e_x) x (-m g e_z) = -m g L e_y, pulling it back to q = 0. The model's gravity
    # term g(q) (M a + C v + g = tau) is minus that torque, so holding it there takes +m g L.
    q = [np.pi / 2]
    assert float(model.gravity(q)) == pytest.approx(M * 9.81 * L)
    assert float(model.forward_dynamics(q, [0.0], [0.0])) == pytest.approx(-M * 9.81 * L / (I_COM + M * L**2))
    ref = numeric_model(pendulum_urdf.read_text(), (0.0, 0.0, -9.81))
    data = ref.createData()
    for angle in np.linspace(-3, 3, 7):
        np.testing.assert_allclose(float(model.gravity([angle])), pin.computeGeneralizedGravity(ref, data, np.array([angle]))[0], atol=1e-12)


def test_given_gravity_in_the_plane_is_used(pendulum_urdf):
    model = robot.load_urdf(pendulum_urdf, gravity=(-3.0, 0.0, -4.0))
    np.testing.assert_allclose(model.gravity_vector, [3.0, -4.0])
    assert float(model.gravity([0.0])) == pytest.approx(-M * 3.0 * L)


def test_zero_gravity_given_explicitly_loads(tmp_path):
    model = robot.load_urdf(write_chain(tmp_path), gravity=(0.0, 0.0, 0.0))
    np.testing.assert_array_equal(model.gravity_vector, [0.0, 0.0])
    np.testing.assert_allclose(np.array(model.gravity([0.3, -0.2])).ravel(), 0.0, atol=1e-12)


def test_default_gravity_perpendicular_to_the_plane(tmp_path):
    with pytest.raises(ValueError, match=(
        r"chain.urdf: the default gravity \(0, 0, -9.81\) is perpendicular to the plane of motion "
        r"\(x, y\) of its joints about z; pass gravity= in that plane, e.g. gravity=\(0, -9.81, 0\)"
    )):
        robot.load_urdf(write_chain(tmp_path))


def test_given_gravity_perpendicular_to_the_plane(pendulum_urdf):
    with pytest.raises(ValueError, match=(
        r"pendulum.urdf: gravity \(0, -9.81, 0\) is perpendicular to the plane of motion \(-x, z\) "
        r"of its joints about y; pass gravity="
    )):
        robot.load_urdf(pendulum_urdf, gravity=(0.0, -9.81, 0.0))


def test_gravity_along_the_joint_axis(pendulum_urdf):
    with pytest.raises(ValueError, match=(
        r"pendulum.urdf: gravity \(1, -2, -9.81\) has a component -2 along the joint axis y, out of "
        r"the plane of motion \(-x, z\); pass gravity= in that plane, e.g. its projection "
        r"gravity=\(1, 0, -9.81\)"
    )):
        robot.load_urdf(pendulum_urdf, gravity=(1.0, -2.0, -9.81))


@pytest.mark.parametrize("gravity", [(0.0, -9.81), (0.0, float("nan"), 0.0)])
def test_gravity_must_be_three_finite_numbers(tmp_path, gravity):
    with pytest.raises(ValueError, match="gravity must be 3 finite numbers"):
        robot.load_urdf(write_chain(tmp_path), gravity=gravity)


# -- mass and inertia ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, message",
    [
        ({"l2": ""}, r"link 'l2' \(child of joint 'j2'\) has no <inertial>; a moving link needs mass > 0, "
                     "else the mass matrix is singular"),
        ({"l2": inertial(mass="0")}, r"link 'l2' \(child of joint 'j2'\) has mass 0; a moving link needs mass > 0"),
        ({"l1": inertial(mass="0", ixx="0", iyy="0", izz="0")}, r"link 'l1' \(child of joint 'j1'\) has mass 0;"),
        ({"l2": "", "extra": fixed_link("tip", "l2")},
         r"link 'l2' \(child of joint 'j2'\) and the links fixed to it \(tip\) have no <inertial>"),
        ({"l2": inertial(mass="-1")}, r"link 'l2' \(child of joint 'j2'\) has negative mass -1$"),
        ({"extra": fixed_link("tip", "l2", inertial(mass="-0.5"))},
         r"link 'tip' \(child of joint 'tip_mount'\) has negative mass -0.5$"),
        ({"l2": inertial(mass="inf")}, r"link 'l2' \(child of joint 'j2'\) has mass value='inf', not a finite number"),
        ({"l2": inertial(mass="heavy")}, r"link 'l2' \(child of joint 'j2'\) has mass value='heavy', not a finite number"),
        ({"l2": inertial(izz="-1")}, r"link 'l2' \(child of joint 'j2'\) has negative inertia izz=-1$"),
        ({"l2": inertial(ixx="-0.1")}, r"link 'l2' \(child of joint 'j2'\) has negative inertia ixx=-0.1$"),
        ({"l1": inertial(iyy="nan")}, r"link 'l1' \(child of joint 'j1'\) has inertia iyy='nan', not a finite number"),
        ({"extra": fixed_link("tip", "base", inertial(izz="-2"))}, r"link 'tip' \(child of joint 'tip_mount'\) has negative inertia izz=-2"),
        ({"l2": inertial(izz="0")},
         r"link 'l2' \(child of joint 'j2'\) has no rotational inertia about the joint axis \(world z\): its "
         "centre of mass is on the axis and its inertia about it is 0, so the mass matrix is singular"),
        ({"l2": inertial(com="0 0 0.3", izz="0")}, r"link 'l2' \(child of joint 'j2'\) has no rotational inertia"),
    ],
    ids=["no-inertial", "zero-mass", "zero-mass-first", "no-inertial-with-fixed", "negative-mass",
         "negative-mass-fixed", "inf-mass", "text-mass", "negative-izz", "negative-ixx", "nan-iyy",
         "negative-izz-on-base", "no-axis-inertia", "com-along-axis"],
)
def test_bad_mass_or_inertia(tmp_path, change, message):
    path = write_chain(tmp_path, **change)
    with pytest.raises(ValueError, match=rf"^URDF {re.escape(str(path))}: {message}"):
        robot.load_urdf(path, gravity=G_XY)


def test_the_humanoid_with_a_massless_thigh_is_caught(tmp_path):
    # Its massless point links (ankle ... hand) load; a massless moving link does not.
    text = HUMANOID_URDF.read_text()
    thigh = text.index('<link name="thigh">')
    mass = text.index("<mass value=", thigh)
    path = tmp_path / "humanoid.urdf"
    path.write_text(text[:mass] + '<mass value="0"/>' + text[text.index("\n", mass):])
    assert robot.load_urdf(HUMANOID_URDF, gravity=G_XY).nq == 5
    with pytest.raises(ValueError, match=(
        r"humanoid.urdf: link 'thigh' \(child of joint 'knee_joint'\) and the links fixed to it \(hip\) "
        "have mass 0; a moving link needs mass > 0"
    )):
        robot.load_urdf(path, gravity=G_XY)


def test_massless_links_fixed_to_moving_ones_load(tmp_path):
    # A massless point link (a contact frame, like the humanoid's hand) on l2, and a massless l2
    # whose mass sits in a link fixed to it: Pinocchio merges both into l2's body.
    extra = fixed_link("tip", "l2") + fixed_link("weight", "l2", inertial(mass="2", com="0 0 0"), xyz="0.5 0 0")
    model = robot.load_urdf(write_chain(tmp_path, l2=inertial(mass="0", ixx="0", iyy="0", izz="0"), extra=extra),
                            points=["tip"], gravity=G_XY)
    assert model.total_mass == pytest.approx(3.0)
    M = np.array(model.mass_matrix([0.2, 0.4]))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    np.testing.assert_allclose(np.array(model.points([0.0, 0.0])).ravel(), [2.0, 0.0], atol=1e-12)


def test_a_point_mass_off_the_axis_loads(tmp_path):
    model = robot.load_urdf(write_chain(tmp_path, l2=inertial(com="0.5 0 0", ixx="0", iyy="0", izz="0")), gravity=G_XY)
    assert np.all(np.linalg.eigvalsh(np.array(model.mass_matrix([0.1, 0.7]))) > 0)


def test_a_temporary_folder_that_cannot_be_written_is_named(tmp_path):
    """The native part hands its Functions over as files in a temporary folder, and casadi's save
    does not check its writes: under a file-size limit the error says where and why (with an empty
    cache, so that the model is built, not read back)."""
    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    out = subprocess.run([sys.executable, "-c", "import robot; robot.humanoid('pinocchio')"], capture_output=True,
                         text=True, preexec_fn=limited,
                         env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "GETUP_CACHE": str(tmp_path / "cache")})
    assert out.returncode != 0
    assert "the Pinocchio backend could not read back the casadi Functions it wrote into" in out.stderr
    assert "file-size limit" in out.stderr
