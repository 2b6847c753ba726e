"""Standing, supine and prone (Section 4.1.1), four postures of ours, and the search for the nearest
feasible posture.

The thesis's Figure 4.1 is not in its text, so the postures are built from what it says:

- standing: upright, arms hanging, hands 0.79 m above the ground (the thesis quotes 0.77 m);
- supine: face up, knees up with the shank at 60 degrees, hips on the ground, trunk reclined at
  60 degrees and propped on straight arms whose hands rest on the ground behind the hips. The
  thesis places "the hips and the hands exactly on the floor" and has the hands hold still
  while the hips approach the feet; with the trunk flat and the hands beside the hips no contact
  would lie beyond the centre of mass and the ankle torque bound could not be met;
- prone: face down, shank flat with the knee on the ground, thigh and trunk in one straight
  line, upper arm vertical with the elbow on the ground and the forearm flat ahead of it.

The thesis has no others; these four are ours:

- kneeling: shank flat with the knee on the ground, thigh and trunk vertical above it, arms
  hanging. The knee carries nearly all the weight (the feet 20 N), so the feasible neighbour
  presses it 9 mm into the ground: the smooth contact bears 400 N at zero gap and the body's
  weight, 697 N, about 1 cm deep;
- all_fours: shank flat with the knee on the ground, thigh vertical, arms vertical and straight
  with the hands on the ground under the shoulders; the arms (0.637 m) are longer than the thigh
  (0.422 m), so the trunk rises from the hip to the shoulders by their difference (24 degrees);
- sitting: the legs of supine (shank at 60 degrees, knee up, hips on the ground behind the
  feet), trunk vertical, arms reaching forward horizontally over the knees. Hanging arms would
  put the hands 0.1 m below the ground; held forward they also bring the centre of mass towards
  the feet, which then carry more of the weight and the hips less (560 N, 6 mm deep);
- squat: on the feet alone, shank leaning 30 degrees forward, thigh horizontal (hips at knee
  height, 0.41 m), trunk leaning 45 degrees forward and arms reaching forward horizontally, so
  that the centre of mass lies over the sole, 0.09 m ahead of the ankle (with the trunk upright
  it would lie 0.08 m behind it, past the heel).

The humanoid faces -x (its toes, a01 long, point to -x), so supine and sitting lie behind the
heel at +x and prone, kneeling and all_fours ahead of it at -x.

With smooth contacts no nominal posture is exactly in equilibrium within the foot constraints of
Section 3.6, so :func:`nearest_feasible` turns the whole body about the ankle (q_1) until the
joint torques that hold it still respect them.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

import robot.foot as robot_foot
from robot.cache import remembered
from robot.contact import ContactModel
from robot.foot import Foot
from robot.model import Model, check_shape
from robot.params import HumanoidParams

POSTURES = ("standing", "supine", "prone", "kneeling", "all_fours", "sitting", "squat")

#: Points that touch the ground in each posture: the thesis's active contacts of its tasks, and
#: ours. The feet (at the ankle, the fixed base) are not among them.
CONTACTS = {"standing": (), "supine": ("hip", "hand"), "prone": ("knee", "elbow", "hand"),
            "kneeling": ("knee",), "all_fours": ("knee", "hand"), "sitting": ("hip",), "squat": ()}

SUPINE_SHANK_ANGLE = math.radians(60.0)
SUPINE_TRUNK_ANGLE = math.radians(60.0)
SITTING_SHANK_ANGLE = math.radians(60.0)
SQUAT_SHANK_ANGLE = math.radians(120.0)  # 30 degrees forward of vertical
SQUAT_TRUNK_ANGLE = math.radians(135.0)  # 45 degrees forward of vertical


def _relative(theta: list[float], params: HumanoidParams) -> np.ndarray:
    """Relative joint angles from absolute link angles, each wrapped into its Table 4.1 range."""
    q = np.diff(np.concatenate([[0.0], theta]))
    lower, upper = np.array(params.q_lower), np.array(params.q_upper)
    q = lower + np.mod(q - lower, 2 * np.pi)
    # An angle that lands just above an upper bound by wrapping is the bound itself (e.g. 2 pi).
    q = np.where(np.isclose(q - 2 * np.pi, lower) & (q > upper), q - 2 * np.pi, q)
    if np.any(q < lower - 1e-12) or np.any(q > upper + 1e-12):
        raise ValueError(f"posture angles {np.degrees(q).round(2)} deg are outside the joint bounds")
    return np.clip(q, lower, upper)


def _thigh_to_the_ground(name: str, t1: float, a: tuple[float, ...]) -> float:
    """Absolute angle of a thigh that reaches down from the knee of a shank at ``t1`` (rad) to
    put the hip on the ground, away from the feet."""
    knee_height = a[0] * math.sin(t1)
    if knee_height > a[1]:
        raise ValueError(f"{name} posture: the thigh is too short to bring the hip to the ground")
    return -math.asin(knee_height / a[1])


def nominal(name: str, params: HumanoidParams | None = None) -> np.ndarray:
    """Nominal joint angles (rad, shape (5,)) of one of :data:`POSTURES`."""
    p = params or HumanoidParams()
    a = p.a
    pi = math.pi
    if name == "standing":
        theta = [pi / 2, pi / 2, pi / 2, -pi / 2, -pi / 2]
    elif name == "supine":
        t1 = SUPINE_SHANK_ANGLE
        t2 = _thigh_to_the_ground(name, t1, a)
        # Trunk reclined, leaning back on straight arms whose hands rest on the ground behind.
        t3 = SUPINE_TRUNK_ANGLE
        shoulder_height = a[2] * math.sin(t3)
        arm = a[3] + a[4]
        if shoulder_height > arm:
            raise ValueError("supine posture: the arms are too short to reach the ground")
        t4 = -math.atan2(shoulder_height, math.sqrt(arm**2 - shoulder_height**2))
        theta = [t1, t2, t3, t4, t4]
    elif name == "prone":
        # Body line rising from the knee so that a vertical upper arm puts the elbow on the ground.
        alpha = math.asin(a[3] / (a[1] + a[2]))
        theta = [pi, pi - alpha, pi - alpha, 1.5 * pi, pi]
    elif name == "kneeling":
        theta = [pi, pi / 2, pi / 2, -pi / 2, -pi / 2]
    elif name == "all_fours":
        # Straight vertical arms on the ground: the shoulders at arm's height, above the hip's.
        rise = a[3] + a[4] - a[1]
        if abs(rise) > a[2]:
            raise ValueError("all_fours posture: the trunk is too short to span the arms' excess")
        theta = [pi, pi / 2, pi - math.asin(rise / a[2]), -pi / 2, -pi / 2]
    elif name == "sitting":
        t1 = SITTING_SHANK_ANGLE
        theta = [t1, _thigh_to_the_ground(name, t1, a), pi / 2, pi, pi]
    elif name == "squat":
        theta = [SQUAT_SHANK_ANGLE, 0.0, SQUAT_TRUNK_ANGLE, pi, pi]
    else:
        raise ValueError(f"unknown posture {name!r}; choose one of {', '.join(POSTURES)}")
    return _relative(theta, p)


@dataclass(frozen=True)
class FootLoad:
    """Static load on the removed feet at a posture held still (Section 3.6).

    Attributes
    ----------
    u1
        Ankle torque holding the posture, N m.
    ft, fn
        Tangential and normal force of the ground on the feet through the hinge, N.
    margins
        The foot constraints of :func:`robot.foot.margins`, each >= 0 when the feet hold.
    """

    u1: float
    ft: float
    fn: float
    margins: np.ndarray

    @property
    def feasible(self) -> bool:
        return bool(_holds(self.fn, self.margins))


def _holds(fn, margins) -> np.ndarray:
    """Whether the feet hold: a positive normal force and every margin >= 0 (each column of
    ``margins`` (5, n) for each of n loads)."""
    return (np.asarray(fn) > 0) & np.all(np.asarray(margins) >= 0, axis=0)


def static_torques(model: Model, q, contacts: tuple[str, ...], contact: ContactModel):
    """(u, f): the joint torques g(q) - J^T f that hold ``q`` still on the smooth contacts at
    ``contacts``, and their forces f (2 x points: at rest friction is tanh(0) = 0). ``q`` numeric
    (DM results) or casadi symbols."""
    points = model.points(q)
    f = type(points).zeros(2, model.n_points)
    for name in contacts:
        k = model.point_index(name)
        f[1, k] = contact.normal_force(points[1, k])
    return model.gravity(q) - model.contact_torques(q, f), f


def _static_load_function(model: Model, contacts: tuple[str, ...], contact: ContactModel) -> ca.Function:
    """(q) -> [u1, ft, fn] for the posture held still with smooth contacts at ``contacts``."""
    q = ca.SX.sym("q", model.nq)
    u, f = static_torques(model, q, contacts, contact)
    # Hinge reaction from the equilibrium of the whole body: m (a_C - g) - sum f, with a_C = 0.
    hinge = -model.total_mass * ca.DM(model.gravity_vector) - ca.sum2(f)
    return ca.Function("static_foot_load", [q], [ca.vertcat(u[0], hinge)], ["q"], ["u1_ft_fn"])


def _check(contact, foot) -> tuple[ContactModel, Foot]:
    contact = ContactModel() if contact is None else contact
    foot = Foot() if foot is None else foot
    if not isinstance(contact, ContactModel) or not isinstance(foot, Foot):
        raise ValueError("contact must be a robot.contact.ContactModel and foot a robot.foot.Foot")
    return contact, foot


def foot_load(model: Model, q, contacts: tuple[str, ...] = (), contact: ContactModel | None = None,
              foot: Foot | None = None) -> FootLoad:
    """Ankle torque and hinge force that hold ``q`` still, with smooth contacts at ``contacts``.

    ``contact`` and ``foot`` default to the thesis's parameters.
    """
    contact, foot = _check(contact, foot)
    q = check_shape("q", q, (model.nq,))
    u1, ft, fn = np.array(_static_load_function(model, tuple(contacts), contact)(q)).ravel()
    return _foot_load(u1, ft, fn, foot)


def _foot_load(u1: float, ft: float, fn: float, foot: Foot) -> FootLoad:
    margins = np.array(foot.margins(u1, ft, fn)).ravel()
    return FootLoad(float(u1), float(ft), float(fn), margins)


def nearest_feasible(
    model: Model,
    q,
    contacts: tuple[str, ...] = (),
    contact: ContactModel | None = None,
    foot: Foot | None = None,
    max_shift: float = math.radians(15.0),
    step: float = 1e-4,
) -> tuple[np.ndarray, float]:
    """Nearest posture to ``q`` that can be held still, found by turning the body about the ankle.

    The contact forces are those of ``contact`` and the feet are ``foot`` (the thesis's by
    default): a task searches its postures with its own parameters. Scans shifts of q_1 outwards
    from zero in steps of ``step`` (rad), then bisects the first feasible one against its
    infeasible neighbour to 1e-12 rad.

    Returns
    -------
    q_feasible, shift
        The feasible posture and the q_1 shift that produced it, rad.

    Raises
    ------
    ValueError
        If no shift within ``max_shift`` gives a feasible posture.
    """
    contact, foot = _check(contact, foot)
    q = check_shape("q", q, (model.nq,))
    load = _static_load_function(model, tuple(contacts), contact)
    bounds = (float(model.q_lower[0]), float(model.q_upper[0]))
    if _feasible(load, q, 0.0, bounds, foot):
        return q, 0.0
    # The scan takes 20 ms, each process: kept on disk, keyed by all it reads (the serialized
    # static load, a pure SX graph, is the model, the contacts and their law) and by the code that does it.
    search = functools.partial(_scan, load, q, bounds, contacts, foot, max_shift, step)
    if load.find_functions():  # it calls other Functions (a Callback serializes as its name alone): not kept
        shift = search()
    else:
        shift = remembered("postures", ["nearest_feasible", load.serialize(), q.tobytes(), repr(bounds), repr(foot),
                                        repr(float(max_shift)), repr(float(step)), _sources()], search)
    return _shifted(q, shift), shift


def _shifted(q: np.ndarray, delta: float) -> np.ndarray:
    out = q.copy()
    out[0] += delta
    return out


def _feasible(load: ca.Function, q: np.ndarray, delta: float, bounds, foot: Foot) -> bool:
    u1, ft, fn = np.array(load(_shifted(q, delta))).ravel()
    return bounds[0] <= q[0] + delta <= bounds[1] and _foot_load(u1, ft, fn, foot).feasible


def _scan(load: ca.Function, q: np.ndarray, bounds, contacts, foot: Foot, max_shift: float, step: float) -> float:
    """The q_1 shift of :func:`nearest_feasible` (rad): the first feasible one outwards from zero,
    bisected against its infeasible neighbour."""
    count = int(round(max_shift / step))
    grid = np.arange(1, count + 1) * step
    shifts = np.empty(2 * count)
    shifts[0::2], shifts[1::2] = grid, -grid  # +s before -s at equal distance
    batch = np.tile(q[:, None], (1, shifts.size))
    batch[0] += shifts
    u1, ft, fn = np.array(load.map(shifts.size)(batch))
    # Every shift's margins in one call (FootLoad.feasible on each: 5265 calls took 1.5 s).
    ok = _holds(fn, np.array(foot.margins(*(ca.DM(v).T for v in (u1, ft, fn)))))
    ok &= (batch[0] >= bounds[0]) & (batch[0] <= bounds[1])
    if not ok.any():
        raise ValueError(
            f"no posture within {math.degrees(max_shift):.1f} deg of q_1 = "
            f"{math.degrees(q[0]):.2f} deg satisfies the foot constraints with contacts {contacts}"
        )
    found = shifts[np.argmax(ok)]
    bad, good = found - math.copysign(step, found), found
    while abs(good - bad) > 1e-12:
        mid = 0.5 * (bad + good)
        bad, good = (bad, mid) if _feasible(load, q, mid, bounds, foot) else (mid, good)
    return float(good)


@functools.lru_cache(maxsize=1)
def _sources() -> str:
    """The code of the search and of the foot's margins it applies."""
    return Path(__file__).read_text() + Path(robot_foot.__file__).read_text()
