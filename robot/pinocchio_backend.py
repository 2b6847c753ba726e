"""The Pinocchio backend: Pinocchio's own algorithms on casadi.SX, for any planar serial chain.

The URDF is parsed by Pinocchio and its templated RNEA, CRBA, ABA, kinematics, frame Jacobians
and centre-of-mass algorithms are run on ``casadi::SX`` by the compiled extension
``robot._pinocchio_casadi`` (Pinocchio's C++ CasADi backend; the pip wheel has no
``pinocchio.casadi``). The extension writes casadi Functions that are loaded here and reduced to
the plane of motion.

Before that the URDF is put in a form the extension takes as it is: continuous joints become
revolute ones (Pinocchio's continuous joint has the configuration (cos q, sin q); as revolute it
has q itself, with the same dynamics), and a robot that moves in another plane than x-y is turned
by a fixed rotation at its root so that it moves in x-y (:func:`robot.urdf.in_plane_frame`): the
extension's x and y rows are then the plane coordinates (e1, e2) of :class:`robot.urdf.PlanarChain`.
"""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from robot import cache
from robot.links import from_pinocchio
from robot.model import Model
from robot.params import HumanoidParams
from robot.urdf import (
    DEFAULT_GRAVITY,
    HUMANOID_URDF,
    PlanarChain,
    check_inertials,
    check_moving_bodies,
    check_planar_chain,
    continuous_as_revolute,
    humanoid_urdf,
    in_plane_frame,
    joint_limits,
    plane_gravity,
    read_urdf,
)

if TYPE_CHECKING:
    import pinocchio as pin

#: The sources whose code shapes a built Model: part of its cache key (:func:`_build`).
_SOURCES = tuple(Path(__file__).with_name(f) for f in ("pinocchio_backend.py", "links.py", "model.py", "urdf.py"))


def _native():
    """The compiled extension, checked against the casadi it is loaded beside."""
    try:
        from robot import _pinocchio_casadi as native
    except ImportError as err:
        raise ImportError(
            "the Pinocchio backend needs the compiled extension robot._pinocchio_casadi, which "
            f"`pip install .` builds ({err}); reinstall the package to build it"
        ) from err
    if native.casadi_version != ca.__version__:
        raise ImportError(
            f"robot._pinocchio_casadi was built against casadi {native.casadi_version} but casadi "
            f"{ca.__version__} is installed; reinstall getup-trajopt to rebuild it"
        )
    return native


def load_urdf(
    path: str | Path,
    points: list[str] | tuple[str, ...] | None = None,
    gravity: tuple[float, float, float] | None = None,
    name: str | None = None,
) -> Model:
    """Model of a planar serial-chain URDF through Pinocchio's CasADi backend.

    Parameters
    ----------
    path
        URDF file: a serial chain of revolute, continuous and prismatic joints (fixed joints are
        merged into the body they hang from) with a fixed base. The revolute axes must be
        parallel, in the same sense, and the prismatic axes perpendicular to them: that plane of
        motion is detected, in any orientation.
    points
        Frame names (links and joints are frames) whose planar kinematics the model exports, in
        order; any of them can be a contact point of a task. Default: every moving joint.
    gravity
        Gravity in world coordinates, m/s^2. Default: the world's -z, (0, 0, -9.81), projected
        into the plane of motion (right for chains drawn in the x-z or y-z plane); a chain in the
        x-y plane needs it given, e.g. (0, -9.81, 0). A given gravity must lie in the plane: a
        component along the joint axis is an error, and so is a gravity perpendicular to the
        plane (pass (0, 0, 0) for none).
    name
        Model name; defaults to the URDF's robot name.

    Returns
    -------
    Model
        q holds one entry per joint, in chain order: the angle (rad) of a revolute or continuous
        joint, the displacement (m) of a prismatic one. Positions are in the plane coordinates
        (e1, e2) of :class:`robot.urdf.PlanarChain` (``model.extras["plane_basis"]``): e2 is the
        world's +z projected into the plane (the ground model's "up"), e1 = e2 x n, so positive
        angles turn counterclockwise seen from the tip of the joint axis n; for a chain about +y
        (x-z plane) that is (e1, e2) = (-x, z). Limits come from the URDF: ``q_lower``,
        ``q_upper`` its position limits (none for a continuous joint), ``u_max`` its effort
        limits, ``v_max`` its velocity limits (a velocity limit of 0 counts as none); a joint
        with effort limit 0 has no motor (``actuated``); a joint without a ``<limit>`` effort
        has an unbounded motor. Joint damping and friction are not modelled.

    Raises
    ------
    FileNotFoundError, ValueError
        One line naming the file, joint or link: not a URDF, a floating or planar joint, a
        branching chain, axes that are not planar, limits that cannot be met, a link with
        negative or non-finite mass or inertia, a moving link without mass or without inertia
        about its joint axis, gravity out of the plane, an unknown point.
    """
    path = Path(path)
    return _build(read_urdf(path), points, gravity, name, source=f"URDF {path}", urdf_path=path)


def humanoid(params: HumanoidParams | None = None) -> Model:
    """The humanoid through the Pinocchio backend, from its URDF."""
    p = params or HumanoidParams()
    default = p == HumanoidParams()
    xml = HUMANOID_URDF.read_text() if default else humanoid_urdf(p)
    # Its URDF's effort and velocity limits are placeholders: the closed forms have none either.
    return _build(
        xml, p.point_names, (0.0, -p.g, 0.0), "humanoid", source="humanoid URDF",
        urdf_path=HUMANOID_URDF if default else None, params=p, limits=False,
    )


def numeric_model(xml: str, gravity) -> pin.Model:
    """Numeric Pinocchio model of a URDF text with the given gravity."""
    import pinocchio as pin

    model = pin.buildModelFromXML(xml)
    model.gravity.linear = np.asarray(gravity, dtype=float)
    return model


def default_gravity(chain: PlanarChain, source: str = "URDF") -> np.ndarray:
    """The world's -z, (0, 0, -9.81), checked to lie in the chain's plane of motion."""
    return plane_gravity(DEFAULT_GRAVITY, chain, source, default=True)


def _parse(xml: str, source: str) -> pin.Model:
    import pinocchio as pin  # here, not above: a model read from the cache needs no Pinocchio

    try:
        return pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as err:
        raise ValueError(f"Pinocchio cannot parse {source}: {err}") from None


def _build(xml, points, gravity, name, source, urdf_path, params=None, limits=True) -> Model:
    """The Model of a URDF text, built once (:func:`_construct`) and then read from the disk cache
    (:func:`robot.cache.remembered`), keyed by the inputs, casadi's version, the compiled
    extension's file and the sources of the code that builds it."""
    spec = importlib.util.find_spec("robot._pinocchio_casadi")
    native = Path(spec.origin).stat() if spec and spec.origin else None
    parts = ["pinocchio model", xml, repr(tuple(points) if points is not None else None), repr(gravity), repr(name),
             source, str(urdf_path), repr(params), repr(limits), ca.__version__,
             repr((spec.origin, native.st_size, native.st_mtime_ns) if native else None),
             *(path.read_bytes() for path in _SOURCES)]
    return cache.remembered("models", parts, lambda: _construct(xml, points, gravity, name, source, urdf_path,
                                                                params, limits))


def _construct(xml, points, gravity, name, source, urdf_path, params, limits) -> Model:
    check_inertials(xml, source)
    joints = joint_limits(xml, source)
    revolute_xml = continuous_as_revolute(xml)
    world_chain = check_planar_chain(_parse(revolute_xml, source), source)
    check_moving_bodies(_parse(revolute_xml, source), world_chain, revolute_xml, source)
    gravity = default_gravity(world_chain, source) if gravity is None else plane_gravity(gravity, world_chain, source)
    xml = in_plane_frame(revolute_xml, world_chain)
    model = _parse(xml, source)
    chain = check_planar_chain(model, source)
    assert chain.plane == (0, 1) and chain.axis == 2, "the robot turned into its plane moves in x-y"
    points = tuple(chain.joint_names if points is None else points)
    for frame in points:
        if not model.existFrame(frame):
            raise ValueError(f"{source} has no frame named '{frame}'")
    rotation = np.vstack([world_chain.basis, world_chain.normal])
    plane_g = rotation @ gravity  # its third entry, along the axis, is zero
    spec = [joints[n] for n in chain.joint_names]
    kinds = tuple(j.kind for j in spec)

    with tempfile.TemporaryDirectory(prefix="getup-pinocchio-") as tmp:
        _native().generate(xml, list(points), plane_g.tolist(), tmp)
        try:
            loaded = {f.stem: ca.Function.load(str(f)) for f in Path(tmp).glob("*.casadi")}
        except RuntimeError as err:  # casadi's save does not check its writes: a cut file fails here
            raise RuntimeError(f"the Pinocchio backend could not read back the casadi Functions it wrote into "
                               f"{tmp} (is the disk of the temporary folder full, or a file-size limit set?): "
                               f"{err}") from None

    rows = [0, 1]
    q, v, a = (ca.SX.sym(s, model.nq) for s in "qva")

    def planar(fname, inputs, names_in, out_name):
        expr = loaded[fname](*inputs)
        return ca.Function(fname, inputs, [expr[rows, :]], names_in, [out_name])

    nq = model.nq
    return Model(
        name=name or model.name,
        backend="pinocchio",
        nq=nq,
        point_names=points,
        q_lower=np.array([j.lower for j in spec]),
        q_upper=np.array([j.upper for j in spec]),
        # the moving bodies only, as com(q) has them: a fixed base's mass never moves (the base reaction)
        total_mass=float(sum(inertia.mass for inertia in model.inertias[1:])),
        gravity_vector=plane_g[rows],
        mass_matrix=loaded["mass_matrix"],
        bias=loaded["bias"],
        gravity=loaded["gravity"],
        coriolis_matrix=loaded["coriolis_matrix"],
        inverse_dynamics=loaded["inverse_dynamics"],
        forward_dynamics=loaded["forward_dynamics"],
        points=planar("points", [q], ["q"], "p"),
        point_velocities=planar("point_velocities", [q, v], ["q", "v"], "pdot"),
        com=planar("com", [q], ["q"], "c"),
        com_acceleration=planar("com_acceleration", [q, v, a], ["q", "v", "a"], "c_ddot"),
        point_jacobians=tuple(
            planar(f"point_jacobian_{k}", [q], ["q"], "J") for k in range(len(points))
        ),
        links=from_pinocchio(model),
        params=params,
        urdf_path=urdf_path,
        urdf=xml,
        extras={"plane_basis": world_chain.basis, "normal": world_chain.normal, "gravity": gravity},
        joint_names=chain.joint_names,
        joint_kinds=kinds,
        u_max=np.array([j.effort if limits and j.actuated else np.inf for j in spec]),
        v_max=np.array([j.velocity if limits else np.inf for j in spec]),
        actuated=tuple(j.actuated or not limits for j in spec),
    )
