"""Postures of Figure 4.1 as we read them, four of ours, and the nearest-feasible search (Section 4.1.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot import postures
from robot.foot import Foot

OURS = ("kneeling", "all_fours", "sitting", "squat")


@pytest.mark.parametrize("name", postures.POSTURES)
def test_nominal_posture_touches_the_ground_where_it_should(models, name):
    model = models["closed_form"]
    q = postures.nominal(name)
    assert np.all(q >= model.q_lower) and np.all(q <= model.q_upper)
    heights = dict(zip(model.point_names, np.array(model.points(q))[1]))
    for point, height in heights.items():
        if point in postures.CONTACTS[name]:
            assert abs(height) < 1e-12, f"{name}: {point} at {height} m"
        elif point != "ankle":  # the fixed base, on the ground in every posture
            assert height > 0.1, f"{name}: {point} at {height} m"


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


@pytest.mark.parametrize("name", OURS)
def test_our_postures_have_a_feasible_neighbour_above_the_ground(model, name):
    contacts = postures.CONTACTS[name]
    q, shift = postures.nearest_feasible(model, postures.nominal(name), contacts)
    assert abs(shift) < math.radians(2.0)
    assert postures.foot_load(model, q, contacts).feasible
    heights = dict(zip(model.point_names, np.array(model.points(q))[1]))
    for point, height in heights.items():
        if point in contacts:
            # No deeper than the smooth contact sinks under the whole weight (697 N at 9.8 mm).
            assert -0.01 < height < 0.005, f"{name}: {point} at {height} m"
        elif point != "ankle":
            assert height > 0.1, f"{name}: {point} at {height} m"


def _feasible_points(models, name: str) -> dict[str, np.ndarray]:
    """Each point's (x, y), m, in the nearest feasible posture to ``name``'s nominal."""
    model = models["closed_form"]
    q, _ = postures.nearest_feasible(model, postures.nominal(name), postures.CONTACTS[name])
    return dict(zip(model.point_names, np.array(model.points(q)).T))


def _from_vertical(lower: np.ndarray, upper: np.ndarray) -> float:
    """Angle of the segment from ``lower`` up to ``upper`` from the upward vertical, degrees."""
    dx, dy = upper - lower
    return math.degrees(math.atan2(abs(dx), dy))


def test_kneeling_is_upright_on_the_knee_ahead_of_the_feet(models):
    p = _feasible_points(models, "kneeling")
    assert p["knee"][0] == pytest.approx(-0.473, abs=1e-3)  # the shank flat ahead of the ankle
    assert _from_vertical(p["knee"], p["hip"]) < 2.0
    assert _from_vertical(p["hip"], p["shoulder"]) < 2.0


def test_all_fours_has_knees_and_hands_down_under_hips_and_shoulders(models):
    p = _feasible_points(models, "all_fours")
    for point in ("knee", "hand"):
        assert abs(p[point][1]) < 0.005
    assert p["hand"][0] < p["knee"][0] - 0.4
    assert _from_vertical(p["knee"], p["hip"]) < 1.0
    assert _from_vertical(p["hand"], p["shoulder"]) < 1.0


def test_sitting_is_upright_on_the_hips_behind_the_feet(models):
    p = _feasible_points(models, "sitting")
    assert abs(p["hip"][1]) < 0.01 and p["hip"][0] > 0.3
    assert p["knee"][1] > 0.4
    assert _from_vertical(p["hip"], p["shoulder"]) < 2.0


def test_squat_keeps_the_hips_low_and_the_centre_of_mass_over_the_sole(models):
    model = models["closed_form"]
    q = postures.nominal("squat")
    assert postures.nearest_feasible(model, q, ())[1] == 0.0  # it holds as it is, on the feet alone
    hip = np.array(model.points(q))[:, model.point_index("hip")]
    assert hip[1] < 0.5 * (model.params.a[0] + model.params.a[1])  # below half its standing height
    assert -Foot().a01 < float(model.com(q)[0]) < Foot().a02


def test_nominal_lying_postures_are_not_feasible(models):
    model = models["closed_form"]
    for name in ("supine", "prone"):
        assert not postures.foot_load(model, postures.nominal(name), postures.CONTACTS[name]).feasible


def test_unknown_posture_and_bad_shape(models):
    with pytest.raises(ValueError, match="unknown posture 'handstand'"):
        postures.nominal("handstand")
    with pytest.raises(ValueError, match=r"q must have shape \(5,\), got \(4,\)"):
        postures.nearest_feasible(models["closed_form"], np.zeros(4))


def test_no_feasible_posture_is_reported(models):
    model = models["closed_form"]
    with pytest.raises(ValueError, match="no posture within 0.1 deg"):
        postures.nearest_feasible(model, postures.nominal("supine"), ("hip", "hand"), max_shift=math.radians(0.1))


def test_a_searched_posture_is_read_back_from_disk_and_keyed_by_what_it_reads(models, tmp_path, monkeypatch):
    monkeypatch.setenv("GETUP_CACHE", str(tmp_path))
    model, q0, contacts = models["closed_form"], postures.nominal("supine"), postures.CONTACTS["supine"]
    q, shift = postures.nearest_feasible(model, q0, contacts)
    kept = list((tmp_path / "postures").iterdir())
    assert len(kept) == 1 and shift != 0.0
    assert postures.nearest_feasible(model, q0, contacts)[1] == shift  # read back, the same
    # Another foot is another search, not the kept one: a shorter sole ahead of the ankle turns further.
    other = postures.nearest_feasible(model, q0, contacts, foot=Foot(a01=0.15))[1]
    assert len(list((tmp_path / "postures").iterdir())) == 2 and other != shift
    kept[0].write_bytes(b"cut")  # an unreadable file is searched again, and said so
    with pytest.warns(UserWarning, match="cannot be read back"):
        assert postures.nearest_feasible(model, q0, contacts)[1] == shift


def test_a_static_load_that_calls_other_functions_is_searched_and_not_kept(models, tmp_path, monkeypatch):
    """Two Callbacks serialize alike whatever they compute: their search cannot be keyed."""
    import casadi as ca

    model, q0, contacts = models["closed_form"], postures.nominal("supine"), postures.CONTACTS["supine"]
    monkeypatch.setenv("GETUP_CACHE", str(tmp_path / "plain"))
    expected = postures.nearest_feasible(model, q0, contacts)[1]
    plain = postures._static_load_function(model, contacts, postures.ContactModel())

    class Load(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("load", {})

        def get_sparsity_in(self, i):
            return ca.Sparsity.dense(model.nq, 1)

        def get_sparsity_out(self, i):
            return ca.Sparsity.dense(3, 1)

        def eval(self, args):
            return [plain(args[0])]

    load = Load()
    q = ca.MX.sym("q", model.nq)
    wrapped = ca.Function("static_foot_load", [q], [load(q)])
    monkeypatch.setattr(postures, "_static_load_function", lambda *args: wrapped)
    monkeypatch.setenv("GETUP_CACHE", str(tmp_path / "wrapped"))
    assert postures.nearest_feasible(model, q0, contacts)[1] == expected  # searched through the Callback
    assert not (tmp_path / "wrapped" / "postures").exists()
