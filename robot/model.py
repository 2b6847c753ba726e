"""The one interface every dynamics backend satisfies, and the only thing ``ocp/`` uses.

Symbols (README, "Notation"): q joint angles, v = dq/dt, a = dv/dt (rad, rad/s, rad/s^2);
tau joint torques (N m); M(q) the mass matrix; h(q, v) = C(q, v) v + G(q) the bias; points are
positions in the plane of motion (m), stacked as columns of a 2 x n_points matrix; link k's
centre of mass c_k(q) (m, (2,)) moves at J_k(q) v, and a force F on it adds the torques J_k^T F.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from robot.links import Links

#: Names of the casadi Functions of the interface, with their inputs and outputs.
INTERFACE = {
    "mass_matrix": (("q",), ("M",)),
    "bias": (("q", "v"), ("h",)),
    "gravity": (("q",), ("g",)),
    "coriolis_matrix": (("q", "v"), ("C",)),
    "inverse_dynamics": (("q", "v", "a"), ("tau",)),
    "forward_dynamics": (("q", "v", "tau"), ("a",)),
    "points": (("q",), ("p",)),
    "point_velocities": (("q", "v"), ("pdot",)),
    "com": (("q",), ("c",)),
    "com_acceleration": (("q", "v", "a"), ("c_ddot",)),
}


@dataclass(frozen=True, eq=False)
class Model:
    """A planar robot's dynamics as named casadi Functions.

    Attributes
    ----------
    name, backend
        What robot this is and which backend built it (``"closed_form"`` or ``"pinocchio"``).
    nq
        Number of joints (= number of velocities).
    point_names
        Names of the points whose kinematics ``points``, ``point_velocities`` and
        ``point_jacobian`` give, in column order.
    q_lower, q_upper
        Joint bounds, rad (m for a prismatic joint), shape (nq,); -inf, inf for a continuous joint.
    total_mass
        Sum of the moving links' masses, kg (a fixed base's is not counted: ``com`` has none of it).
    gravity_vector
        Gravitational acceleration in the plane, m/s^2, shape (2,).
    mass_matrix ... com_acceleration
        casadi Functions: ``mass_matrix(q) -> M`` (nq x nq), ``bias(q, v) -> h`` (nq),
        ``gravity(q) -> g`` (nq), ``coriolis_matrix(q, v) -> C`` (nq x nq, with C v the
        velocity-product torques), ``inverse_dynamics(q, v, a) -> tau``,
        ``forward_dynamics(q, v, tau) -> a``, ``points(q) -> p`` (2 x n_points),
        ``point_velocities(q, v) -> pdot`` (2 x n_points), ``com(q) -> c`` (2),
        ``com_acceleration(q, v, a) -> c_ddot`` (2).
    point_jacobians
        One casadi Function ``(q) -> J`` (2 x nq) per point; see :meth:`point_jacobian`.
    links
        The moving links (:class:`robot.links.Links`): their names (``link_names``), masses and
        centres of mass with their Jacobians; see :meth:`link_com` and :meth:`link_com_jacobian`.
    params
        The backend's description of the robot (the humanoid's ``HumanoidParams``), or None for a
        robot loaded from an arbitrary URDF. ``ocp/`` never reads it.
    urdf_path
        The URDF file the model was read from, or None.
    urdf
        The URDF text the model describes (what a saved Result carries to be redrawn), or None.
        For :func:`robot.load_urdf` it is the user's file as Pinocchio was given it: continuous
        joints written as revolute and, unless the robot already moves in the x-y plane with
        (e1, e2) = (x, y), the whole robot turned so that it does.
    joint_names, joint_kinds
        Names and kinds (``"revolute"``, ``"continuous"`` or ``"prismatic"``) of the joints, in
        q's order; None when the backend has none (then joints are called q1 ... qn).
    u_max
        Largest |u_j|, N m (N for a prismatic joint), shape (nq,); inf for no limit. Default inf.
    v_max
        Largest |v_j|, rad/s (m/s), shape (nq,); inf for no limit. Default inf.
    actuated
        Whether each joint has a motor (a joint without one has u_j = 0). Default all.
    """

    name: str
    backend: str
    nq: int
    point_names: tuple[str, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    total_mass: float
    gravity_vector: np.ndarray
    mass_matrix: ca.Function
    bias: ca.Function
    gravity: ca.Function
    coriolis_matrix: ca.Function
    inverse_dynamics: ca.Function
    forward_dynamics: ca.Function
    points: ca.Function
    point_velocities: ca.Function
    com: ca.Function
    com_acceleration: ca.Function
    point_jacobians: tuple[ca.Function, ...]
    links: Links
    params: object | None = None
    urdf_path: Path | None = None
    urdf: str | None = field(default=None, repr=False)
    extras: dict = field(default_factory=dict, repr=False)
    joint_names: tuple[str, ...] | None = None
    joint_kinds: tuple[str, ...] | None = None
    u_max: np.ndarray | None = None
    v_max: np.ndarray | None = None
    actuated: tuple[bool, ...] | None = None

    def __post_init__(self) -> None:
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)
        for label in ("u_max", "v_max"):
            value = getattr(self, label)
            value = np.full(self.nq, np.inf) if value is None else np.asarray(value, dtype=float)
            if value.shape != (self.nq,) or np.any(np.isnan(value)) or np.any(value < 0):
                raise TypeError(f"{self.name}: {label} must be {self.nq} limits >= 0, got {value}")
            set_(label, value)
        set_("actuated", (True,) * self.nq if self.actuated is None else tuple(bool(a) for a in self.actuated))
        for label in ("joint_names", "joint_kinds", "actuated"):
            value = getattr(self, label)
            if value is not None and len(value) != self.nq:
                raise TypeError(f"{self.name}: {label} has {len(value)} entries for {self.nq} joints")
        for fname, (inputs, outputs) in INTERFACE.items():
            f = getattr(self, fname)
            if tuple(f.name_in()) != inputs or tuple(f.name_out()) != outputs:
                raise TypeError(
                    f"{self.backend} backend: {fname} has inputs {f.name_in()} and outputs "
                    f"{f.name_out()}, expected {list(inputs)} -> {list(outputs)}"
                )
        if len(self.point_jacobians) != len(self.point_names):
            raise TypeError("one point Jacobian per point is required")
        if not isinstance(self.links, Links):
            raise TypeError(f"{self.name}: links must be a robot.links.Links, got {type(self.links).__name__}")
        for f in (*self.links.coms, *self.links.jacobians):
            if f.size1_in(0) != self.nq:
                raise TypeError(f"{self.name}: {f.name()} takes q of size {f.size1_in(0)}, expected {self.nq}")

    @property
    def n_points(self) -> int:
        return len(self.point_names)

    def joint_label(self, j: int) -> str:
        """Name of joint j (0-based) for messages: its URDF name, or q<j+1>."""
        return self.joint_names[j] if self.joint_names else f"q{j + 1}"

    def joint_index(self, name: str) -> int:
        """Index of the joint called ``name`` in q."""
        if not self.joint_names:
            raise ValueError(f"{self.name} ({self.backend} backend) has no joint names; its joints are q1 ... q{self.nq}")
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"{self.name} has no joint '{name}'; its joints are {list(self.joint_names)}") from None

    def point_index(self, name: str) -> int:
        """Column of the point called ``name`` in ``points`` and friends."""
        try:
            return self.point_names.index(name)
        except ValueError:
            raise ValueError(f"{self.name} has no point '{name}'; its points are {list(self.point_names)}") from None

    def point_jacobian(self, q, k: int | str):
        """Jacobian (2 x nq) of point ``k`` (index or name): its velocity is ``J @ v``."""
        if isinstance(k, str):
            k = self.point_index(k)
        if not 0 <= k < self.n_points:
            raise IndexError(f"point index {k} out of range for {self.n_points} points")
        return self.point_jacobians[k](q)

    @cached_property
    def moving_points(self) -> tuple[int, ...]:
        """Indices of the points the joints move: not those fixed to the base (the ankle)."""
        # A point whose Jacobian vanishes at three generic postures is fixed to the base (angles from
        # irrational frequencies, so that no two line up by accident; numpy.random costs 6 ms to import).
        qs = [np.pi * np.sin(np.sqrt(2.0 + j) * np.arange(1, self.nq + 1)) for j in range(3)]
        return tuple(k for k in range(self.n_points)
                     if any(np.any(np.abs(np.array(self.point_jacobian(q, k))) > 1e-12) for q in qs))

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the moving links, in chain order (link k is moved by joint k)."""
        return self.links.names

    @property
    def n_links(self) -> int:
        return len(self.links.names)

    def link_index(self, link: int | str) -> int:
        """Index of link ``link`` (its name, or an index, checked) in ``link_names``."""
        if isinstance(link, str):
            try:
                return self.links.names.index(link)
            except ValueError:
                raise ValueError(f"{self.name} has no link '{link}'; its links are {list(self.links.names)}") from None
        k = operator.index(link)
        if not 0 <= k < self.n_links:
            raise IndexError(f"link index {k} out of range for the {self.n_links} links of {self.name}")
        return k

    def link_com(self, q, link: int | str):
        """Centre of mass (m, (2,)) of link ``link`` (index or name) at q, numeric or symbolic."""
        return self.links.coms[self.link_index(link)](q)

    def link_com_jacobian(self, q, link: int | str):
        """Jacobian (2 x nq) of link ``link``'s centre of mass: it moves at ``J @ v``, and a force
        F (N) on it adds the joint torques ``J.T @ F``."""
        return self.links.jacobians[self.link_index(link)](q)

    @cached_property
    def contact_torques(self) -> ca.Function:
        """``contact_torques(q, f) -> tau_c``: joint torques of forces f (2 x n_points), one per point.

        tau_c = sum_k J_k(q)^T f[:, k], the contact part of the thesis's Q (Section 3.5).
        """
        q = ca.SX.sym("q", self.nq)
        f = ca.SX.sym("f", 2, self.n_points)
        tau = sum(self.point_jacobians[k](q).T @ f[:, k] for k in range(self.n_points))
        return ca.Function("contact_torques", [q, f], [tau], ["q", "f"], ["tau_c"])

    def functions(self) -> dict[str, ca.Function]:
        """All interface Functions by name, point Jacobians as ``point_jacobian_<k>``."""
        out = {name: getattr(self, name) for name in INTERFACE}
        out.update({f"point_jacobian_{k}": f for k, f in enumerate(self.point_jacobians)})
        return out


def check_shape(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape``, or a ValueError that names the argument."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr}")
    return arr
