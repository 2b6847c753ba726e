"""The robot in MuJoCo, an engine nobody here wrote, with real feet.

:func:`mjcf` builds the MuJoCo model from the robot's URDF (MuJoCo's own URDF import, then the
additions below on its MJCF). :class:`MujocoPlant` runs it under any controller
``u = controller(t, q, v)`` and returns a :class:`ocp.result.Result` of the executed motion.

What the MJCF adds to the URDF's links (same masses, inertias and joints):

- **A foot** (for a task with the humanoid's foot constraint, §3.6): a body of its own between the
  ground and the first link, free in the plane (slide x, slide y, hinge z: nothing holds it down
  but contact), joined to the shank by the ankle hinge. Its sole runs from the toe, ``a01`` ahead
  of the ankle (at -x: the centre of pressure u_1 / F_n of :func:`robot.foot.margins` lies in
  [-a01, a02]) to the heel, ``a02`` behind it, with a contact sphere at each end. Its mass is
  :data:`FOOT_MASS`. Without a foot constraint the base stays welded to the ground, as in the plan.
- **Contact spheres** of radius :data:`RADIUS` at every other point of the model (knee, hip,
  shoulder, elbow, hand), and the floor :data:`RADIUS` below y = 0; the sole's spheres are
  :func:`touch_height` smaller (:data:`TOUCH` under the thesis's law), so that the foot stands
  flat with its ankle that much below the level where the points touch. Spheres touch only the
  floor, never each other.
- **Motors** on the joints with the task's torque bounds (on the motor's whole force: a servo's
  PD too, see :meth:`MujocoPlant.run`), **gravity** along the model's, a
  :data:`TIMESTEP` of 0.1 ms with the implicit-in-velocity integrator.

Contact parameters, against the plan's law (``robot.contact``: F0, kappa, mu, xdot_ref). The
friction coefficient is the law's mu, on an elliptic cone (condim 3) with ``impratio`` 10: the
law's friction creeps (|F_t| = mu F_n tanh(|xdot| / xdot_ref) needs a sliding speed for any
tangential force), MuJoCo's sticks below the cone, and a larger impratio makes its soft friction
creep less (benchmarks/execution.py measures the foot's slip).
MuJoCo's normal contact is a stiff soft constraint, not a force law: :data:`SOLREF` (a 5 ms time
constant, critically damped, also on the joints' stops) settles a static load within millimetres
of penetration, where the law carries its F0 = 400 N at zero gap and holds a point 0.9 cm above
the ground at 200 N and 1.3 cm below it at 800 N (25 kN/m at y = 0, kappa / 2). So that a point
resting on MuJoCo's floor is about as loaded as the law would have it, MuJoCo's points touch the
floor :data:`TOUCH` above the ankle's level, where the law carries 288 N (under another law, where
it carries as much). The points' contacts but the sole's may be given a longer time constant,
a softer hand or knee (``contact_timeconst``). How a static posture's forces differ between the
two is measured by ``benchmarks/execution.py`` (README, "MuJoCo").
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict

import numpy as np

from robot.foot import MARGINS, margins

RADIUS = 0.02  # m: every contact sphere's radius, and how far below y = 0 the floor lies
#: m: how high above the ankle, in the plan's coordinates, MuJoCo's points touch the floor under
#: the thesis's contact law: where it carries :func:`touch_load` (its supports carry 200 to 400 N
#: at rest), so that a point resting on MuJoCo's floor reads as about as loaded to a re-plan as it
#: was planned. Under another law the points touch where that law carries the same load
#: (:func:`touch_height`).
TOUCH = 0.005
#: m: how far inside the sole's ends a plan for this foot keeps its centre of pressure
#: (``FootConstraint.margin``; the default of ``getup mpc --engine mujoco``): the plans ride the edge.
FOOT_MARGIN = 0.02
FOOT_MASS = 1.0  # kg: the foot's (about 1.4 % of the body's 71 kg; the plan has none)
FOOT_THICKNESS = 2 * RADIUS  # m: the sole's box, for its inertia
#: s: MuJoCo's step. At 1 ms the light foot under the ankle's stiff servo hops (off the floor in
#: 9 % of prone -> standing's samples, 124 mm of slip); from 0.25 ms down the executed motion no
#: longer depends on the step (benchmarks/execution.py --timesteps, BENCHMARKS.md).
TIMESTEP = 0.0001
SOLREF = (0.005, 1.0)  # s, -: MuJoCo's contact time constant and damping ratio
IMPRATIO = 10.0  # MuJoCo's friction against normal impedance: stiffer friction, less creep
FOOT_JOINTS = ("foot_x", "foot_y", "foot_tilt")


def touch_load() -> float:
    """N: what the thesis's law carries TOUCH above the ground (288 N)."""
    from robot.contact import ContactModel

    return float(ContactModel().normal_force(TOUCH))


def touch_height(contact) -> float:
    """m: the height where ``contact`` (a robot.contact.ContactModel) carries :func:`touch_load`,
    the inverse of its F_n(y) = F0 / log 2 * log(1 + 2^(-kappa y / F0)): TOUCH for the thesis's law."""
    F0, kappa = float(contact.F0), float(contact.kappa)
    return -F0 / kappa * math.log2(math.expm1(touch_load() * math.log(2.0) / F0))


def _inertia_as_mujoco_needs(urdf: str) -> str:
    """MuJoCo requires every principal inertia to be at most the sum of the other two; only izz
    acts in the plane, so each link's iyy takes izz's value (izz <= ixx + izz holds)."""
    return re.sub(r'iyy="[^"]*"(.*?)izz="([^"]*)"', r'iyy="\2"\1izz="\2"', urdf)


def _urdf_to_mjcf(urdf: str) -> ET.Element:
    """MuJoCo's own import of ``urdf``, as the MJCF tree it writes (6 significant digits: exact
    for the humanoid's parameters)."""
    import mujoco

    compiler = '<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="false"/></mujoco>'
    text = re.sub(r"(<robot\b[^>]*>)", lambda m: m.group(1) + compiler, _inertia_as_mujoco_needs(urdf), count=1)
    try:
        model = mujoco.MjModel.from_xml_string(text)
    except ValueError as err:
        raise ValueError(f"MuJoCo cannot read the robot's URDF: {err}") from None
    fd, path = tempfile.mkstemp(suffix=".xml", prefix="getup-mjcf-")
    os.close(fd)
    try:
        mujoco.mj_saveLastXML(path, model)
        return ET.parse(path).getroot()
    finally:
        os.unlink(path)


def _vec(values) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def mjcf(model, task, foot=None, timestep: float = TIMESTEP, contact_timeconst: float = SOLREF[0]) -> str:
    """The MuJoCo model (MJCF text) of ``model`` (a robot.Model, through its URDF) for ``task``
    (its contact law's mu and :func:`touch_height`, its torque bounds): with a foot free in the
    plane if ``foot`` (a :class:`robot.foot.Foot`) is given, else the base welded as in the plan;
    ``timestep`` in s; ``contact_timeconst`` (s) the time constant of every point's contact but
    the sole's (which keeps :data:`SOLREF`'s): a larger one is a softer hand, knee or hip."""
    from ocp.formulation import input_bounds

    root = _urdf_to_mjcf(model.urdf)
    gravity = np.zeros(3)
    gravity[:2] = np.asarray(model.gravity_vector, dtype=float).ravel()[:2]
    ET.SubElement(root, "option", timestep=f"{timestep:.12g}", gravity=_vec(gravity), integrator="implicitfast",
                  cone="elliptic", impratio=f"{IMPRATIO:g}")
    mu, touch = float(task.contact.mu), touch_height(task.contact)
    contact = {"condim": "3", "friction": f"{mu:g} 0.005 0.0001", "solref": _vec(SOLREF)}
    world = root.find("worldbody")
    ET.SubElement(world, "geom", name="floor", type="plane", size="0 0 1", pos=_vec([0, -RADIUS, 0]),
                  zaxis="0 1 0", contype="0", conaffinity="1", **contact)
    first = joint_names(model)[0]
    base = next(b for b in root.iter("body") if any(j.get("name") == first for j in b.findall("joint")))
    parent = next(p for p in root.iter("body") if base in list(p)) if base not in list(world) else world
    if foot is not None:  # the first link hangs from a foot that nothing but contact holds
        parent.remove(base)
        body = ET.SubElement(parent, "body", name="foot", pos=_vec([0, -touch, 0]))
        length = foot.a01 + foot.a02
        centre = (foot.a02 - foot.a01) / 2
        izz = FOOT_MASS * (length ** 2 + FOOT_THICKNESS ** 2) / 12
        ET.SubElement(body, "inertial", pos=_vec([centre, 0, 0]), mass=f"{FOOT_MASS:g}",
                      diaginertia=_vec([izz, izz, izz]))
        for name, kind, axis in zip(FOOT_JOINTS, ("slide", "slide", "hinge"), ([1, 0, 0], [0, 1, 0], [0, 0, 1])):
            ET.SubElement(body, "joint", name=name, type=kind, axis=_vec(axis), limited="false", damping="0")
        for name, x in (("toe", -foot.a01), ("heel", foot.a02)):
            ET.SubElement(body, "geom", name=name, type="sphere", size=f"{RADIUS - touch:.12g}", pos=_vec([x, 0, 0]),
                          contype="1", conaffinity="0", mass="0", **contact)
        body.append(base)
    bodies = {b.get("name"): b for b in root.iter("body")}
    base_points = _base_points(model)
    for name in model.point_names:
        if name in bodies and name not in base_points:
            # priority: the point's own solref, not its mix with the floor's
            ET.SubElement(bodies[name], "geom", name=f"{name}_contact", type="sphere", size=f"{RADIUS:g}",
                          contype="1", conaffinity="0", mass="0", priority="1",
                          **{**contact, "solref": _vec([contact_timeconst, SOLREF[1]])})
    u_lower, u_upper = input_bounds(model, task)["u"]
    actuators = ET.SubElement(root, "actuator")
    for j, name in enumerate(joint_names(model)):  # force = ctrl - kp q - kd qdot: a motor, or a servo (run)
        limits = ({"forcelimited": "true", "forcerange": _vec([u_lower[j], u_upper[j]])}
                  if math.isfinite(u_upper[j]) else {"forcelimited": "false"})
        ET.SubElement(actuators, "general", name=f"{name}_motor", joint=name, gainprm="1", biastype="affine",
                      biasprm="0 0 0", ctrllimited="false", **limits)
    for joint in root.iter("joint"):  # the URDF's effort limit is the plan's bound, not a clamp of its own
        joint.attrib.pop("actuatorfrcrange", None)
        if joint.get("range"):  # a joint stop as stiff as a contact (MuJoCo's default time constant is 20 ms)
            joint.set("solreflimit", _vec(SOLREF))
    return ET.tostring(root, encoding="unicode")


def joint_names(model) -> tuple[str, ...]:
    """The URDF's names of ``model``'s joints (the closed forms name none: the humanoid's URDF's)."""
    if model.joint_names:
        return tuple(model.joint_names)
    names = re.findall(r'<joint\s+name="([^"]+)"\s+type="(?:revolute|continuous|prismatic)"', model.urdf)
    if len(names) != model.nq:
        raise ValueError(f"{model.name}'s URDF has {len(names)} moving joints, the model {model.nq}")
    return tuple(names)


def _base_points(model) -> tuple[str, ...]:
    """The points fixed to the ground in the plan (the humanoid's ankle): no joint moves them."""
    q = np.linspace(0.3, 0.7, model.nq)  # a generic posture, away from any singular one
    return tuple(n for n in model.point_names if np.allclose(np.array(model.point_jacobian(q, n)), 0.0))


# -- running it --------------------------------------------------------------------------------

SAMPLE = 0.002  # s: output step (every second MuJoCo step), where the failures are checked
TIP_LIMIT = math.radians(5.0)  # rad: the foot tipped over
FALL_DROP = 0.25  # m: the heaviest link's centre of mass this far below the plan's has fallen
LIMIT_TOL = math.radians(3.0)  # rad: a joint this far beyond its bounds has broken through its stop
GOAL_TOL = math.radians(2.0)  # rad: a run ends at its goal with every joint this close ...
REST_TOL = 0.05  # rad/s: ... every joint slower than this ...
TILT_TOL = math.radians(1.0)  # rad: ... the foot flat within this ...
SLIP_TOL = 0.005  # m: ... and within this of where it started
#: The columns of each series an executed Result carries (validation["engine"]["series"]).
SERIES = {"foot": ("x (m)", "lift (m)", "tilt (rad)"),
          "sole": ("toe F_t (N)", "toe F_n (N)", "heel F_t (N)", "heel F_n (N)"),
          "centre_of_pressure": ("along the sole from the ankle (m, toe < 0)",)}


class MujocoPlant:
    """``model`` for ``task`` in MuJoCo (:func:`mjcf`), under an optional push, checked against
    the ``plan`` it executes (the fall's reference height).

    :meth:`run` closes the loop with a controller ``u = controller(t, q, v)`` called every
    ``period`` s with MuJoCo's joint angles and rates (the foot's pose is the plant's, not the
    controller's), and returns the executed motion as a :class:`ocp.result.Result`.
    ``timestep`` is MuJoCo's step (s), ``sample`` the output step, ``contact_timeconst`` the time
    constant of every point's contact but the sole's (s: :func:`mjcf`).
    """

    name = "mujoco"

    def __init__(self, model, task, plan=None, push=None, sample: float = SAMPLE, timestep: float = TIMESTEP,
                 contact_timeconst: float = SOLREF[0]):
        import mujoco

        from ocp.fidelity.simulate import link_index
        from ocp.formulation import joint_bounds
        from ocp.humanoid.tasks import foot_of

        if not (isinstance(timestep, (int, float)) and 0 < timestep <= SOLREF[0] / 2):
            # MuJoCo resolves a soft constraint only with its time constant at least two steps
            raise ValueError(f"timestep must be a number of seconds in (0, {SOLREF[0] / 2:g}], got {timestep!r}")
        if not sample >= timestep:
            raise ValueError(f"sample must be at least MuJoCo's step of {timestep:g} s, got {sample}")
        if not (isinstance(contact_timeconst, (int, float)) and math.isfinite(contact_timeconst)
                and contact_timeconst >= 2 * timestep):
            raise ValueError(f"contact_timeconst must be a number of seconds of at least two steps "
                             f"({2 * timestep:g} s), got {contact_timeconst!r}")
        self.model, self.task, self.plan, self.push = model, task, plan, push
        self.timestep, self.contact_timeconst = float(timestep), float(contact_timeconst)
        self.foot = foot_of(task)
        self.touch = touch_height(task.contact) if self.foot else 0.0  # m: where MuJoCo's points touch, plan's y
        self.xml = mjcf(model, task, self.foot, self.timestep, self.contact_timeconst)
        self.mj = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.mj)
        self.every = max(1, int(round(sample / self.timestep)))
        self.sample = self.every * self.timestep
        joint = lambda name: self.mj.joint(name)  # noqa: E731
        self.joints = joint_names(model)
        self.qpos = np.array([joint(n).qposadr[0] for n in self.joints])
        self.qvel = np.array([joint(n).dofadr[0] for n in self.joints])
        self.foot_qpos = np.array([joint(n).qposadr[0] for n in FOOT_JOINTS]) if self.foot else None
        self.points = [self.mj.body(n).id for n in model.point_names]
        base_points = _base_points(model)
        self.base_index = [k for k, n in enumerate(model.point_names) if n in base_points]
        self.point_geoms = {self.mj.geom(f"{n}_contact").id: k for k, n in enumerate(model.point_names)
                            if n not in base_points}
        self.sole_geoms = {self.mj.geom(n).id: i for i, n in enumerate(("toe", "heel"))} if self.foot else {}
        #: m: where the toe's and the heel's spheres touch, along the sole from the ankle (toe < 0)
        self.sole_along = np.array([-self.foot.a01, self.foot.a02]) if self.foot else np.zeros(2)
        self.floor = self.mj.geom("floor").id
        self.heaviest = int(np.argmax(model.links.masses))
        self.heavy_body = self.mj.body(model.link_names[self.heaviest]).id
        self.push_body = None if push is None else self.mj.body(model.link_names[link_index(model, push.link)]).id
        self.q_lower, self.q_upper = (np.asarray(b, dtype=float) for b in joint_bounds(model, task))
        self._plan_height = None
        if plan is not None:
            heights = [float(np.array(model.link_com(q, self.heaviest)).ravel()[1]) for q in plan.q]
            self._plan_height = (np.asarray(plan.t), np.array(heights))

    # -- state ---------------------------------------------------------------------------------

    def reset(self, q, v) -> None:
        """The robot at (q, v) with its foot flat at the origin, at rest."""
        import mujoco

        mujoco.mj_resetData(self.mj, self.data)
        self.data.qpos[self.qpos] = q
        self.data.qvel[self.qvel] = v
        mujoco.mj_forward(self.mj, self.data)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo's joint angles and rates (the ankle's relative to the foot, as its encoder reads it)."""
        return self.data.qpos[self.qpos].copy(), self.data.qvel[self.qvel].copy()

    def foot_pose(self) -> np.ndarray:
        """(x, lift, tilt): m, m, rad; zeros without a foot."""
        return self.data.qpos[self.foot_qpos].copy() if self.foot else np.zeros(3)

    def contact_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """The floor's forces on the robot now: per point (P, [F_t, F_n]) and per sole sphere
        (2, [F_t, F_n]: toe, heel)."""
        import mujoco

        points = np.zeros((len(self.points), 2))
        sole = np.zeros((2, 2))
        f6 = np.zeros(6)
        for i in range(self.data.ncon):
            c = self.data.contact[i]
            other = c.geom2 if c.geom1 == self.floor else c.geom1 if c.geom2 == self.floor else None
            if other is None:
                continue
            mujoco.mj_contactForce(self.mj, self.data, i, f6)
            world = c.frame.reshape(3, 3).T @ f6[:3]  # on geom2, from geom1, in world coordinates
            force = world[:2] if c.geom1 == self.floor else -world[:2]
            if other in self.point_geoms:
                points[self.point_geoms[other]] += force
            elif other in self.sole_geoms:
                sole[self.sole_geoms[other]] += force
        return points, sole

    # -- running -------------------------------------------------------------------------------

    def _failure(self, t: float) -> str | None:
        q, v = self.state()
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "MuJoCo's state is not finite (diverged)"
        tilt = self.foot_pose()[2]
        if abs(tilt) > TIP_LIMIT:
            return f"the foot tipped over: tilted {math.degrees(tilt):.1f} deg (limit {math.degrees(TIP_LIMIT):.0f})"
        beyond = np.maximum(self.q_lower - q, q - self.q_upper)
        if beyond.max() > LIMIT_TOL:
            j = int(np.argmax(beyond))
            return f"{self.joints[j]} went through its stop: {math.degrees(beyond[j]):.1f} deg beyond its bound"
        if self._plan_height is not None:
            height = float(self.data.xipos[self.heavy_body][1])
            planned = float(np.interp(t, *self._plan_height))
            if height < planned - FALL_DROP:
                return (f"fell: the {self.model.link_names[self.heaviest]}'s centre of mass at {height:.2f} m, "
                        f"{planned - height:.2f} m below the plan's")
        return None

    def _command(self, controller, t: float) -> None:
        """The controller's torques for the coming period. A servo (a controller with
        ``servo(t, q, v)``: feedforward u, reference q and v, gains kp and kd per joint) becomes the
        motors' affine law u + kp (q_ref - q) + kd (v_ref - v), which MuJoCo integrates with
        its damping implicit (the stiff PD's damping on the light foot would make an explicit one
        unstable). Any other controller's u is applied as it is."""
        bias = self.mj.actuator_biasprm
        if hasattr(controller, "servo"):
            u, q_ref, v_ref, kp, kd = controller.servo(t, *self.state())
            bias[:, 1], bias[:, 2] = -kp, -kd
            self.data.ctrl[:] = u + kp * q_ref + kd * v_ref
        else:
            bias[:, 1:3] = 0.0
            self.data.ctrl[:] = np.asarray(controller(t, *self.state()), dtype=float)

    def run(self, q0, v0, controller, period: float, duration: float, log=None, extra=None):
        """Closed loop from (q0, v0) at t = 0 (foot flat at the origin): every ``period`` s,
        ``u = controller(t, q, v)`` (N m, MuJoCo clips it to the motors' ranges), held for the
        period, until ``duration`` s or a failure (:meth:`_failure`: the foot tipped, a joint hit
        its stop, the robot fell, the state diverged). ``extra()`` is merged into the Result's
        validation at the end (the re-plans of a closed loop, say). A controller that raises
        :class:`ocp.fidelity.simulate.Violation` (a failed re-plan) ends the run there too."""
        import mujoco

        from ocp.fidelity.simulate import Violation

        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be a positive number of seconds, got {period}")
        dt = self.timestep
        steps_per_period = max(1, int(round(period / dt)))
        self.reset(q0, v0)
        started = time.perf_counter()
        record = {k: [] for k in ("t", "q", "v", "points", "foot", "u", "forces", "sole")}
        failure = None

        def sample(t):
            q, v = self.state()
            record["t"].append(t)
            record["q"].append(q)
            record["v"].append(v)
            record["points"].append(self.data.xpos[self.points][:, :2].T + [[0.0], [self.touch]])
            record["foot"].append(self.foot_pose())

        sample(0.0)
        n_steps = int(round(duration / dt))
        step = 0
        while step < n_steps and failure is None:
            t = step * dt
            if step % steps_per_period == 0:
                try:
                    self._command(controller, t)
                except Violation as err:
                    failure = {"time": err.time, "what": err.what}
                    break
            if self.push_body is not None:
                self.data.xfrc_applied[self.push_body, :2] = self.push.at(t + 0.5 * dt)
            if step % self.every == 0:  # the forces acting over this output step, at its start
                points, sole = self.contact_forces()
                record["u"].append(self.data.actuator_force.copy())
                record["forces"].append(points)
                record["sole"].append(sole)
            mujoco.mj_step(self.mj, self.data)
            step += 1
            if step % self.every == 0:
                sample(step * dt)
                what = self._failure(step * dt)
                if what:
                    failure = {"time": step * dt, "what": what}
        if len(record["t"]) < 2:
            raise Violation(0.0, f"the run failed before its first output step: {failure['what']}")
        n = len(record["t"])
        for key in ("u", "forces", "sole"):
            record[key] = record[key][: n - 1]
        if failure and log:
            log(f"t = {failure['time']:.3f} s: FAILED: {failure['what']}")
        return self._result(record, failure, time.perf_counter() - started, extra() if extra else {})

    def _result(self, record, failure, wall_time, extra):
        from ocp.fidelity.simulate import costs
        from ocp.result import Phase, Result, versions

        model, task = self.model, self.task
        t, q, v = (np.array(record[k]) for k in ("t", "q", "v"))
        u, forces = np.array(record["u"]), np.array(record["forces"])
        sole, foot = np.array(record["sole"]), np.array(record["foot"])
        base = sole.sum(axis=1)  # the floor's force on the foot: the plan's base reaction
        if self.base_index:
            forces[:, self.base_index[0]] = base
        normal = sole[:, :, 1].sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.where(normal > 1e-9, sole[:, :, 1] @ self.sole_along / normal, np.nan)
        constraints, series = {}, {"foot": foot}
        if self.foot is not None:
            moment = np.nan_to_num(cop) * normal  # the ankle torque the plan's foot constraint bounds
            constraints["foot"] = np.array(margins(moment, base[:, 0], normal, self.foot.a01, self.foot.a02,
                                                   self.foot.mu)).reshape(5, -1).T
            series.update(sole=sole.reshape(len(sole), 4), centre_of_pressure=cop[:, None])
        error, speed = np.abs(q[-1] - np.asarray(task.goal)), np.abs(v[-1])
        tilt, slip, lift = np.abs(foot[:, 2]), np.abs(foot[:, 0]), foot[:, 1]
        notes = []
        if failure is not None:
            notes.append(f"the run failed at t = {failure['time']:.3f} s: {failure['what']}")
        else:
            ends = {"joint": error.max() > GOAL_TOL, "rate": speed.max() > REST_TOL,
                    "tilt": tilt[-1] > TILT_TOL, "slip": slip[-1] > SLIP_TOL}
            if any(ends.values()):
                notes.append(f"ends {math.degrees(error.max()):.1f} deg from the goal (joint "
                             f"{int(np.argmax(error)) + 1}), moving at up to {speed.max():.3f} rad/s, the foot "
                             f"tilted {math.degrees(tilt[-1]):.2f} deg and {1000 * slip[-1]:.1f} mm from where it "
                             f"started, at t = {t[-1]:.2f} s")
        import mujoco

        validation = {
            "ok": not notes, "notes": notes,
            "simulation": {
                "failure": failure, "duration": float(t[-1]),
                "push": None if self.push is None else asdict(self.push),
                "final_angle_errors": error.tolist(), "final_rates": speed.tolist(),
                "goal_tol": GOAL_TOL, "rest_tol": REST_TOL, "sample": self.sample,
                "constraints": [f"foot: {m}" for m in MARGINS] if self.foot else [],
                "min_margin": float(np.nanmin(constraints["foot"])) if constraints else math.inf,
                "wall_time": wall_time,
            },
            "engine": {
                "name": "mujoco", "version": mujoco.__version__, "timestep": self.timestep, "solref": list(SOLREF),
                "contact_timeconst": self.contact_timeconst, "impratio": IMPRATIO, "touch": self.touch,
                "radius": RADIUS, "foot_mass": FOOT_MASS if self.foot else None,
                "worst_tilt": float(tilt.max()), "worst_slip": float(slip.max()),
                "worst_lift": float(np.abs(lift).max()), "final_tilt": float(tilt[-1]),
                "final_slip": float(slip[-1]), "tilt_tol": TILT_TOL, "slip_tol": SLIP_TOL,
                "series": {k: list(SERIES[k]) for k in series},
            },
            **({"min_foot_margin": float(np.nanmin(constraints["foot"]))} if constraints else {}),
            **extra,
        }
        status = f"failed at t = {failure['time']:.3f} s: {failure['what']}" if failure else "completed"
        phase = Phase(name="mujoco", status=status, success=failure is None, iterations=0, wall_time=wall_time,
                      build_time=0.0)
        options = {"transcription": "midpoint", "contacts": "mujoco", "inactive": "all", "pseudo_static": False,
                   "N": len(t) - 1, "T": float(t[-1]), "simulated": True, "engine": "mujoco"}
        return Result(
            task=task.name, backend=model.backend, options=options, point_names=tuple(model.point_names),
            active=tuple(task.contacts), t=t, q=q, v=v, u=u, forces=forces, base_reaction=base,
            points=np.array(record["points"]), constraints=constraints, series=series,
            grids={"series:foot": "nodes"}, costs=costs(model, task, t, q, v, u), phases=[phase],
            validation=validation, definition=task,
            model={"name": model.name, "backend": model.backend, "nq": model.nq, "urdf": model.urdf},
            versions=versions(),
        )

