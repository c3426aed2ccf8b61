"""Tests for radio.propagation: log-distance path loss and shadowing."""

import math

import numpy as np
import pytest
from scipy import stats

from radio import LogDistance, Shadowing


@pytest.mark.parametrize("exponent, d0, pl0", [(2.0, 1.0, 40.05), (2.5, 1.0, 40.05),
                                               (3.3, 2.0, 37.0), (4.0, 0.5, 30.0)])
def test_loss_matches_closed_form(exponent, d0, pl0):
    """loss_db equals PL(d0) + 10 n log10(d/d0) to 1e-9 dB at distances beyond d0."""
    pl = LogDistance(exponent, d0, pl0)
    d = np.array([d0, 1.7 * d0, 3.0, 10.0, 42.5, 300.0, 1999.0])
    d = d[d >= d0]
    expected = [pl0 + 10 * exponent * math.log10(x / d0) for x in d]
    np.testing.assert_allclose(pl.loss_db(d), expected, rtol=0, atol=1e-9)
    assert pl.loss_db(10.0) == pytest.approx(pl0 + 10 * exponent * math.log10(10.0 / d0), abs=1e-9)


def test_loss_is_clamped_below_reference_distance():
    """Distances below d0 (including 0) lose exactly PL(d0)."""
    pl = LogDistance(2.5, 2.0, 41.0)
    np.testing.assert_array_equal(pl.loss_db([0.0, 0.3, 1.999, 2.0]), [41.0] * 4)


def test_rx_power_is_tx_minus_loss():
    """rx_power_dbm = tx − PL(d), broadcasting tx powers against distances."""
    pl = LogDistance()
    d = np.array([1.0, 5.0, 30.0])
    expected = 12.0 - (40.05 + 25.0 * np.log10(d))
    np.testing.assert_allclose(pl.rx_power_dbm(12.0, d), expected, atol=1e-9)
    assert pl.rx_power_dbm(0.0, 10.0) == pytest.approx(-65.05, abs=1e-9)


def test_distance_for_loss_inverts_loss():
    """distance_for_loss(L) is the distance whose loss is L; below PL(d0) it is 0."""
    pl = LogDistance(2.5, 1.0, 40.05)
    losses = np.array([40.05, 50.0, 77.0, 80.0, 122.0])
    d = pl.distance_for_loss(losses)
    np.testing.assert_allclose(pl.loss_db(d), losses, atol=1e-9)
    assert pl.distance_for_loss(77.0) == pytest.approx(10 ** (36.95 / 25), rel=1e-12)
    assert pl.distance_for_loss(39.0) == 0.0


def test_bad_arguments_name_value_and_rule():
    """Non-positive exponent or reference distance and negative distances are ValueErrors."""
    with pytest.raises(ValueError, match="exponent: 0.*> 0"):
        LogDistance(exponent=0)
    with pytest.raises(ValueError, match="reference_distance_m: -1.*> 0"):
        LogDistance(reference_distance_m=-1)
    with pytest.raises(ValueError, match="distance_m.*>= 0"):
        LogDistance().loss_db([1.0, -2.0])
    with pytest.raises(ValueError, match="mode: 'sometimes'"):
        Shadowing(3.0, "sometimes")
    with pytest.raises(ValueError, match="sigma_db: -1.*>= 0"):
        Shadowing(-1.0)


def _assert_gaussian(x, sigma):
    """Sample mean inside its 99% interval and (N−1)s²/σ² inside the chi-square 99% bounds."""
    n = x.size
    assert n >= 10_000
    z = stats.norm.ppf(0.995)
    assert abs(x.mean()) <= z * sigma / math.sqrt(n)
    q = (n - 1) * x.var(ddof=1) / sigma ** 2
    assert stats.chi2.ppf(0.005, n - 1) <= q <= stats.chi2.ppf(0.995, n - 1)


def test_per_transmission_draws_are_gaussian():
    """≥10,000 per_transmission draws have the N(0, σ²) mean and variance (99% bounds)."""
    sh = Shadowing(3.0, "per_transmission")
    m, n = 100, 201
    x = sh.sample(np.random.default_rng(11), np.arange(m), n)
    assert x.shape == (m, n)
    assert np.all(x[np.arange(m), np.arange(m)] == 0.0)
    off = x[~np.eye(m, n, dtype=bool)]
    _assert_gaussian(off, 3.0)


def test_per_link_draws_are_gaussian():
    """≥10,000 per_link pair draws (one per unordered pair) have the N(0, σ²) moments."""
    sh = Shadowing(4.0, "per_link")
    n = 160
    x = sh.sample(np.random.default_rng(5), np.arange(n), n)
    _assert_gaussian(x[np.triu_indices(n, 1)], 4.0)


def test_per_link_is_symmetric_and_kept_until_reset():
    """per_link returns the same value for a pair in both orders and across calls; reset redraws."""
    sh = Shadowing(3.0, "per_link")
    rng = np.random.default_rng(2)
    a = sh.sample(rng, [3], 10)[0]
    b = sh.sample(rng, [7, 3], 10)
    assert b[0, 3] == a[7]
    np.testing.assert_array_equal(b[1], a)
    assert sh.sample_row(rng, 7, 10)[3] == a[7]
    sh.reset()
    c = sh.sample(rng, [3], 10)[0]
    assert not np.any(c[np.arange(10) != 3] == a[np.arange(10) != 3])


def test_per_transmission_draws_are_fresh_and_seeded():
    """per_transmission draws differ call to call, and the same seed gives the same draws."""
    sh = Shadowing(3.0)
    rng = np.random.default_rng(9)
    first, second = sh.sample(rng, [0], 50), sh.sample(rng, [0], 50)
    assert not np.any(first[0, 1:] == second[0, 1:])
    again = sh.sample(np.random.default_rng(9), [0], 50)
    np.testing.assert_array_equal(first, again)


def test_zero_sigma_draws_nothing():
    """σ = 0 gives zeros and leaves the generator untouched."""
    rng = np.random.default_rng(1)
    state = rng.bit_generator.state
    assert not Shadowing(0.0).sample(rng, [0, 1], 4).any()
    assert rng.bit_generator.state == state
