"""One contract every registered transcription and contact formulation meets.

Each pair: its assembled derivatives equal casadi's automatic ones, it swings up the double
pendulum (with Ipopt, and with FATROP to Ipopt's optimum where the scheme has a stage-wise form)
and solves a humanoid task at small N, ``sample(t)`` returns the nodes at the nodes, and
its Result survives a save and load.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from ocp.contacts import FORMULATIONS
from ocp.humanoid import humanoid_task
from ocp.inputs import Values
from ocp.problem import Problem
from ocp.result import Result
from ocp.transcriptions import TRANSCRIPTIONS, MultipleShooting
from robot.contact import ContactModel

#: Every registered scheme by name, and multiple shooting with its other integrator.
SCHEMES = {**{name: name for name in TRANSCRIPTIONS},
           "multiple_shooting[rk4]": MultipleShooting(integrator="rk4")}
PAIRS = [(t, c) for t in SCHEMES for c in FORMULATIONS]

# Multiple shooting's explicit RK4 is stable only for steps under 2.785 / |lambda|: 0.8 ms on the
# humanoid's stiff friction law, hundreds of sub-steps on the coarse grids of these tests. The
# derivative check needs no stability (two sub-steps do); the humanoid solve takes a ten times
# softer friction law (xdot_ref = 0.5 m/s), whose eigenvalues allow 8 ms steps, and 40 intervals
# (over 20 its 250 ms intervals took 1161 iterations, over 40 under 200). The implicit Radau IIA
# needs no softer law; four steps check the derivatives' chain through them, and the humanoid task
# is solved as `getup solve` does, one step per interval of 50 ms (N = 100). Coarser grids are
# worse: one step of 250 ms (N = 20) fails, Newton's method finding no stages at the first dynamic
# iterate, and five steps of 50 ms took over 15 minutes to compile and solve. Newton's method on
# Radau steps of a second from random points does not always converge either: the implicit
# scheme's derivatives are checked on intervals of 50 ms.
DERIVATIVE_TASKS = {"multiple_shooting": {"N": 4, "T": 0.2}}  # with 4 steps of 12.5 ms
DERIVATIVE_SCHEMES = {"multiple_shooting": MultipleShooting(substeps=4),
                      "multiple_shooting[rk4]": MultipleShooting(substeps=2, integrator="rk4")}
HUMANOID_SCHEMES = {"multiple_shooting": (MultipleShooting(), None, 100),
                    "multiple_shooting[rk4]": (MultipleShooting(max_step=8e-3, integrator="rk4"),
                                               ContactModel(xdot_ref=0.5), 40)}


@pytest.fixture(scope="module")
def humanoid_results(models):
    task = humanoid_task("standing_to_supine")
    results = {}
    for pair in PAIRS:
        scheme, contact, N = HUMANOID_SCHEMES.get(pair[0], (SCHEMES[pair[0]], None, 20))
        results[pair] = Problem(task.with_options(N=N), model=models["pinocchio"], transcription=scheme,
                                contacts=pair[1]).solve(Values(contact=contact))
    return results


@pytest.mark.parametrize("transcription, contacts", PAIRS)
@pytest.mark.parametrize("inactive", ["minimal", "guard"])
def test_assembled_derivatives_match_casadi_automatic_ones(models, rng, transcription, contacts, inactive):
    """Gradient, constraint Jacobian and Lagrangian Hessian gathered from the pieces equal
    casadi's own derivatives of the whole NLP, at a random point and random parameters."""
    task = humanoid_task("supine_to_standing").with_options(**DERIVATIVE_TASKS.get(transcription, {"N": 4}))
    problem = Problem(task, model=models["closed_form"], transcription=DERIVATIVE_SCHEMES.get(transcription, SCHEMES[transcription]),
                      contacts=contacts, inactive=inactive, compiled=False)
    nlp = problem.nlp(pseudo_static=False)
    block = nlp.block
    x, p, f, g = (block.problem[k] for k in ("x", "p", "f", "g"))
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    reference = ca.Function("ref", [x, p, lam_f, lam_g], [
        ca.gradient(f, x), ca.jacobian(g, x), ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
    values = nlp.form.parameter_values(task, problem.scheme.parameter_values(task))
    p0 = nlp.form.spec.pack(values) * rng.uniform(0.5, 1.5, nlp.form.spec.size)  # every parameter matters
    x0 = problem.initial_point()
    x0 = x0 + 0.05 * rng.standard_normal(x0.size)
    lf, lg = 0.7, rng.standard_normal(g.numel())
    grad_ref, jac_ref, hess_ref = (np.array(ca.densify(m)) for m in reference(x0, p0, lf, lg))
    _, grad = block.options["grad_f"](x0, p0)
    _, jac = block.options["jac_g"](x0, p0)
    hess = block.options["hess_lag"](x0, p0, lf, lg)
    np.testing.assert_allclose(np.array(grad).ravel(), grad_ref.ravel(), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.array(ca.densify(jac)), jac_ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.array(ca.densify(hess)), hess_ref, rtol=1e-8, atol=1e-8)


@pytest.mark.solve
@pytest.mark.parametrize("transcription, contacts", PAIRS)
def test_double_pendulum_swings_up(pendulum, transcription, contacts):
    model, task = pendulum
    result = Problem(task, model=model, transcription=SCHEMES[transcription], contacts=contacts).solve(pseudo_static=False)
    assert result.success, result.summary()
    tip = result.points[:, 1, 1]
    assert tip[0] == pytest.approx(-0.3) and tip[-1] == pytest.approx(0.3)


#: Schemes whose NLP has no stage-wise form for FATROP (a node reads its interval's torque).
NOT_STAGEWISE = {"hermite_simpson"}


@pytest.mark.solve
@pytest.mark.parametrize("transcription, contacts", PAIRS)
def test_fatrop_swings_up_the_double_pendulum_to_ipopts_optimum(pendulum, transcription, contacts):
    from ocp.fatrop import NoStagewiseForm

    model, task = pendulum
    problems = {solver: Problem(task, model=model, transcription=SCHEMES[transcription], contacts=contacts,
                                solver=solver) for solver in ("ipopt", "fatrop")}
    if transcription in NOT_STAGEWISE:
        with pytest.raises(NoStagewiseForm, match=f"the {transcription} transcription has no stage-wise form"):
            problems["fatrop"].solve(pseudo_static=False)
        return
    ipopt, fatrop = (problems[s].solve(pseudo_static=False) for s in ("ipopt", "fatrop"))
    assert fatrop.success, fatrop.summary()
    assert sum(fatrop.costs.values()) == pytest.approx(sum(ipopt.costs.values()), rel=1e-8)
    np.testing.assert_allclose(fatrop.q, ipopt.q, atol=1e-5)


@pytest.mark.solve
@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: "-".join(p))
def test_humanoid_task_converges(humanoid_results, pair):
    result = humanoid_results[pair]
    assert result.success, result.summary()
    np.testing.assert_allclose(result.q[[0, -1]], np.array([result.definition.start, result.definition.goal]),
                               atol=1e-7)
    assert result.forces[:, result.point_names.index("hand"), 1].max() > 50.0


@pytest.mark.solve
@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: "-".join(p))
def test_sample_gives_the_nodes_at_the_nodes(humanoid_results, pair):
    result = humanoid_results[pair]
    at_nodes = result.sample(result.t, names=("q", "v", "points"))
    for name in ("q", "v", "points"):
        np.testing.assert_allclose(at_nodes[name], getattr(result, name), atol=1e-12)
    # Inputs are held over their interval: inside interval i the sample is u_i.
    inside = result.times("u")
    np.testing.assert_array_equal(result.sample(inside, names=("u",))["u"], result.u)
    with pytest.raises(ValueError, match="sample times must lie in"):
        result.sample([result.t[-1] + 1.0])


@pytest.mark.solve
@pytest.mark.parametrize("pair", PAIRS, ids=lambda p: "-".join(p))
def test_save_and_load_round_trip(humanoid_results, pair, tmp_path):
    result = humanoid_results[pair]
    result.save(tmp_path)
    loaded = Result.load(tmp_path)
    for name in Result.ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(result, name))
    assert loaded.definition == result.definition
    assert loaded.options == result.options and loaded.costs == result.costs and loaded.phases == result.phases
    assert loaded.grids == result.grids and loaded.model == result.model and loaded.success == result.success
