"""MuJoCo with real feet (ocp.engines.mujoco): the same robot, its contacts against the plan's law,
and plans executed on it open loop, with feedback and re-planned."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import robot
from ocp import mpc
from ocp.cli import main
from ocp.cli.common import BAD_INPUT
from ocp.engines import ENGINES, FREQUENCY, check_servo, plant, servo_gains
from ocp.engines.execute import Hold, PlanFeedback, execute
from ocp.engines.mujoco import FOOT_JOINTS, FOOT_MASS, SOLREF, TOUCH, MujocoPlant, mjcf, touch_height, touch_load
from ocp.humanoid.tasks import FootConstraint, foot_of, humanoid_task
from ocp.problem import Problem
from ocp.result import Result
from robot.contact import ContactModel


#: N: how far MuJoCo's normal force at a resting support may be from the contact law's: 10 % of the
#: humanoid's 697 N weight (README, "MuJoCo", has the measured differences: benchmarks/execution.py).
STATIC_TOL = 70.0
#: N: the tangential force MuJoCo may lock into a resting support, where the law has none: at a 1 ms
#: step the supine sole and hip held 152 and 112 N (the step's artefact, ocp.engines.mujoco.TIMESTEP).
STATIC_FRICTION_TOL = 35.0


@pytest.fixture(scope="module")
def supine():
    return humanoid_task("supine_to_standing")


@pytest.mark.parametrize("backend", ["pinocchio", "closed_form"])
def test_the_mujoco_model_has_the_backends_mass_matrix_and_bias_with_the_foot_fixed(models, supine, backend, rng):
    model = models[backend]
    sim = MujocoPlant(model, supine)
    joints = sim.qvel
    for _ in range(3):
        q = rng.uniform(model.q_lower, model.q_upper)
        v = rng.normal(size=model.nq)
        sim.reset(q, v)  # the foot at rest at the origin: the plan's fixed ankle
        M = np.zeros((sim.mj.nv, sim.mj.nv))
        mujoco.mj_fullM(sim.mj, sim.data, M)
        np.testing.assert_allclose(M[np.ix_(joints, joints)], np.array(model.mass_matrix(q)), atol=1e-9)
        np.testing.assert_allclose(sim.data.qfrc_bias[joints], np.array(model.bias(q, v)).ravel(), atol=1e-8)


def test_the_foot_is_a_body_free_in_the_plane_with_the_thesis_sole(supine):
    sim = MujocoPlant(robot.humanoid("pinocchio"), supine)
    foot = foot_of(supine)
    kinds = [sim.mj.joint(name).type for name in FOOT_JOINTS]
    assert kinds == [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE]
    assert sim.mj.nq == 5 + 3 and sim.mj.nu == 5
    assert sim.mj.body("foot").mass[0] == pytest.approx(FOOT_MASS)
    toe, heel = (sim.mj.geom(name).pos[0] for name in ("toe", "heel"))
    assert (toe, heel) == (pytest.approx(-foot.a01), pytest.approx(foot.a02))
    assert sim.mj.geom("floor").friction[0] == pytest.approx(supine.contact.mu)
    # without the humanoid's feet the base stays welded, as in the plan
    bare = dataclasses.replace(supine, constraints=())
    assert "foot" not in mjcf(robot.humanoid("pinocchio"), bare)


@pytest.mark.parametrize("name", ["supine_to_standing", "prone_to_standing"])
def test_a_static_posture_bears_on_mujoco_s_floor_as_on_the_contact_law(name):
    """The start posture held still: MuJoCo's normal force at each support is within STATIC_TOL
    of the law's at the plan's heights, its tangential force within STATIC_FRICTION_TOL of the
    law's zero, and the posture does not move (a broken model would drop the trunk, or put the
    weight elsewhere)."""
    model, task = robot.humanoid("pinocchio"), humanoid_task(name)
    q = np.array(task.start)
    heights = np.array(model.points(q))[1]
    forces = np.zeros((2, model.n_points))
    for point in task.contacts:
        k = model.point_index(point)
        forces[:, k] = np.array(task.contact.forces(heights[k], 0.0)).ravel()
    run = MujocoPlant(model, task).run(q, np.zeros(model.nq), Hold(model, task, q), 0.002, 1.5)
    assert run.validation["simulation"]["failure"] is None
    held = run.forces[-100:].mean(axis=0)  # the last 0.2 s
    for point in task.contacts:
        k = model.point_index(point)
        assert abs(held[k, 1] - forces[1, k]) < STATIC_TOL, (point, held[k], forces[:, k])
    assert np.abs(held[:, 0]).max() < STATIC_FRICTION_TOL, held
    assert np.abs(run.q[-1] - q).max() < np.radians(3.0)
    weight = model.total_mass * 9.81
    # the sole's force is the ankle's (the plan's base reaction): with the supports, the whole weight
    np.testing.assert_allclose(held[0], run.base_reaction[-100:].mean(axis=0))
    assert held[:, 1].sum() == pytest.approx(weight + 9.81 * FOOT_MASS, rel=0.01)


def test_points_touch_where_the_task_s_law_carries_the_thesis_s_resting_load(supine):
    """Under the thesis's law the points touch TOUCH above the ankle's level; under a law of
    shorter range where that law carries the same 288 N: below the ankle's level, the foot raised
    so that its sole still rests on the floor."""
    assert touch_height(supine.contact) == pytest.approx(TOUCH, abs=1e-15)
    short = ContactModel(F0=100.0)
    height = touch_height(short)
    assert height < 0 and float(short.normal_force(height)) == pytest.approx(touch_load())
    model = robot.humanoid("pinocchio")
    sim = MujocoPlant(model, dataclasses.replace(supine, contact=short))
    assert sim.touch == pytest.approx(height) and sim.mj.body("foot").pos[1] == pytest.approx(-height)
    assert sim.mj.geom("toe").size[0] == pytest.approx(0.02 - height)


def test_the_points_contacts_take_their_own_time_constant_and_the_sole_keeps_its_own(supine):
    model = robot.humanoid("pinocchio")
    sim = MujocoPlant(model, supine, contact_timeconst=0.02)
    for name in ("hip", "hand", "knee"):
        geom = sim.mj.geom(f"{name}_contact")
        assert tuple(geom.solref) == pytest.approx((0.02, SOLREF[1])) and geom.priority[0] > 0  # not mixed with the floor's
    for name in ("toe", "heel", "floor"):
        assert tuple(sim.mj.geom(name).solref) == pytest.approx(SOLREF)
    q = np.array(supine.start)
    run = sim.run(q, np.zeros(model.nq), Hold(model, supine, q), 0.002, 0.02)
    assert run.validation["engine"]["contact_timeconst"] == 0.02
    for bad in (0.0001, float("nan"), "soft"):  # two steps of 0.1 ms at least
        with pytest.raises(ValueError, match=r"contact_timeconst must be a number of seconds of at least two steps"):
            MujocoPlant(model, supine, contact_timeconst=bad)


def test_a_servo_takes_one_frequency_per_joint(supine):
    model = robot.humanoid("pinocchio")
    q = np.array(supine.start)
    per_joint = FREQUENCY * np.array([1.0, 1.0, 1.0, 4.0, 6.0])
    kp, kd = servo_gains(model, q, per_joint)
    kp1, kd1 = servo_gains(model, q, FREQUENCY)
    np.testing.assert_allclose(kp, kp1 * per_joint ** 2 / FREQUENCY ** 2)
    np.testing.assert_allclose(kd, kd1 * per_joint / FREQUENCY)
    assert kp[4] == pytest.approx(36 * kp1[4]) and kp[0] == pytest.approx(kp1[0])
    assert Hold(model, supine, q, frequency=per_joint).kp == pytest.approx(kp)
    with pytest.raises(ValueError, match="servo frequency has 2 values, the model 5 joints"):
        check_servo([1.0, 2.0], 1.0, model.nq)
    with pytest.raises(ValueError, match="servo frequency must be a positive number per joint, got -1.0"):
        check_servo([1.0, 1.0, -1.0, 1.0, 1.0], 1.0, model.nq)


@pytest.fixture(scope="module")
def plan(raise_arms):
    """The raise-arms task planned with the centre of pressure 2 cm inside the sole."""
    result = Problem(raise_arms(margin=0.02), model=robot.humanoid("pinocchio")).solve()
    assert result.success, result.summary()
    return result


def _deviation(plan, run):
    """The largest joint angle error of ``run`` against ``plan`` over the plan's time, rad."""
    t = run.t[run.t <= plan.t[-1]]
    return float(np.abs(run.sample(t, names=("q",))["q"] - plan.sample(t, names=("q",))["q"]).max())


@pytest.mark.solve
def test_feedback_on_the_plan_tracks_it_in_mujoco_with_the_foot_flat(plan, tmp_path):
    model = robot.humanoid("pinocchio")
    run = execute(plan, model, engine="mujoco", controller="feedback", settle=0.5)
    assert run.success, mpc.summary(run)
    assert _deviation(plan, run) < np.radians(2.0)
    engine = run.validation["engine"]
    assert engine["worst_tilt"] < np.radians(1.0) and engine["worst_slip"] < 0.005
    # the centre of pressure stayed on the sole, where the margins say
    assert run.constraints["foot"].shape == (len(run.t) - 1, 5) and run.validation["min_foot_margin"] > -1.0
    run.save(tmp_path / "run")
    back = Result.load(tmp_path / "run")
    np.testing.assert_array_equal(back.series["foot"], run.series["foot"])
    assert back.validation["engine"]["series"]["sole"][0] == "toe F_t (N)"
    # the servo is the same law the simulator's plant applies every period
    law = PlanFeedback(plan, model)
    u, q_ref, v_ref, kp, kd = law.servo(0.3)
    q = q_ref + 0.01
    np.testing.assert_allclose(law(0.3, q, v_ref), u - 0.01 * kp)


@pytest.mark.solve
def test_the_rti_closed_loop_tracks_the_plan_on_mujoco_measuring_its_joints(plan):
    run = mpc.closed_loop(plan, robot.humanoid("pinocchio"), engine="mujoco", mode="rti", settle=0.5,
                          open_loop=False)["closed_loop"]
    assert run.success, mpc.summary(run)
    assert _deviation(plan, run) < np.radians(3.0)
    assert run.validation["engine"]["name"] == "mujoco" and run.validation["mpc"]["failed"] == 0


@pytest.mark.solve
def test_getup_execute_writes_both_runs_and_the_figures(plan, tmp_path, capsys):
    plan.save(tmp_path / "plan")
    assert main(["execute", str(tmp_path / "plan"), "--out", str(tmp_path / "out"), "--settle", "0.2",
                 "--servo-hz", "2,2,2,8,8", "--contact-timeconst", "0.02"]) == 0
    out = tmp_path / "out"
    for name in ("open_loop", "feedback", "tracking.png", "foot.png", "contact_forces.png", "animation.html"):
        assert (out / name).exists(), name
    feedback = Result.load(out / "feedback")
    assert feedback.validation["execution"]["controller"] == "feedback"
    assert feedback.validation["execution"]["servo_hz"] == pytest.approx([2, 2, 2, 8, 8])
    assert feedback.validation["engine"]["contact_timeconst"] == 0.02
    assert "feedback: reaches the goal" in capsys.readouterr().out


def test_bad_engines_and_plans_are_named(tmp_path, capsys, supine):
    with pytest.raises(ValueError, match="engine must be one of simulator, mujoco, got 'bullet'"):
        plant("bullet", robot.humanoid("pinocchio"), supine)
    assert ENGINES == ("simulator", "mujoco")
    with pytest.raises(ValueError, match="FootConstraint.margin 0.1 m leaves no sole"):
        FootConstraint(margin=0.1)
    with pytest.raises(ValueError, match="margin must be a non-negative number"):
        FootConstraint(margin=float("nan"))
    assert main(["execute", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == BAD_INPUT
    assert "not a saved Result" in capsys.readouterr().err
    from ocp.cli.execute import servo_frequency
    assert servo_frequency(None, 5) == FREQUENCY
    assert servo_frequency("3", 5) == pytest.approx(2 * np.pi * 3)
    for text, message in (("2,2", "takes one frequency or 5, one per joint, got 2"),
                          ("2,x,2,2,2", "takes numbers separated by commas"),
                          ("2,2,0,2,2", "must be positive numbers of Hz")):
        with pytest.raises(ValueError, match=f"--servo-hz {message}"):
            servo_frequency(text, 5)
    assert main(["mpc", "robot/examples/acrobot.toml", "--foot-margin", "0.02", "--out", str(tmp_path / "o")]) == BAD_INPUT
    assert "has no feet" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    model = robot.humanoid("pinocchio")
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'tol'"):  # the simulator's, not MuJoCo's
        plant("mujoco", model, supine, tol=1e-6)
    for step in (0.0, float("nan"), 0.003):  # MuJoCo needs its 5 ms contact time constant over two steps
        with pytest.raises(ValueError, match=r"timestep must be a number of seconds in \(0, 0.0025\]"):
            MujocoPlant(model, supine, timestep=step)
    with pytest.raises(ValueError, match="sample must be at least MuJoCo's step of 0.001 s"):
        MujocoPlant(model, supine, timestep=0.001, sample=0.0005)


def test_the_plant_runs_at_the_step_it_is_given(supine):
    model = robot.humanoid("pinocchio")
    sim = MujocoPlant(model, supine, timestep=0.0005)
    assert sim.mj.opt.timestep == pytest.approx(0.0005) and sim.every == 4
    q = np.array(supine.start)
    run = sim.run(q, np.zeros(model.nq), Hold(model, supine, q), 0.002, 0.02)
    assert run.validation["engine"]["timestep"] == 0.0005
    np.testing.assert_allclose(np.diff(run.t), 0.002)
