"""The Pinocchio backend: Pinocchio's own algorithms on casadi.SX, for any planar serial chain.

The URDF is parsed by Pinocchio and its templated RNEA, CRBA, ABA, kinematics, frame Jacobians
and centre-of-mass algorithms are run on ``casadi::SX`` by the compiled extension
``robot._pinocchio_casadi`` (Pinocchio's C++ CasADi backend; the pip wheel has no
``pinocchio.casadi``). The extension writes casadi Functions that are loaded here and reduced to
the plane of motion.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from robot.model import Model
from robot.params import HumanoidParams
from robot.urdf import (
    DEFAULT_GRAVITY,
    HUMANOID_URDF,
    PlanarChain,
    check_inertials,
    check_moving_bodies,
    check_planar_chain,
    humanoid_urdf,
    plane_gravity,
    read_urdf,
)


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
        URDF file. Every joint must be revolute about one common world axis, each hanging from the
        previous one.
    points
        Frame names whose planar kinematics the model exports, in order. Default: every joint.
    gravity
        Gravity in world coordinates, m/s^2. Default: the world's -z, (0, 0, -9.81), right for
        joints about x or y (a chain drawn in the y-z or x-z plane); joints about z need it given,
        e.g. (0, -9.81, 0). It must lie in the plane of motion: a component along the joint axis
        is an error, and so is a gravity perpendicular to the plane (pass (0, 0, 0) for none).
    name
        Model name; defaults to the URDF's robot name.

    Raises
    ------
    FileNotFoundError, ValueError
        One line naming the file, joint or link: not a URDF, not a planar serial chain, a link
        with negative or non-finite mass or inertia, a moving link without mass or without
        inertia about its joint axis, gravity out of the plane, an unknown point.
    """
    path = Path(path)
    return _build(read_urdf(path), points, gravity, name, source=f"URDF {path}", urdf_path=path)


def humanoid(params: HumanoidParams | None = None) -> Model:
    """The humanoid through the Pinocchio backend, from its URDF."""
    p = params or HumanoidParams()
    default = p == HumanoidParams()
    xml = HUMANOID_URDF.read_text() if default else humanoid_urdf(p)
    return _build(
        xml, p.point_names, (0.0, -p.g, 0.0), "humanoid", source="humanoid URDF",
        urdf_path=HUMANOID_URDF if default else None, params=p,
    )


def numeric_model(xml: str, gravity) -> pin.Model:
    """Numeric Pinocchio model of a URDF text with the given gravity."""
    model = pin.buildModelFromXML(xml)
    model.gravity.linear = np.asarray(gravity, dtype=float)
    return model


def default_gravity(chain: PlanarChain, source: str = "URDF") -> np.ndarray:
    """The world's -z, (0, 0, -9.81), checked to lie in the chain's plane of motion."""
    return plane_gravity(DEFAULT_GRAVITY, chain, source, default=True)


def _build(xml, points, gravity, name, source, urdf_path, params=None) -> Model:
    check_inertials(xml, source)
    try:
        model = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as err:
        raise ValueError(f"Pinocchio cannot parse {source}: {err}") from None
    chain = check_planar_chain(model, source)
    check_moving_bodies(model, chain, xml, source)
    points = tuple(chain.joint_names if points is None else points)
    for frame in points:
        if not model.existFrame(frame):
            raise ValueError(f"{source} has no frame named '{frame}'")
    gravity = default_gravity(chain, source) if gravity is None else plane_gravity(gravity, chain, source)

    with tempfile.TemporaryDirectory(prefix="getup-pinocchio-") as tmp:
        _native().generate(xml, list(points), gravity.tolist(), tmp)
        loaded = {f.stem: ca.Function.load(str(f)) for f in Path(tmp).glob("*.casadi")}

    rows = list(chain.plane)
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
        q_lower=np.array(model.lowerPositionLimit),
        q_upper=np.array(model.upperPositionLimit),
        total_mass=float(sum(inertia.mass for inertia in model.inertias)),
        gravity_vector=gravity[rows],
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
        params=params,
        urdf_path=urdf_path,
        urdf=xml,
        extras={"plane": chain.plane, "joint_names": chain.joint_names},
    )
