"""Postures of Figure 4.1 as we read them, and the nearest-feasible search of Section 4.1.1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import postures


@pytest.mark.parametrize("name", postures.POSTURES)
def test_nominal_posture_touches_the_ground_where_it_should(models, name):
    model = models["closed_form"]
    q = postures.nominal(name)
    assert np.all(q >= model.q_lower) and np.all(q <= model.q_upper)
    heights = dict(zip(model.point_names, np.array(model.points(q))[1]))
    for point in postures.CONTACTS[name]:
        assert abs(heights[point]) < 1e-12, f"{name}: {point} at {heights[point]} m"
    assert min(heights.values()) > -1e-12  # nothing below the ground


def test_standing_is_upright_with_hands_at_079_m(models):
    model = models["closed_form"]
    p = np.array(model.points(postures.nominal("standing")))
    np.testing.assert_allclose(p[0], 0.0, atol=1e-12)
    assert p[1, 5] == pytest.approx(0.79)


@pytest.mark.parametrize("name, sign", [("supine", +1), ("prone", -1), ("standing", 0)])
def test_nearest_feasible_turns_about_the_ankle(model, name, sign):
    contacts = postures.CONTACTS[name]
    q0 = postures.nominal(name)
    q, shift = postures.nearest_feasible(model, q0, contacts)
    np.testing.assert_array_equal(q[1:], q0[1:])
    assert q[0] - q0[0] == pytest.approx(shift, abs=1e-15)
    assert np.sign(shift) == sign  # the thesis's signs: supine +0.42 deg, prone -0.69 deg
    assert abs(shift) < math.radians(1.0)
    assert postures.foot_load(model, q, contacts).feasible
    if sign:
        # It is the nearest: a slightly smaller turn is not feasible.
        smaller = q0.copy()
        smaller[0] += shift * (1 - 1e-6)
        assert not postures.foot_load(model, smaller, contacts).feasible


def test_nominal_lying_postures_are_not_feasible(models):
    model = models["closed_form"]
    for name in ("supine", "prone"):
        assert not postures.foot_load(model, postures.nominal(name), postures.CONTACTS[name]).feasible


def test_unknown_posture_and_bad_shape(models):
    with pytest.raises(ValueError, match="unknown posture 'sitting'"):
        postures.nominal("sitting")
    with pytest.raises(ValueError, match=r"q must have shape \(5,\), got \(4,\)"):
        postures.nearest_feasible(models["closed_form"], np.zeros(4))


def test_no_feasible_posture_is_reported(models):
    model = models["closed_form"]
    with pytest.raises(ValueError, match="no posture within 0.1 deg"):
        postures.nearest_feasible(model, postures.nominal("supine"), ("hip", "hand"), max_shift=math.radians(0.1))
