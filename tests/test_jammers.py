"""Tests for radio.jammers: power at points, the strongest jammer and jamming zones."""

import math

import numpy as np
import pytest
from shapely.geometry import Point

from radio import Jammers, LogDistance, Walls

PL = LogDistance()  # defaults: n 2.5, d0 1 m, PL(d0) 40.05 dB


def _closed_form_dbm(p_dbm, d, walls_db=0.0):
    return p_dbm - (40.05 + 25.0 * math.log10(max(d, 1.0))) - walls_db


def test_power_follows_path_loss_and_walls():
    """Power = P − PL(d) − walls crossed, per point and jammer; inactive jammers give −inf."""
    walls = Walls([[[5, -10], [5, 10]]], [7.0])
    jam = Jammers([[0, 0], [20, 0]], [5.0, 10.0], PL, walls)
    pts = np.array([[3.0, 4.0], [10.0, 0.0]])
    got = jam.power_dbm_at(pts, [True, True])
    expected = [[_closed_form_dbm(5, 5.0), _closed_form_dbm(10, math.hypot(17, 4), 7.0)],
                [_closed_form_dbm(5, 10.0, 7.0), _closed_form_dbm(10, 10.0)]]
    np.testing.assert_allclose(got, expected, atol=1e-9)
    off = jam.power_dbm_at(pts, [False, True])
    assert np.all(off[:, 0] == -np.inf)
    np.testing.assert_allclose(off[:, 1], got[:, 1], atol=0)


def test_total_and_strongest():
    """total_mw_at sums the active jammers in mW; strongest picks the larger, −1 when none."""
    jam = Jammers([[0, 0], [20, 0]], [5.0, 10.0], PL, None)
    pts = np.array([[1.0, 0.0], [19.0, 0.0], [10.0, 0.0]])
    pw = jam.power_dbm_at(pts, [True, True])
    np.testing.assert_allclose(jam.total_mw_at(pts, [True, True]),
                               (10 ** (pw / 10)).sum(axis=1), rtol=1e-12)
    idx, best = jam.strongest(pts, [True, True])
    assert idx.tolist() == [0, 1, 1]
    np.testing.assert_array_equal(best, pw.max(axis=1))
    idx, best = jam.strongest(pts, [False, False])
    assert idx.tolist() == [-1, -1, -1] and np.all(best == -np.inf)
    assert jam.total_mw_at(pts, [False, False]).tolist() == [0.0, 0.0, 0.0]


def test_no_jammers():
    """j = 0 gives (n, 0) powers, zero total and index −1."""
    jam = Jammers(np.zeros((0, 2)), [], PL, None)
    assert jam.power_dbm_at([[0, 0]], []).shape == (1, 0)
    assert jam.total_mw_at([[0, 0]], []).tolist() == [0.0]
    assert jam.strongest([[0, 0]], [])[0].tolist() == [-1]


def test_zone_radius_matches_closed_form():
    """With no walls a 5 dBm jammer's −75 dBm zone is a disc of radius 10^((80−40.05)/25) ≈ 40 m."""
    jam = Jammers([[50, 50]], [5.0], PL, None)
    zone = jam.zone(0, -75.0)
    r = 10 ** ((5 + 75 - 40.05) / 25)
    assert 39 < r < 40.5
    radii = np.hypot(*(np.asarray(zone.exterior.coords) - 50).T)
    np.testing.assert_allclose(radii, r, rtol=1e-12)
    assert zone.area == pytest.approx(math.pi * r * r, rel=1e-4)
    assert zone.contains(Point(50 + 0.999 * r, 50)) and not zone.contains(Point(50 + 1.001 * r, 50))


def test_thick_wall_cuts_the_zone():
    """A 100 dB wall 10 m from the jammer ends the zone at the wall: area = disc − cap."""
    wall = Walls([[[10, -100], [10, 100]]], [100.0])
    zone = Jammers([[0, 0]], [5.0], PL, wall).zone(0, -75.0)
    r = 10 ** ((80 - 40.05) / 25)
    cap = r * r * math.acos(10 / r) - 10 * math.sqrt(r * r - 100)
    assert zone.bounds[2] == pytest.approx(10.0, abs=1e-9)
    assert zone.area == pytest.approx(math.pi * r * r - cap, rel=1e-3)
    assert zone.contains(Point(9.9, 0)) and not zone.contains(Point(10.1, 0))
    assert zone.contains(Point(-0.99 * r, 0))


def test_thin_wall_shrinks_the_zone_behind_it():
    """Behind a 5 dB wall the zone's reach is the distance for an 75 dB budget instead of 80 dB."""
    wall = Walls([[[10, -5], [10, 5]]], [5.0])
    zone = Jammers([[0, 0]], [5.0], PL, wall).zone(0, -75.0)
    r_behind = 10 ** ((75 - 40.05) / 25)
    r_open = 10 ** ((80 - 40.05) / 25)
    assert zone.contains(Point(0.99 * r_behind, 0)) and not zone.contains(Point(1.01 * r_behind, 0))
    c = 0.99 * r_open / math.sqrt(2)  # at 45° the line passes above the wall's end (10, 5)
    assert zone.contains(Point(c, c))
    assert zone.is_valid


def test_zone_is_clipped_to_bounds_and_can_be_empty():
    """bounds clip the zone; a budget below PL(d0) gives an empty zone."""
    jam = Jammers([[0, 0]], [5.0], PL, None)
    zone = jam.zone(0, -75.0, bounds=(0, 0, 100, 100))
    assert zone.bounds[0] >= 0 and zone.bounds[1] >= 0
    r = 10 ** ((80 - 40.05) / 25)
    assert zone.area == pytest.approx(math.pi * r * r / 4, rel=1e-4)
    assert jam.zone(0, -30.0).is_empty  # 5 − (−30) = 35 dB < 40.05 dB


def test_bad_jammer_arguments():
    """Mismatched powers, wrong flag count and a bad index are ValueErrors."""
    with pytest.raises(ValueError, match="one per jammer"):
        Jammers([[0, 0]], [1.0, 2.0], PL, None)
    jam = Jammers([[0, 0]], [1.0], PL, None)
    with pytest.raises(ValueError, match="active: 2 flags"):
        jam.power_dbm_at([[0, 0]], [True, False])
    with pytest.raises(ValueError, match="i: 3"):
        jam.zone(3, -75.0)
