"""Cost and constraint terms (ocp/terms.py) on their own: each integrand at a point of a real
model equals its docstring's formula computed by hand, parameters are declared by name and
read from the NLP's parameters (not from the term's fields), and terms survive a save and load."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import robot
from ocp import terms as terms_module
from ocp.humanoid import FootConstraint
from ocp.terms import TERM_TYPES, Acceleration, Cost, Point, PointHeight, Torque, Velocity, term_from_dict
from robot.foot import Foot

G = 9.81  # m/s^2, both models' gravity


@pytest.fixture(scope="module")
def acrobot() -> robot.Model:
    """Two 1 m links of 1 kg, their centres of mass halfway, hanging along -y at q = 0."""
    return robot.load_urdf(robot.EXAMPLES / "acrobot.urdf", points=["shoulder", "elbow", "tip"])


def direction(angle):
    """Where a unit link at absolute angle ``angle`` points (0: straight down)."""
    return np.array([np.sin(angle), -np.cos(angle)])


def direction_ddot(angle, rate, acceleration):
    return np.array([np.cos(angle) * acceleration - np.sin(angle) * rate**2,
                     np.sin(angle) * acceleration + np.cos(angle) * rate**2])


def motion(rng, model):
    return {"q": rng.uniform(-np.pi, np.pi, model.nq), "v": rng.standard_normal(model.nq),
            "a": rng.standard_normal(model.nq), "u": rng.standard_normal(model.nq),
            "forces": rng.standard_normal((2, model.n_points)), "s": float(rng.uniform(0, 1))}


def evaluate(term, model, values: dict, at: dict, inertial: bool = True) -> np.ndarray:
    """The term's integrand (a cost) or expression (a constraint) at the numbers ``at``, with its
    parameters given the numbers ``values`` by local name. A term of the state alone is
    evaluated at a point without inputs, as the transcriptions evaluate it at the nodes."""
    q, v, s = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nq), ca.SX.sym("s")
    inputs = {"a": ca.SX.sym("a", model.nq), "u": ca.SX.sym("u", model.nq),
              "forces": ca.SX.sym("forces", 2, model.n_points)} if term.needs_inputs else {}
    p = {name: ca.SX.sym(name, size) for name, size in term.parameters(model.nq).items()}
    point = Point(model, q, v, s, **inputs, inertial=inertial)
    out = term.integrand(point, p) if isinstance(term, Cost) else term.expression(point, p)
    f = ca.Function("term", [q, v, s, *inputs.values(), *p.values()], [out])
    return np.array(f(at["q"], at["v"], at["s"], *[at[k] for k in inputs], *[values[k] for k in p])).ravel()


# -- integrands --------------------------------------------------------------------------------

def test_torque_is_the_weighted_sum_of_squared_torques(acrobot, rng):
    term = Torque(weight=(2.0, 0.5))
    at = motion(rng, acrobot)
    w = np.array([3.0, 0.25])  # not the term's own weight: the NLP's parameter is what counts
    expected = w[0] * at["u"][0] ** 2 + w[1] * at["u"][1] ** 2
    assert term.needs_inputs
    np.testing.assert_allclose(evaluate(term, acrobot, {"weight": w}, at), [expected], rtol=1e-14)


def test_velocity_is_the_weighted_squared_speed(acrobot, rng):
    term = Velocity(2.0)
    at = motion(rng, acrobot)
    assert not term.needs_inputs  # evaluated at the nodes, without inputs
    np.testing.assert_allclose(evaluate(term, acrobot, {"weight": 7.0}, at), [7.0 * np.sum(at["v"] ** 2)],
                               rtol=1e-14)


def test_acceleration_is_the_weighted_squared_acceleration(acrobot, rng):
    term = Acceleration(2.0)
    at = motion(rng, acrobot)
    assert term.needs_inputs
    np.testing.assert_allclose(evaluate(term, acrobot, {"weight": 0.3}, at), [0.3 * np.sum(at["a"] ** 2)],
                               rtol=1e-14)


@pytest.mark.parametrize("relaxed", [True, False])
def test_point_height_is_the_weighted_squared_height_relaxed_in_time(acrobot, rng, relaxed):
    term = PointHeight("tip", 2.0, relaxed=relaxed)
    at = motion(rng, acrobot)
    q1, q2 = at["q"]
    height = direction(q1)[1] + direction(q1 + q2)[1]  # two unit links from the shoulder at y = 0
    expected = 5.0 * height**2 * ((1 - at["s"]) if relaxed else 1.0)
    assert not term.needs_inputs
    np.testing.assert_allclose(evaluate(term, acrobot, {"weight": 5.0}, at), [expected], rtol=1e-12)


def test_the_foot_constraint_is_its_five_margins_on_the_base_reaction(models, rng):
    model = models["closed_form"]
    term = FootConstraint(Foot(a01=0.2, a02=0.058, mu=1.0), joint=0)
    at = {**motion(rng, model), "v": np.zeros(model.nq), "a": np.zeros(model.nq),
          "forces": np.zeros((2, model.n_points))}
    p = {"a01": 0.25, "a02": 0.07, "mu": 0.6}  # the parameters', not the foot's
    ft, fn = 0.0, model.links.masses.sum() * G  # held still, the ankle hinge carries the whole weight
    u1 = at["u"][0]
    expected = [fn, p["mu"] * fn - ft, p["mu"] * fn + ft, u1 + p["a01"] * fn, p["a02"] * fn - u1]
    np.testing.assert_allclose(evaluate(term, model, p, at), expected, rtol=1e-12, atol=1e-9)


# -- the base reaction -------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["acrobot", "humanoid"])
def test_held_still_the_base_carries_the_weight_of_the_moving_bodies(acrobot, models, rng, name):
    model = acrobot if name == "acrobot" else models["closed_form"]
    mass = 2.0 if name == "acrobot" else model.links.masses.sum()  # the acrobot's URDF: two 1 kg links
    assert model.total_mass == pytest.approx(mass, rel=1e-12)
    q = rng.uniform(-np.pi, np.pi, model.nq)
    zero = np.zeros(model.nq)
    at = Point(model, ca.DM(q), ca.DM(zero), 0.0, a=ca.DM(zero), u=ca.DM(zero), forces=ca.DM.zeros(2, model.n_points))
    np.testing.assert_allclose(np.array(ca.DM(at.base_reaction)).ravel(), [0.0, mass * G], atol=1e-9)


def test_the_base_reaction_balances_the_whole_body(acrobot, rng):
    """m (a_C - g) - sum f, with the acrobot's centre of mass 0.75 e(q1) + 0.25 e(q1 + q2)
    (e: a unit link's direction) differentiated twice by hand."""
    at = motion(rng, acrobot)
    (q1, q2), (v1, v2), (a1, a2) = at["q"], at["v"], at["a"]
    com_acc = 0.75 * direction_ddot(q1, v1, a1) + 0.25 * direction_ddot(q1 + q2, v1 + v2, a1 + a2)
    gravity = np.array([0.0, -G])
    for inertial, expected in ((True, 2.0 * (com_acc - gravity)), (False, -2.0 * gravity)):
        point = Point(acrobot, ca.DM(at["q"]), ca.DM(at["v"]), at["s"], a=ca.DM(at["a"]), u=ca.DM(at["u"]),
                      forces=ca.DM(at["forces"]), inertial=inertial)
        np.testing.assert_allclose(np.array(ca.DM(point.base_reaction)).ravel(),
                                   expected - at["forces"].sum(axis=1), rtol=1e-10, atol=1e-12)


# -- parameters, checks and structure ----------------------------------------------------------

DECLARED = [
    (Torque(weight=(1.0, 2.0)), {"weight": 2}),
    (Velocity(3.0), {"weight": 1}),
    (Acceleration(4.0), {"weight": 1}),
    (PointHeight("tip", 5.0), {"weight": 1}),
    (FootConstraint(Foot(a01=0.1, a02=0.05, mu=0.8)), {"a01": 1, "a02": 1, "mu": 1}),
]


@pytest.mark.parametrize("term, declared", DECLARED, ids=[type(t).__name__ for t, _ in DECLARED])
def test_terms_declare_their_parameters_by_name(term, declared):
    assert term.parameters(2) == declared
    values = term.values()
    assert set(values) == set(declared)
    for name, size in declared.items():
        assert np.size(values[name]) == size
    expected = {"weight": getattr(term, "weight", None)} if "weight" in declared else term.foot.values()
    for name in declared:
        np.testing.assert_array_equal(np.ravel(values[name]), np.ravel(expected[name]))


def test_check_names_what_does_not_fit_the_model(acrobot):
    Torque(weight=(1.0, 1.0)).check(acrobot)  # fits: no error
    PointHeight("tip", 1.0).check(acrobot)
    FootConstraint(joint=1).check(acrobot)
    with pytest.raises(ValueError, match="L_u weight has 3 entries for 2 joints"):
        Torque(weight=(1.0, 1.0, 1.0)).check(acrobot)
    with pytest.raises(ValueError, match="my_torque weight has 1 entries"):
        Torque(weight=(1.0,), name="my_torque").check(acrobot)
    with pytest.raises(ValueError, match=r"no point 'hand'; its points are \['shoulder', 'elbow', 'tip'\]"):
        PointHeight("hand", 1.0).check(acrobot)
    with pytest.raises(ValueError, match="FootConstraint.joint 2 is not a joint of acrobot"):
        FootConstraint(joint=2).check(acrobot)


def test_weights_must_be_non_negative_numbers():
    with pytest.raises(ValueError, match="L_u weight must be non-negative"):
        Torque(weight=(1.0, -1.0))
    with pytest.raises(ValueError, match="L_qd weight must be non-negative"):
        Velocity(-0.5)
    with pytest.raises(ValueError, match="L_qdd weight must be a number"):
        Acceleration("heavy")


CHANGES = [  # (term, new parameter values, new structural fields)
    (Torque(weight=(1.0, 2.0)), {"weight": (5.0, 6.0)}, {"name": "other"}),
    (Velocity(1.0), {"weight": 9.0}, {"name": "other"}),
    (Acceleration(1.0), {"weight": 9.0}, {"name": "other"}),
    (PointHeight("tip", 1.0), {"weight": 9.0}, {"point": "elbow", "relaxed": False, "name": "other"}),
    (FootConstraint(), {"foot": Foot(a01=0.3, a02=0.1, mu=0.5)}, {"joint": 1, "name": "other"}),
]


@pytest.mark.parametrize("term, weights, structural", CHANGES, ids=[type(c[0]).__name__ for c in CHANGES])
def test_structure_changes_with_structural_fields_only(term, weights, structural):
    """A new weight is a new parameter value of the same NLP; a new point or flag is another NLP."""
    assert replace(term, **weights).structure() == term.structure()
    for field, value in structural.items():
        assert replace(term, **{field: value}).structure() != term.structure(), field


# -- saving and loading ------------------------------------------------------------------------

ALL_TERMS = [Torque(weight=(1.0, 0.5)), Velocity(3.0, name="speed"), Acceleration(4.0),
             PointHeight("hand", 5.0, relaxed=False), FootConstraint(Foot(a01=0.1, a02=0.05, mu=0.8), joint=1)]


def test_every_registered_type_is_covered():
    # A type registered later (an application's) needs its own line in ALL_TERMS.
    assert set(TERM_TYPES) == {type(t).__name__ for t in ALL_TERMS}


@pytest.mark.parametrize("term", ALL_TERMS, ids=lambda t: type(t).__name__)
def test_a_term_survives_to_dict_and_json(term):
    data = term.to_dict()
    assert data["type"] == type(term).__name__ and data["module"] == type(term).__module__
    assert term_from_dict(data) == term
    assert term_from_dict(json.loads(json.dumps(data))) == term  # lists back to tuples


def test_a_saved_term_imports_the_module_that_defines_it():
    """In a fresh process nothing has imported ocp.humanoid: its foot constraint loads from the
    module its dictionary names, and a file written before terms named their module loads by
    the type's known home."""
    data = FootConstraint(Foot(a01=0.1, a02=0.05, mu=0.8), joint=1).to_dict()
    old = {k: v for k, v in data.items() if k != "module"}
    script = textwrap.dedent(f"""
        import sys
        from ocp.terms import TERM_TYPES, term_from_dict
        assert "FootConstraint" not in TERM_TYPES and "ocp.humanoid.tasks" not in sys.modules
        for data in ({data!r}, {old!r}):
            term = term_from_dict(data)
            print(type(term).__module__, term.joint, term.foot.a01)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[:2] == ["ocp.humanoid.tasks 1 0.1"] * 2


def test_an_application_term_is_imported_from_its_module(tmp_path, monkeypatch):
    module = "getup_test_unimported_terms"
    (tmp_path / f"{module}.py").write_text(textwrap.dedent("""
        from dataclasses import dataclass
        from typing import ClassVar

        from ocp.terms import Cost, register


        @register
        @dataclass(frozen=True)
        class JointTwo(Cost):
            weight: float
            name: str = "L_q2"
            PARAMETERS: ClassVar[tuple[str, ...]] = ("weight",)

            def integrand(self, at, p):
                return p["weight"] * at.q[1] ** 2
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(terms_module, "TERM_TYPES", dict(TERM_TYPES))  # the registration is undone after
    assert module not in sys.modules and "JointTwo" not in terms_module.TERM_TYPES
    try:
        term = term_from_dict({"type": "JointTwo", "module": module, "weight": 2.0, "name": "L_q2"})
        assert type(term).__module__ == module and term.weight == 2.0
        assert term_from_dict(term.to_dict()) == term
    finally:
        sys.modules.pop(module, None)


def test_an_unknown_term_is_named():
    known = "Torque, Velocity, Acceleration, PointHeight, FootConstraint"  # (ocp.humanoid is imported above)
    with pytest.raises(ValueError, match=f"unknown term type 'Nope'; known: {known}$"):
        term_from_dict({"type": "Nope", "weight": 1.0})
    with pytest.raises(ValueError, match="lives in module 'no_such_module', which cannot be imported"):
        term_from_dict({"type": "Nope", "module": "no_such_module"})
    with pytest.raises(ValueError, match="unknown term type 'Nope'"):  # the module imports, without it
        term_from_dict({"type": "Nope", "module": "json"})
    with pytest.raises(ValueError, match=r"term Velocity has no field\(s\) \['colour'\]"):
        term_from_dict({"type": "Velocity", "weight": 1.0, "colour": "red"})
