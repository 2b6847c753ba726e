"""What every scheme evaluates (ocp/formulation.py), on its own: which points carry forces,
the checks of a task, joint and input bounds, the named parameters, and the equations of motion
against the model's own mass matrix, bias and point Jacobians."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np
import pytest

import ocp
import robot
from ocp.assembly import Block, Layout
from ocp.formulation import (
    INACTIVE_POLICIES, Formulation, check_policy, check_task, contact_points, input_bounds, joint_bounds, limit_bounds)
from ocp.terms import Constraint
from robot.contact import ContactModel

# The humanoid's points, in column order: the ankle is the hinge fixed to the ground.
ANKLE, KNEE, HIP, SHOULDER, ELBOW, HAND = range(6)
DT = {"dt": 1}  # the parameter the midpoint rule declares


@pytest.fixture(scope="module")
def task() -> ocp.Task:
    return ocp.humanoid_task("supine_to_standing")


@pytest.fixture(scope="module")
def acrobot() -> robot.Model:
    """Two continuous joints (unbounded), the shoulder without a motor, the elbow up to 30 N m
    and both up to 30 rad/s (its URDF)."""
    return robot.load_urdf(robot.EXAMPLES / "acrobot.urdf", points=["shoulder", "elbow", "tip"])


def acrobot_task(**changes) -> ocp.Task:
    values = dict(name="swing", start=(0.0, 0.0), goal=(np.pi, 0.0), contacts=(), ground=False,
                  costs=(ocp.Torque(weight=(1.0, 1.0)),), N=4, T=2.0)
    return ocp.Task(**{**values, **changes})


# -- which points carry forces -----------------------------------------------------------------

@pytest.mark.parametrize("policy, forces, guarded", [
    ("minimal", (HIP, HAND), ()),
    ("all", (KNEE, HIP, SHOULDER, ELBOW, HAND), ()),
    ("guard", (HIP, HAND), (KNEE, SHOULDER, ELBOW)),
])
def test_contact_points_follow_the_policy(models, task, policy, forces, guarded):
    model = models["closed_form"]
    assert model.point_names == ("ankle", "knee", "hip", "shoulder", "elbow", "hand")  # ANKLE ... HAND
    assert task.contacts == ("hip", "hand")
    points = contact_points(model, task, policy)
    assert points.active == (HIP, HAND)
    assert points.others == (KNEE, SHOULDER, ELBOW)  # the ankle is fixed to the ground: never a contact
    assert points.force_points == forces and points.n_forces == len(forces)
    assert points.guard_points == guarded


def test_a_point_fixed_to_the_base_is_no_other_point(acrobot):
    points = contact_points(acrobot, acrobot_task(), "all")
    assert points.active == () and points.others == (1, 2)  # the shoulder point sits on the base's axis
    assert points.force_points == (1, 2)


def test_an_unknown_policy_is_named(models, task):
    assert check_policy("guard") == "guard"
    message = "unknown inactive-contact policy 'some'; choose one of minimal, all, guard"
    with pytest.raises(ValueError, match=message):
        check_policy("some")
    with pytest.raises(ValueError, match=message):
        contact_points(models["closed_form"], task, "some")
    assert INACTIVE_POLICIES == ("minimal", "all", "guard")


# -- checks of a task --------------------------------------------------------------------------

def test_a_task_that_fits_passes(acrobot, models, task):
    assert check_task(acrobot, acrobot_task(contacts=("tip",), actuated=("elbow",))) is None
    assert check_task(models["closed_form"], task) is None


@pytest.mark.parametrize("changes, message", [
    (dict(start=(0.0, 0.0, 0.0), goal=(0.0, 0.0, 0.0)), "start posture has 3 angles, acrobot has 2 joints"),
    (dict(q_lower=(-np.inf, -1.0), q_upper=(np.inf, 1.0), goal=(np.pi, 2.0)),
     r"goal posture is out of bounds: q_2 = 114.592 deg \(joint 'elbow'\) is outside \[-57.3, 57.3\] deg"),
    (dict(contacts=("hand",)), r"acrobot has no point 'hand'; its points are \['shoulder', 'elbow', 'tip'\]"),
    (dict(actuated=("wrist",)), r"acrobot has no joint 'wrist'; its joints are \['shoulder', 'elbow'\]"),
    (dict(costs=(ocp.Torque(weight=(1.0, 1.0, 1.0)),)), "L_u weight has 3 entries for 2 joints"),
    (dict(costs=(ocp.PointHeight("hand", 1.0),)), "acrobot has no point 'hand'"),
    (dict(q_lower=(-np.inf, 1.0), q_upper=(np.inf, 0.5)), "infeasible bounds: q_2 lower bound 1 is above its upper"),
], ids=["start length", "goal out of bounds", "contact point", "actuated joint", "term weight", "term point",
        "infeasible bounds"])
def test_a_task_that_does_not_fit_is_named(acrobot, changes, message):
    with pytest.raises(ValueError, match=message):
        check_task(acrobot, acrobot_task(**changes))


def test_a_model_without_joint_names_names_that(models, task):
    with pytest.raises(ValueError, match="has no joint names; its joints are q1 ... q5"):
        check_task(models["closed_form"], task.with_options(actuated=("ankle",)))


# -- bounds ------------------------------------------------------------------------------------

def test_joint_bounds_are_the_tasks_or_else_the_models(acrobot, models, task):
    lower, upper = joint_bounds(acrobot, acrobot_task())
    # Continuous joints: unbounded, and a task that does not bound them leaves them so.
    np.testing.assert_array_equal(lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(upper, [np.inf, np.inf])
    lower, upper = joint_bounds(acrobot, acrobot_task(q_lower=(-np.inf, -1.0), q_upper=(np.inf, 2.0)))
    np.testing.assert_array_equal(lower, [-np.inf, -1.0])
    np.testing.assert_array_equal(upper, [np.inf, 2.0])
    lower, upper = joint_bounds(acrobot, acrobot_task(q_upper=(np.inf, 2.0)))  # one side given, the other the model's
    np.testing.assert_array_equal(lower, [-np.inf, -np.inf])
    np.testing.assert_array_equal(upper, [np.inf, 2.0])
    humanoid = models["closed_form"]
    np.testing.assert_array_equal(joint_bounds(humanoid, task)[0], humanoid.q_lower)
    wider = task.with_options(q_lower=tuple(humanoid.q_lower - 0.1))
    lower, upper = joint_bounds(humanoid, wider)
    np.testing.assert_allclose(lower, humanoid.q_lower - 0.1, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(upper, humanoid.q_upper)


def test_bounds_of_another_robot_are_named(acrobot):
    task = acrobot_task(start=(0.0,) * 3, goal=(0.0,) * 3, q_lower=(-1.0,) * 3)
    with pytest.raises(ValueError, match="q_lower has 3 entries, acrobot has 2 joints"):
        joint_bounds(acrobot, task)


def test_input_bounds_fix_a_joint_without_a_motor(acrobot):
    bounds = input_bounds(acrobot, acrobot_task())
    np.testing.assert_array_equal(bounds["u"][1], [0.0, 30.0])  # the shoulder has none
    np.testing.assert_array_equal(bounds["u"][0], [-0.0, -30.0])
    np.testing.assert_array_equal(bounds["v"][1], [30.0, 30.0])
    # The task's motors replace the URDF's: a motor named here without a limit has none.
    bounds = input_bounds(acrobot, acrobot_task(actuated=("shoulder",), v_max=(np.inf, 10.0)))
    np.testing.assert_array_equal(bounds["u"][1], [np.inf, 0.0])
    np.testing.assert_array_equal(bounds["v"][1], [np.inf, 10.0])


def layout(nq: int, N: int) -> Layout:
    return Layout((Block("q", (N + 1, nq), "nodes"), Block("v", (N + 1, nq), "nodes"),
                   Block("u", (N, nq), "intervals"), Block("f", (N, 1, 2), "intervals")))


def scheme_bounds(lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """What a scheme hands over: joints within [-5, 5], at rest at both ends, torques within
    [-20, 20] on the first interval, everything else free."""
    lo = {b.name: np.full(b.shape, -np.inf) for b in lay.blocks}
    hi = {b.name: np.full(b.shape, np.inf) for b in lay.blocks}
    lo["q"][:], hi["q"][:] = -5.0, 5.0
    lo["v"][[0, -1]] = hi["v"][[0, -1]] = 0.0
    lo["u"][0], hi["u"][0] = -20.0, 20.0
    return lay.pack(lo), lay.pack(hi)


def test_limit_bounds_narrow_the_torques_and_rates(acrobot):
    lay = layout(acrobot.nq, 4)
    lbx, ubx = scheme_bounds(lay)
    lo, hi = (lay.unpack(b) for b in limit_bounds(lay, lbx, ubx, acrobot, acrobot_task()))
    np.testing.assert_array_equal(lo["u"][:, 0], 0.0)  # no motor: u fixed to 0 on every interval
    np.testing.assert_array_equal(hi["u"][:, 0], 0.0)
    np.testing.assert_array_equal(hi["u"][:, 1], [20.0, 30.0, 30.0, 30.0])  # the scheme's tighter bound stays
    np.testing.assert_array_equal(lo["u"][:, 1], [-20.0, -30.0, -30.0, -30.0])
    np.testing.assert_array_equal(hi["v"][1:-1], 30.0)
    np.testing.assert_array_equal(lo["v"][1:-1], -30.0)
    np.testing.assert_array_equal(hi["v"][[0, -1]], 0.0)  # at rest at the ends, as the scheme said
    np.testing.assert_array_equal(lo["q"], -5.0)  # the other blocks are the scheme's
    np.testing.assert_array_equal(hi["f"], np.inf)
    # The task's limits replace the model's: both joints driven, the shoulder up to 5 N m.
    task = acrobot_task(actuated=("shoulder", "elbow"), u_max=(5.0, np.inf), v_max=(np.inf, 10.0))
    lo, hi = (lay.unpack(b) for b in limit_bounds(lay, lbx, ubx, acrobot, task))
    np.testing.assert_array_equal(hi["u"], [[5.0, 20.0]] + [[5.0, np.inf]] * 3)
    np.testing.assert_array_equal(lo["v"][1:-1], [[-np.inf, -10.0]] * 3)


def test_limit_bounds_leave_a_layout_without_rates_alone(acrobot):
    lay = Layout((Block("q", (5, 2), "nodes"), Block("u", (4, 2), "intervals")))
    lbx, ubx = np.full(lay.n_variables, -np.inf), np.full(lay.n_variables, np.inf)
    lo, hi = (lay.unpack(b) for b in limit_bounds(lay, lbx, ubx, acrobot, acrobot_task()))
    np.testing.assert_array_equal(hi["u"], [[0.0, 30.0]] * 4)
    np.testing.assert_array_equal(hi["q"], np.inf)


# -- the formulation ---------------------------------------------------------------------------

def test_the_humanoid_formulation_declares_its_parameters(models, task):
    """The names tests/test_problem.py expects of the whole problem, in declaration order: the
    scheme's, the contact model's, then each term's, with their sizes."""
    form = Formulation(models["closed_form"], task, "augmented", "minimal", False, DT)
    assert form.spec.names == (
        "dt", "contact.F0", "contact.kappa", "contact.mu", "contact.xdot_ref", "L_u.weight", "L_qd.weight",
        "L_qdd.weight", "L_yH.weight", "foot.a01", "foot.a02", "foot.mu")
    index = form.spec.unpack(np.arange(form.spec.size))
    assert {k: v.size for k, v in index.items()}["L_u.weight"] == 5 and form.spec.size == 1 + 4 + 5 + 3 + 3
    values = form.parameter_values(task, {"dt": 0.05})
    packed = form.spec.unpack(form.spec.pack(values))
    np.testing.assert_array_equal(packed["L_u.weight"], task.term("L_u").weight)
    assert packed["contact.kappa"] == task.contact.kappa and packed["foot.a01"] == task.constraints[0].foot.a01
    assert set(form.term_parameters(task.constraints[0])) == {"a01", "a02", "mu"}


def random_state(rng, model, task):
    """Near the task's start (points near the ground, where the contact forces are moderate)."""
    return {"q": np.asarray(task.start) + 0.1 * rng.standard_normal(model.nq), "v": rng.standard_normal(model.nq),
            "a": rng.standard_normal(model.nq), "u": rng.standard_normal(model.nq), "s": 0.3}


def interval_at(form, at: dict, f: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    nq = form.model.nq
    q, v, a, u = (ca.SX.sym(k, nq) for k in "qvau")
    s = ca.SX.sym("s")
    variables = form.variables()
    out = form.interval(q, v, None if at.get("explicit") else a, u, variables, s)
    names = ["dynamics", "modelled", "forces", "base_reaction", "a"]
    fn = ca.Function("interval", [q, v, a, u, s, *variables.values(), form.p], [out[k] for k in names])
    given = [f] if variables else []
    return {k: np.array(val) for k, val in zip(names, fn(at["q"], at["v"], at["a"], at["u"], at["s"], *given, p))}


def expected_torques(model, q, forces, points) -> np.ndarray:
    """sum_k J_k(q)^T f_k over the points that carry forces."""
    return sum(np.array(model.point_jacobian(q, k)).T @ forces[:, j] for j, k in enumerate(points))


SOFT = ContactModel(F0=300.0, kappa=2.0e4, mu=0.7, xdot_ref=0.1)  # not the defaults: the parameters must count


def parameters(form, task) -> np.ndarray:
    return form.spec.pack(form.parameter_values(task.with_options(contact=SOFT), {"dt": 0.05}))


@pytest.mark.parametrize("inactive", ["minimal", "all"])
def test_the_equations_of_motion_are_the_models(model, task, rng, inactive):
    """With augmented contacts the residual is M a + h - u - sum_k J_k^T f_k over the points that
    carry forces, f the NLP's force variables; pseudo-static, G - u - sum_k J_k^T f_k."""
    at = random_state(rng, model, task)
    for pseudo_static in (False, True):
        form = Formulation(model, task, "augmented", inactive, pseudo_static, DT)
        f = rng.standard_normal((2, form.points.n_forces)) * 100.0
        out = interval_at(form, at, f, parameters(form, task))
        q, v, a, u = at["q"], at["v"], at["a"], at["u"]
        inertia = np.array(model.mass_matrix(q)) @ a + np.array(model.bias(q, v)).ravel()
        left = np.array(model.gravity(q)).ravel() if pseudo_static else inertia
        expected = left - u - expected_torques(model, q, f, form.points.force_points)
        np.testing.assert_allclose(out["dynamics"].ravel(), expected, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(out["forces"], f)


def test_embedded_forces_are_the_contact_models(models, task, rng):
    """Embedded, the forces in the equations of motion are the contact model's at each force
    point's height and sliding speed, with the NLP's contact parameters."""
    model = models["closed_form"]
    form = Formulation(model, task, "embedded", "minimal", False, DT)
    assert form.variables() == {}
    at = random_state(rng, model, task)
    out = interval_at(form, at, None, parameters(form, task))
    heights = np.array(model.points(at["q"]))[1]
    speeds = np.array(model.point_velocities(at["q"], at["v"]))[0]
    modelled = np.column_stack([np.array(SOFT.forces(heights[k], speeds[k])).ravel() for k in (HIP, HAND)])
    assert np.all(np.abs(modelled) > 1e-3)  # both points near the ground: a test of the forces, not of zeros
    np.testing.assert_allclose(out["modelled"], modelled, rtol=1e-12)
    np.testing.assert_allclose(out["forces"], modelled, rtol=1e-12)
    q, v, a, u = at["q"], at["v"], at["a"], at["u"]
    expected = np.array(model.mass_matrix(q)) @ a + np.array(model.bias(q, v)).ravel() - u \
        - expected_torques(model, q, modelled, (HIP, HAND))
    np.testing.assert_allclose(out["dynamics"].ravel(), expected, rtol=1e-9, atol=1e-9)
    # The base reaction balances the whole body, with the contact forces where they act.
    com_acc = np.array(model.com_acceleration(q, v, a)).ravel()
    reaction = model.total_mass * (com_acc - model.gravity_vector) - modelled.sum(axis=1)
    np.testing.assert_allclose(out["base_reaction"].ravel(), reaction, rtol=1e-9, atol=1e-9)


def test_an_explicit_scheme_gets_the_forward_dynamics(models, task, rng):
    model = models["closed_form"]
    form = Formulation(model, task, "augmented", "minimal", False, DT)
    at = {**random_state(rng, model, task), "explicit": True}
    f = rng.standard_normal((2, form.points.n_forces)) * 100.0
    out = interval_at(form, at, f, parameters(form, task))
    assert out["dynamics"].size == 0
    q, v, u = at["q"], at["v"], at["u"]
    # The accelerations solve M a = u + J^T f - h.
    rhs = u + expected_torques(model, q, f, form.points.force_points) - np.array(model.bias(q, v)).ravel()
    np.testing.assert_allclose(np.array(model.mass_matrix(q)) @ out["a"].ravel(), rhs, rtol=1e-9, atol=1e-9)
    static = Formulation(model, task, "augmented", "minimal", True, DT)
    with pytest.raises(ValueError, match="no pseudo-static form"):
        static.interval(*(ca.SX.sym(k, model.nq) for k in "qv"), None, ca.SX.sym("u", model.nq),
                        static.variables(), ca.SX.sym("s"))


@pytest.mark.parametrize("contacts, rows", [("augmented", ["force_model", "foot"]), ("embedded", ["foot"])])
def test_terms_go_where_their_inputs_are(models, task, contacts, rows):
    """Terms of the state alone at the nodes, the others with the inputs; the contact
    formulation's rows come first."""
    model = models["closed_form"]
    form = Formulation(model, task, contacts, "minimal", False, DT)
    q, v, a, u = (ca.SX.sym(k, model.nq) for k in "qvau")
    s = ca.SX.sym("s")
    costs, constraints = form.state(q, v, s)
    assert set(costs) == {"L_qd", "L_yH"} and constraints == []
    out = form.interval(q, v, a, u, form.variables(), s)
    assert set(out["costs"]) == {"L_u", "L_qdd"}
    assert [c[0] for c in out["constraints"]] == rows


def test_the_guard_keeps_the_other_points_above_ground(models, task, rng):
    model = models["closed_form"]
    form = Formulation(model, task, "augmented", "guard", False, DT)
    q, v, s = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nq), ca.SX.sym("s")
    _, constraints = form.state(q, v, s)
    [(name, g, lower, upper, at_ends)] = constraints
    assert name == "guard" and not at_ends  # the fixed end postures need not meet it
    np.testing.assert_array_equal(lower, 0.0)
    np.testing.assert_array_equal(upper, np.inf)
    q0 = np.asarray(task.start) + 0.1 * rng.standard_normal(model.nq)
    heights = np.array(ca.Function("guard", [q], [g])(q0)).ravel()
    np.testing.assert_allclose(heights, np.array(model.points(q0))[1, [KNEE, SHOULDER, ELBOW]], rtol=1e-14)


@dataclass(frozen=True)
class ForcesAt(Constraint):
    """Every point's contact force as a term reads it (not registered: this file's only)."""

    name: str = "forces_at"
    needs_inputs: ClassVar[bool] = True

    def expression(self, at, p):
        return ca.vec(at.forces)


def test_a_term_reads_each_points_force_where_it_acts(models, task, rng):
    """A term sees 2 x n_points forces: the force variables at the points that carry them, zero
    on the others (the Point's contract), whichever subset of points carries forces."""
    model = models["closed_form"]
    form = Formulation(model, task.with_options(constraints=(ForcesAt(),)), "augmented", "minimal", False, DT)
    q, v, a, u = (ca.SX.sym(k, model.nq) for k in "qvau")
    variables = form.variables()
    out = form.interval(q, v, a, u, variables, ca.SX.sym("s"))
    [g] = [c[1] for c in out["constraints"] if c[0] == "forces_at"]
    f = rng.standard_normal((2, form.points.n_forces))
    per_point = np.array(ca.Function("forces_at", [variables["f"]], [g])(f)).reshape(2, model.n_points, order="F")
    np.testing.assert_array_equal(per_point[:, [HIP, HAND]], f)
    np.testing.assert_array_equal(per_point[:, [ANKLE, KNEE, SHOULDER, ELBOW]], 0.0)
