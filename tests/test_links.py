"""Every model's moving links: names, masses, centres of mass and their Jacobians, against numeric
Pinocchio and the humanoid's own geometry; a push on any link of any model moves it as the force says."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import ocp
import robot
from ocp.fidelity.simulate import Push, Simulation, link_com, link_com_jacobian, run
from robot.pinocchio_backend import numeric_model
from robot.urdf import example_robot_urdf

ROBOTS = {  # URDF, the points the model exports, and its moving links (the URDF's link names)
    "acrobot": (robot.EXAMPLES / "acrobot.urdf", ["shoulder", "elbow", "tip"], ("upper_link", "lower_link")),
    "cartpole": (robot.EXAMPLES / "cartpole.urdf", ["cart", "tip"], ("cart", "pole")),
    "double_pendulum": (example_robot_urdf("double_pendulum_description", "double_pendulum_continuous.urdf"),
                        ["joint1", "link2"], ("link1", "link2")),
}


@pytest.fixture(scope="module")
def urdf_models():
    return {name: robot.load_urdf(path, points=points) for name, (path, points, _) in ROBOTS.items()}


def pinocchio_q(model, ref: pin.Model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of our q: (cos q, sin q) for a continuous joint."""
    out = []
    for j, kind in enumerate(model.joint_kinds):
        out += [np.cos(q[j]), np.sin(q[j])] if kind == "continuous" else [q[j]]
    return np.array(out)


def with_com_frames(ref: pin.Model) -> list[int]:
    """Adds a frame at each moving body's centre of mass (for its Jacobian); returns their ids."""
    return [ref.addFrame(pin.Frame(f"com_{j}", j, pin.SE3(np.eye(3), ref.inertias[j].lever), pin.FrameType.OP_FRAME))
            for j in range(1, ref.njoints)]


@pytest.mark.parametrize("name", ROBOTS)
def test_urdf_link_centres_of_mass_match_numeric_pinocchio(urdf_models, name, rng):
    """On the user's own URDF (world coordinates, continuous joints as (cos, sin)), each body's
    centre of mass oMi[j] * lever and the Jacobian of a frame there, in the plane coordinates."""
    model, (path, _, links) = urdf_models[name], ROBOTS[name]
    ref = numeric_model(path.read_text(), (0.0, 0.0, -9.81))
    frames = with_com_frames(ref)
    data = ref.createData()
    basis = model.extras["plane_basis"]
    assert model.link_names == links and model.n_links == model.nq
    np.testing.assert_array_equal(model.links.masses, [ref.inertias[j].mass for j in range(1, ref.njoints)])
    for q in rng.uniform(-np.pi, np.pi, (20, model.nq)):
        qp = pinocchio_q(model, ref, q)
        pin.computeJointJacobians(ref, data, qp)
        pin.framesForwardKinematics(ref, data, qp)
        for k, fid in enumerate(frames):
            com = basis @ data.oMi[k + 1].act(ref.inertias[k + 1].lever)
            np.testing.assert_allclose(np.array(model.link_com(q, k)).ravel(), com, atol=1e-12)
            np.testing.assert_allclose(np.array(model.link_com(q, links[k])).ravel(), com, atol=1e-12)
            J = basis @ pin.getFrameJacobian(ref, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            np.testing.assert_allclose(np.array(model.link_com_jacobian(q, links[k])), J, atol=1e-12)
        # Pinocchio's whole-body centre of mass is that of the moving bodies (the fixed base's is not in it).
        coms = np.array([np.array(model.link_com(q, k)).ravel() for k in range(model.n_links)])
        np.testing.assert_allclose(model.links.masses @ coms / model.links.masses.sum(),
                                   np.array(model.com(q)).ravel(), atol=1e-12)


def test_a_prismatic_links_centre_of_mass_slides_with_its_joint(urdf_models):
    """The cart moves along the rail (the world's x, the plane's -e1) by q_1, whatever the pole does."""
    model = urdf_models["cartpole"]
    for q in ([0.0, 0.0], [0.7, 1.1], [-1.3, -2.0]):
        np.testing.assert_allclose(np.array(model.link_com(q, "cart")).ravel(), [-q[0], 0.0], atol=1e-15)
        np.testing.assert_allclose(np.array(model.link_com_jacobian(q, "cart")), [[-1.0, 0.0], [0.0, 0.0]],
                                   atol=1e-15)


def segment_com(model, q, k):
    """The humanoid's link k centre of mass, a_k - c_k from joint k along the link (and its
    Jacobian), from the points: the plain reference."""
    p = model.params
    frac = (p.a[k] - p.c[k]) / p.a[k]
    P = np.array(model.points(q))
    com = (1 - frac) * P[:, k] + frac * P[:, k + 1]
    J = (1 - frac) * np.array(model.point_jacobian(q, k)) + frac * np.array(model.point_jacobian(q, k + 1))
    return com, J


def test_humanoid_link_centres_of_mass_in_every_backend(model, rng):
    """Link CoMs on the links' segments, their mass-weighted mean the model's CoM, and numeric
    Pinocchio on the humanoid's URDF: the same numbers in the closed-form, Lagrange and Pinocchio backends."""
    p = model.params
    assert model.link_names == p.link_names == ("shank", "thigh", "trunk", "upper_arm", "forearm")
    np.testing.assert_array_equal(model.links.masses, p.m)
    ref = pin.buildModelFromXML(model.urdf)
    data = ref.createData()
    for q in rng.uniform(-np.pi, np.pi, (10, model.nq)):
        pin.forwardKinematics(ref, data, q)
        coms = []
        for k, link in enumerate(model.link_names):
            com, J = segment_com(model, q, k)
            c = np.array(model.link_com(q, link)).ravel()
            np.testing.assert_allclose(c, com, atol=1e-12)
            np.testing.assert_allclose(np.array(model.link_com_jacobian(q, link)), J, atol=1e-12)
            np.testing.assert_allclose(c, data.oMi[k + 1].act(ref.inertias[k + 1].lever)[:2], atol=1e-12)
            coms.append(c)
        np.testing.assert_allclose(np.asarray(p.m) @ np.array(coms) / p.total_mass, np.array(model.com(q)).ravel(),
                                   atol=1e-12)


def test_the_simulators_link_functions_are_the_models(models, urdf_models):
    for model in (models["closed_form"], urdf_models["acrobot"]):
        for k, name in enumerate(model.link_names):
            assert link_com(model, name) is link_com(model, k) is model.links.coms[k]
            assert link_com_jacobian(model, name) is model.links.jacobians[k]


def test_an_unknown_link_is_named(urdf_models, models):
    acrobot = urdf_models["acrobot"]
    with pytest.raises(ValueError, match=r"acrobot has no link 'tip'; its links are \['upper_link', 'lower_link'\]"):
        acrobot.link_com([0.0, 0.0], "tip")
    with pytest.raises(IndexError, match="link index 2 out of range for the 2 links of acrobot"):
        acrobot.link_com_jacobian([0.0, 0.0], 2)
    task = ocp.Task(name="hang", start=(0.0, 0.0), goal=(0.0, 0.0), contacts=(), ground=False,
                    costs=(ocp.Torque(weight=(1.0, 1.0)),), N=10, T=1.0)
    with pytest.raises(ValueError, match="unknown link 'tip'; the links of acrobot are upper_link, lower_link"):
        Simulation(acrobot, task, push=Push("tip", (1.0, 0.0), 0.0, 0.1))
    with pytest.raises(ValueError, match="has no link 'head'; its links are .*'shank', 'thigh'"):
        models["lagrange"].link_com_jacobian(np.zeros(5), "head")


def _pushed(model, link, F, dt):
    """The state after a push F (N, plane coordinates) on ``link`` for ``dt`` s from rest at q = 0,
    hanging, with no torques."""
    task = ocp.Task(name="hang", start=(0.0, 0.0), goal=(0.0, 0.0), contacts=(), ground=False,
                    costs=(ocp.Torque(weight=(1.0, 1.0)),), N=10, T=1.0)
    x0 = np.zeros(2 * model.nq)
    trace = run(Simulation(model, task, push=Push(link, tuple(F), 0.0, dt), sample=dt / 4), x0,
                lambda t, q, v: np.zeros(model.nq), dt, dt)
    assert trace["failure"] is None and trace["t"][-1] == pytest.approx(dt)
    return trace["x"][-1, :model.nq], trace["x"][-1, model.nq:]


def test_a_horizontal_push_on_the_cart_moves_the_whole_cartpole_by_its_impulse(urdf_models):
    """Along the rail only the push acts (the rail's force is normal to it): the whole-body CoM
    gains F dt / m horizontally; the cart, with the hanging pole swinging back beneath it, gains
    F dt / (m - m_p^2 l^2 / (I_p + m_p l^2)) (l the pole's CoM distance, I_p its inertia about it)."""
    model = urdf_models["cartpole"]
    F, dt = np.array([10.0, 0.0]), 0.01  # along +e1 (the world's -x)
    q, v = _pushed(model, "cart", F, dt)
    masses = model.links.masses
    com_velocity = sum(m * np.array(model.link_com_jacobian(q, k)) @ v for k, m in enumerate(masses)) / masses.sum()
    assert com_velocity[0] == pytest.approx(F[0] * dt / masses.sum(), rel=1e-6)
    assert abs(com_velocity[1]) < 1e-3 * com_velocity[0]  # the pole's CoM rises at second order in its angle
    m_pole, l, inertia = 0.5, 0.5, 0.0417  # cartpole.urdf: the pole's mass, CoM 0.5 m below the hinge, iyy
    effective = masses.sum() - m_pole**2 * l**2 / (inertia + m_pole * l**2)
    cart_velocity = np.array(model.link_com_jacobian(q, "cart")) @ v
    assert abs(cart_velocity[1]) < 1e-12 and cart_velocity[0] == pytest.approx(F[0] * dt / effective, rel=0.01)
    assert v[1] < 0  # the pole lags: it turns clockwise, its bottom left behind


@pytest.mark.parametrize("name, link", [("acrobot", "lower_link"), ("acrobot", "upper_link"), ("cartpole", "pole")])
def test_a_push_changes_the_generalised_momentum_by_its_impulse(urdf_models, name, link):
    """Over a short push from rest M v changes by J_k^T F dt (gravity does nothing at q = 0, hanging)."""
    model = urdf_models[name]
    F, dt = np.array([3.0, -2.0]), 0.004
    q, v = _pushed(model, link, F, dt)
    expected = np.array(model.link_com_jacobian(np.zeros(model.nq), link)).T @ F * dt
    np.testing.assert_allclose(np.array(model.mass_matrix(np.zeros(model.nq))) @ v, expected, rtol=0.02, atol=1e-5)


def test_held_still_the_base_carries_the_moving_bodies_weight(urdf_models, rng):
    """The double pendulum's fixed base has a mass of its own (0.10 kg): the ground's force on
    the base joint at rest is the weight of the moving bodies only, as numeric Pinocchio's RNEA
    has it (the total mass once counted the base, which never moves, too)."""
    from ocp.terms import Point

    model = urdf_models["double_pendulum"]
    ref = pin.buildModelFromUrdf(str(ROBOTS["double_pendulum"][0]))
    assert ref.inertias[0].mass > 0.05  # the base
    assert model.total_mass == pytest.approx(sum(i.mass for i in ref.inertias[1:]), rel=1e-12)
    q = rng.uniform(-np.pi, np.pi, model.nq)
    at = Point(model, q, np.zeros(model.nq), 0.0, a=np.zeros(model.nq), u=np.zeros(model.nq),
               forces=np.zeros((2, model.n_points)))
    np.testing.assert_allclose(np.array(ca.DM(at.base_reaction)).ravel(),
                               -model.total_mass * np.asarray(model.gravity_vector), atol=1e-12)
