"""Tests for radio.noise: unit conversion, summation in mW and the noise-state bins."""

import math

import numpy as np
import pytest

from radio import NOISE_STATE_EDGES_DBM, dbm_to_mw, mw_to_dbm, noise_dbm, noise_state


def test_conversions_round_trip():
    """0 dBm is 1 mW, −30 dBm is 1 µW, −inf dBm is 0 mW, and the two conversions invert."""
    assert dbm_to_mw(0.0) == 1.0
    assert dbm_to_mw(-30.0) == pytest.approx(1e-3, rel=1e-12)
    assert dbm_to_mw(-np.inf) == 0.0
    assert mw_to_dbm(0.0) == -np.inf
    x = np.array([-120.0, -65.5, 0.0, 12.0])
    np.testing.assert_allclose(mw_to_dbm(dbm_to_mw(x)), x, atol=1e-12)
    with pytest.raises(ValueError, match="mw.*>= 0"):
        mw_to_dbm(-1.0)


def test_noise_sums_in_milliwatts():
    """Floor, jammers and transmissions add in mW: two equal −100 dBm terms give −96.99 dBm."""
    assert noise_dbm(-100.0, 1e-10) == pytest.approx(10 * math.log10(2e-10), abs=1e-12)
    got = noise_dbm(-100.0, np.array([0.0, 1e-9]), 1e-10)
    np.testing.assert_allclose(got, 10 * np.log10([2e-10, 1.2e-9]), atol=1e-12)


@pytest.mark.parametrize("state, edge", list(enumerate(NOISE_STATE_EDGES_DBM, start=1)))
def test_each_edge_belongs_to_the_state_above(state, edge):
    """An edge value is in the upper state; the float just below it is in the lower state."""
    assert noise_state(edge) == state
    assert noise_state(np.nextafter(edge, -np.inf)) == state - 1
    assert noise_state(np.nextafter(edge, np.inf)) == state


def test_top_edge_zero_dbm_is_state_5():
    """Exactly 0 dBm is state 5 and anything above 0 dBm is state 6 (the spec's "> 0")."""
    assert noise_state(0.0) == 5
    assert noise_state(np.nextafter(0.0, 1.0)) == 6
    assert noise_state(30.0) == 6


def test_noise_state_is_vectorised():
    """Arrays map element-wise, including −inf (state 0), interior values and the edges."""
    x = np.array([-np.inf, -100.0, -90.0, -80.0, -60.0, -30.0, -10.0, 5.0, -95.0, -23.75])
    np.testing.assert_array_equal(noise_state(x), [0, 0, 1, 2, 3, 4, 5, 6, 1, 5])
    with pytest.raises(ValueError, match="NaN"):
        noise_state([np.nan])
