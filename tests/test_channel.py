"""Tests for radio.channel: beacon links, carrier sense and SNIR reception."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radio import BROADCAST, Channel, Jammers, LogDistance, Shadowing, Walls

FLOOR_MW = 1e-10  # −100 dBm


def _rx(d, tx=12.0, pl0=40.05, n=2.5):
    """Closed-form mean received power in dBm at distance d (d >= 1 m)."""
    return tx - (pl0 + 10 * n * math.log10(d))


def _mw(dbm):
    return 10 ** (dbm / 10)


def _channel(positions, *, jammers=None, walls=None, sigma=0.0, **kw):
    ch = Channel(LogDistance(), walls, jammers, shadowing=Shadowing(sigma), **kw)
    ch.update(np.asarray(positions, dtype=float))
    return ch


def _line(*xs):
    return [[x, 0.0] for x in xs]


def test_two_senders_by_hand():
    """A (x 0) unicasts to x 10, B (x 40) broadcasts: SNIR of every pair from the formula; x 10
    takes A, x 45 takes B, x 25 (5.5 dB) takes nothing."""
    pos = _line(0, 10, 40, 25, 45)
    st = _channel(pos).begin_step(np.random.default_rng(0), [])
    st.start(0, 1)
    st.start(2, BROADCAST)
    rec = st.resolve()
    x = np.array(pos)[:, 0]
    p = np.zeros((2, 5))
    for k, s in enumerate([0, 2]):
        for j in range(5):
            p[k, j] = 0.0 if j == s else _mw(_rx(abs(x[j] - x[s])))
    with np.errstate(divide="ignore"):
        expected = 10 * np.log10(p / (FLOOR_MW + p[::-1]))  # −inf where k does not reach j
    np.testing.assert_allclose(rec.snir_db, expected, atol=1e-9)
    assert expected[0, 1] == pytest.approx(11.93, abs=0.01) and expected[1, 3] < 10 < expected[1, 4]
    assert rec.taken.tolist() == [-1, 0, -1, -1, 1]
    assert rec.success.tolist() == [True, True]
    assert rec.decoded_by(0).tolist() == [1] and rec.decoded_by(1).tolist() == [4]


def test_half_duplex():
    """A device that transmits this step receives nothing, even a strong packet for it."""
    st = _channel(_line(0, 5, 60)).begin_step(np.random.default_rng(0), [])
    st.start(0, 1)
    st.start(1, 2)
    rec = st.resolve()
    assert rec.snir_db[0, 1] > 10 and rec.rx_dbm[0, 1] > -65
    assert rec.taken[1] == -1 and rec.captured[1] == -1
    assert rec.success.tolist() == [False, False]  # x 60 is 55 m from x 5: below sensitivity


def test_sensitivity_edge():
    """rx exactly at sensitivity decodes; a sensitivity 1e-4 dB higher does not."""
    # PL(10 m) = 40 + 25·log10(10) = 65 dB exactly, so tx 0 dBm arrives at exactly −65 dBm.
    kw = dict(tx_power_dbm=0.0)
    for sens, ok in ((-65.0, True), (-64.9999, False)):
        ch = Channel(LogDistance(2.5, 1.0, 40.0), None, None, shadowing=Shadowing(0),
                     sensitivity_dbm=sens, **kw)
        ch.update(np.array(_line(0, 10)))
        st = ch.begin_step(np.random.default_rng(0), [])
        st.start(0, 1)
        rec = st.resolve()
        assert rec.rx_dbm[0, 1] == -65.0
        assert rec.success.tolist() == [ok]
        assert (ch.beacon_links([])[0].size == 2) is ok


def test_capture_takes_the_strongest_decodable():
    """With a −5 dB threshold two broadcasts are decodable at x 10; it captures the nearer one."""
    ch = _channel(_line(0, 10, 22), snir_threshold_db=-5.0)
    st = ch.begin_step(np.random.default_rng(0), [])
    st.start(2, BROADCAST)
    st.start(0, BROADCAST)
    rec = st.resolve()
    snir_a = 10 * math.log10(_mw(_rx(10)) / (FLOOR_MW + _mw(_rx(12))))
    snir_b = 10 * math.log10(_mw(_rx(12)) / (FLOOR_MW + _mw(_rx(10))))
    assert rec.snir_db[1, 1] == pytest.approx(snir_a, abs=1e-9)
    assert rec.snir_db[0, 1] == pytest.approx(snir_b, abs=1e-9)
    assert snir_a > snir_b >= -5.0
    assert rec.captured[1] == 1 and rec.taken[1] == 1
    assert rec.decoded_by(0).size == 0


def test_overheard_unicast_is_captured_not_taken():
    """A bystander that decodes a unicast for another device captures it but takes nothing."""
    st = _channel(_line(0, 5, -5)).begin_step(np.random.default_rng(0), [])
    st.start(0, 1)
    rec = st.resolve()
    assert rec.captured.tolist() == [-1, 0, 0]
    assert rec.taken.tolist() == [-1, 0, -1]
    assert rec.decoded_by(0).tolist() == [1]


def test_jammer_pushes_link_below_threshold():
    """A 5 dBm jammer 20 m from the receiver drops a 20 m link's SNIR from ~39 dB to ~7 dB."""
    jam = Jammers([[20.0, 20.0]], [5.0], LogDistance())
    ch = _channel(_line(0, 20), jammers=jam)
    expected = {False: _rx(20) + 100.0,
                True: 10 * math.log10(_mw(_rx(20)) / (FLOOR_MW + _mw(_rx(20, tx=5.0))))}
    assert expected[True] < 10 < expected[False]
    for on in (False, True):
        st = ch.begin_step(np.random.default_rng(0), [on])
        st.start(0, 1)
        rec = st.resolve()
        assert rec.snir_db[0, 1] == pytest.approx(expected[on], abs=1e-9)
        assert rec.success.tolist() == [not on]
        assert (ch.beacon_links([on])[0].size == 2) is (not on)
    assert ch.noise_dbm([True])[1] == pytest.approx(
        10 * math.log10(FLOOR_MW + _mw(_rx(20, tx=5.0))), abs=1e-9)


def test_carrier_sense_threshold_edges():
    """Sensed power is floor + started transmissions in mW; clear just above it, busy just below."""
    pos = _line(0, 15)
    sensed = 10 * math.log10(FLOOR_MW + _mw(_rx(15)))
    for cs, clear in ((sensed + 1e-6, True), (sensed - 1e-6, False)):
        st = _channel(pos, carrier_sense_dbm=cs).begin_step(np.random.default_rng(0), [])
        assert st.sensed_dbm(1) == pytest.approx(-100.0, abs=1e-12) and st.clear_to_send(1)
        st.start(0, BROADCAST)
        assert st.sensed_dbm(1) == pytest.approx(sensed, abs=1e-9)
        assert st.clear_to_send(1) is clear


def test_carrier_sense_uses_the_transmissions_shadowing():
    """With shadowing, the power sensed is the same draw that reception uses."""
    rng = np.random.default_rng(4)
    pos = rng.uniform(0, 30, (12, 2))
    st = _channel(pos, sigma=3.0).begin_step(np.random.default_rng(5), [])
    st.start(0, 3)
    st.start(7, BROADCAST)
    sensed = st.sensed_all_dbm()
    rec = st.resolve()
    expected = 10 * np.log10(FLOOR_MW + _mw(rec.rx_dbm).sum(axis=0))
    np.testing.assert_allclose(sensed, expected, atol=1e-9)
    assert st.sensed_dbm(5) == pytest.approx(expected[5], abs=1e-9)


def test_beacon_links_match_brute_force():
    """beacon_links lists exactly the directed pairs passing both rules, sorted by (src, dst)."""
    rng = np.random.default_rng(6)
    walls = Walls(rng.uniform(0, 80, (10, 2, 2)), rng.uniform(1, 20, 10))
    jam = Jammers([[40, 40]], [0.0], LogDistance(), walls)
    for dense in (1000, 0):
        ch = _channel(rng.uniform(0, 80, (70, 2)), jammers=jam, walls=walls, dense_max_n=dense)
        src, dst, rx = ch.beacon_links([True])
        m = ch.mean_rx_dbm
        noise = ch.noise_dbm([True])
        ok = (m >= -65) & (m - noise[None, :] >= 10)
        es, ed = np.nonzero(ok)
        np.testing.assert_array_equal(src, es)
        np.testing.assert_array_equal(dst, ed)
        np.testing.assert_array_equal(rx, m[es, ed])
        assert 0 < src.size < 70 * 69


def test_dense_and_sparse_forms_agree():
    """The dense (small n) and cKDTree forms give the same budget, beacons and reception."""
    rng = np.random.default_rng(10)
    walls = Walls(rng.uniform(0, 100, (20, 2, 2)), rng.uniform(1, 30, 20))
    jam = Jammers([[50, 50]], [5.0], LogDistance(), walls)
    pos = rng.uniform(0, 100, (80, 2))
    out = []
    for dense in (1000, 0):
        ch = _channel(pos, jammers=jam, walls=walls, sigma=3.0, dense_max_n=dense)
        st = ch.begin_step(np.random.default_rng(1), [True])
        for s, t in ((3, 9), (40, BROADCAST), (17, 2), (66, BROADCAST)):
            st.start(s, t)
        out.append((ch.mean_rx_dbm, ch.beacon_links([True]), st.resolve()))
    (m0, b0, r0), (m1, b1, r1) = out
    np.testing.assert_allclose(m0, m1, atol=1e-9)
    for x, y in zip(b0, b1):
        np.testing.assert_allclose(x, y, atol=1e-9)
    np.testing.assert_allclose(r0.snir_db, r1.snir_db, atol=1e-9)
    np.testing.assert_array_equal(r0.taken, r1.taken)
    assert (r0.taken >= 0).any()


@pytest.mark.parametrize("dense", [1000, 0])
def test_interference_cutoff(dense):
    """Receivers beyond the distance where tx falls below floor − margin get −inf, nearer finite."""
    ch = _channel(_line(0, 700, 800), cutoff_margin_db=0.0, dense_max_n=dense)
    r = 10 ** ((12 + 100 - 40.05) / 25)
    assert ch.interference_range_m == pytest.approx(r, rel=1e-12) and 700 < r < 800
    st = ch.begin_step(np.random.default_rng(0), [])
    st.start(0, BROADCAST)
    row = st.resolve().rx_dbm[0]
    assert row[1] == pytest.approx(_rx(700), abs=1e-9) and row[2] == -np.inf
    assert np.all(ch.mean_rx_dbm == -np.inf)  # all pairs beyond link range (≈ 30 m)


def test_per_link_shadowing_is_symmetric_across_steps():
    """With per_link shadowing, A→B in one step and B→A in the next see the same draw."""
    ch = Channel(LogDistance(), None, None, shadowing=Shadowing(4.0, "per_link"))
    ch.update(np.array(_line(0, 12, 30)))
    rng = np.random.default_rng(3)
    rows = []
    for s, t in ((0, 1), (1, 0)):
        st = ch.begin_step(rng, [])
        st.start(s, t)
        rows.append(st.resolve().rx_dbm[0])
    assert rows[0][1] == pytest.approx(rows[1][0], abs=1e-12)
    assert rows[0][1] != pytest.approx(_rx(12), abs=1e-6)


def test_step_misuse_is_an_error():
    """Sending twice, addressing oneself or a bad device, or a stale step raise."""
    ch = _channel(_line(0, 10, 20))
    st = ch.begin_step(np.random.default_rng(0), [])
    st.start(0, 1)
    with pytest.raises(ValueError, match="already transmits"):
        st.start(0, 2)
    with pytest.raises(ValueError, match="target: 1 must differ"):
        st.start(1, 1)
    with pytest.raises(ValueError, match=r"target: 7 must be a device index in \[0, 3\)"):
        st.start(2, 7)
    ch.update(np.array(_line(0, 10, 21)))
    with pytest.raises(RuntimeError, match="positions changed"):
        st.sensed_dbm(0)
    with pytest.raises(ValueError, match="active_jammers: 1 flags"):
        ch.begin_step(np.random.default_rng(0), [True])


def test_empty_step():
    """A step with no transmission resolves to nothing taken."""
    rec = _channel(_line(0, 10)).begin_step(np.random.default_rng(0), []).resolve()
    assert rec.snir_db.shape == (0, 2) and rec.taken.tolist() == [-1, -1]


@pytest.mark.parametrize("threshold", [10.0, -3.0])
def test_reception_follows_the_rules_on_random_layouts(threshold):
    """captured/taken/success equal a direct evaluation of DESIGN §4.5 on the step's rx powers."""
    rng = np.random.default_rng(int(threshold) + 20)
    walls = Walls(rng.uniform(0, 50, (8, 2, 2)), rng.uniform(1, 10, 8))
    for n in (25, 60):  # per-device bookkeeping in Python (small n) and in numpy
        ch = _channel(rng.uniform(0, 50, (n, 2)), walls=walls, sigma=3.0,
                      snir_threshold_db=threshold)
        st = ch.begin_step(rng, [])
        senders = rng.choice(n, 6, replace=False)
        targets = [BROADCAST if k % 3 == 0 else int((s + 1 + k) % n) for k, s in enumerate(senders)]
        for s, t in zip(senders, targets):
            st.start(int(s), t)
        rec = st.resolve()
        p = 10 ** (rec.rx_dbm / 10)
        for j in range(n):
            best = -1
            for k in range(6):
                other = FLOOR_MW + p[:, j].sum() - p[k, j]
                snir = 10 * math.log10(p[k, j] / other) if p[k, j] > 0 else -np.inf
                assert rec.snir_db[k, j] == pytest.approx(snir, abs=1e-9)
                ok = j not in senders and rec.rx_dbm[k, j] >= -65 and snir >= threshold
                if ok and (best < 0 or rec.rx_dbm[k, j] > rec.rx_dbm[best, j]):
                    best = k
            assert rec.captured[j] == best
            mine = best >= 0 and targets[best] in (BROADCAST, j)
            assert rec.taken[j] == (best if mine else -1)
        for k, t in enumerate(targets):
            took = np.flatnonzero(rec.taken == k)
            assert rec.success[k] == (took.size > 0 if t == BROADCAST else t in took)
            np.testing.assert_array_equal(rec.decoded_by(k), took)


@pytest.mark.parametrize("dense", [1000, 0])
def test_noise_is_floor_plus_jammers(dense):
    """noise_dbm equals the floor plus Jammers.total_mw_at, whether or not the jammers share the
    channel's walls (they are then computed separately)."""
    rng = np.random.default_rng(12)
    walls = Walls(rng.uniform(0, 60, (6, 2, 2)), [20.0] * 6)
    pos = rng.uniform(0, 60, (30, 2))
    for jam_walls in (walls, None):
        jam = Jammers([[30, 30], [5, 50]], [5.0, 0.0], LogDistance(), jam_walls)
        ch = _channel(pos, jammers=jam, walls=walls, dense_max_n=dense)
        for active in ([True, False], [True, True]):
            expected = 10 * np.log10(FLOOR_MW + jam.total_mw_at(pos, active))
            np.testing.assert_allclose(ch.noise_dbm(active), expected, atol=1e-9)
        pos2 = pos + rng.normal(0, 0.5, pos.shape) * (rng.random((30, 1)) < 0.5)
        ch.update(pos2)
        expected = 10 * np.log10(FLOOR_MW + jam.total_mw_at(pos2, [True, True]))
        np.testing.assert_allclose(ch.noise_dbm([True, True]), expected, atol=1e-9)


@pytest.mark.parametrize("dense", [1000, 0])
@pytest.mark.parametrize("with_walls", [False, True])
def test_jammer_dbm_equals_the_jammers_own(dense, with_walls):
    """jammer_dbm gives Jammers.power_dbm_at (all active) to the bit after updates that move
    some devices: kept with the dense budget without walls, computed otherwise."""
    rng = np.random.default_rng(3)
    walls = Walls(rng.uniform(0, 60, (6, 2, 2)), [20.0] * 6) if with_walls else None
    jam = Jammers([[30, 30], [5, 50]], [5.0, 0.0], LogDistance(), walls)
    pos = rng.uniform(0, 60, (12, 2))
    ch = _channel(pos, jammers=jam, walls=walls, dense_max_n=dense)
    for _ in range(5):
        assert np.array_equal(ch.jammer_dbm(8), jam.power_dbm_at(pos[:8], [True, True]))
        pos = pos + rng.normal(0, 2.0, pos.shape) * (rng.random((12, 1)) < 0.5)
        ch.update(pos)


@pytest.mark.parametrize("d0", [1.0, 2.5])
def test_budget_kernels_equal_the_array_formulation(d0):
    """The compiled link-budget pieces give, to the last bit, what LogDistance._rx and the
    row/column scatter on arrays give: random points (some closer than d0), random moved rows,
    walls' loss and folded jammer columns; the link-range cut of the mean budget."""
    from radio._kernels import budget_rows, point_ratios, row_distances, rx_from_log, within_reach

    pl = LogDistance(reference_distance_m=d0)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        n, j = int(rng.integers(2, 9)), int(rng.integers(0, 3))
        P = rng.uniform(0, 30, (n + j, 2))
        P[1] = P[0] + 0.3                                    # a pair closer than d0
        idx = np.sort(rng.choice(n, int(rng.integers(1, n + 1)), replace=False))
        d_ref = np.hypot(P[None, :, 0] - P[idx, None, 0], P[None, :, 1] - P[idx, None, 1])
        d, ratio = row_distances(P, idx, d0)
        assert np.array_equal(d, d_ref)
        loss = rng.uniform(0, 20, d.shape) if seed % 2 else np.zeros((0, 0))
        v_ref = pl._rx(12.0, d_ref) - (loss if loss.size else 0.0)
        delta = rng.uniform(-20, 0, j)
        budget, dist = rng.normal(size=(n, n)), rng.normal(size=(n, n))
        b_ref, dist_ref = budget.copy(), dist.copy()
        power = rng.uniform(-10, 10, j)
        jam, jam_dbm = np.full((n, j), np.nan), np.full((n, j), np.nan)
        budget_rows(budget, dist, np.log10(ratio), d, idx, 25.0, -pl._slope,
                    12.0 - pl.reference_loss_db, loss, delta, jam, 0.0 - pl.reference_loss_db,
                    power, jam_dbm if seed % 3 else np.zeros((0, j)))
        cut = np.where(d_ref[:, :n] <= 25.0, v_ref[:, :n], -np.inf)
        b_ref[idx], dist_ref[idx] = cut, d_ref[:, :n]
        b_ref[:, idx], dist_ref[:, idx] = cut.T, d_ref[:, :n].T
        np.fill_diagonal(b_ref, -np.inf)
        assert np.array_equal(budget, b_ref) and np.array_equal(dist, dist_ref)
        assert np.array_equal(within_reach(budget, dist, 20.0),
                              np.where(dist <= 20.0, budget, -np.inf))
        assert np.array_equal(jam[idx], (v_ref[:, n:] + delta) / 10.0)
        if seed % 3:
            assert np.array_equal(jam_dbm[idx], pl._rx(0.0, d_ref[:, n:]) + power)
        q = rng.uniform(0, 30, (j, 2))
        got = rx_from_log(np.log10(point_ratios(P[:n], q, d0)), -pl._slope,
                          0.0 - pl.reference_loss_db, power)
        d_pq = np.hypot(P[:n, 0:1] - q[:, 0], P[:n, 1:2] - q[:, 1])
        assert np.array_equal(got, pl._rx(0.0, d_pq) + power)



def test_only_the_sparse_form_imports_the_kd_tree() -> None:
    """scipy.spatial (about 10 MB of every run's peak memory, docs/performance.md) is imported
    only by the sparse form a large swarm uses: a designed run in a fresh interpreter ends
    without it, and a sparse channel imports it on the first transmission it resolves."""
    root = Path(__file__).resolve().parents[1]
    designed = (
        "import sys\n"
        "from desim.scenario.loading import load_scenario\n"
        "from desim.core.simulation import Simulation\n"
        "sc = load_scenario('scenarios/designed/env-1.2.yaml')\n"
        "Simulation(sc, 'mb1', 0, steps=30, early_stop=False).run()\n"
        "print('scipy.spatial' in sys.modules)\n"
    )
    sparse = (
        "import sys, numpy as np\n"
        "from radio import BROADCAST, Channel, LogDistance, Shadowing\n"
        "ch = Channel(LogDistance(), None, None, shadowing=Shadowing(0.0), dense_max_n=0,\n"
        "             cutoff_margin_db=0.0)\n"
        "ch.update(np.random.default_rng(0).uniform(0, 2000, (80, 2)))\n"
        "before = 'scipy.spatial' in sys.modules\n"
        "st = ch.begin_step(np.random.default_rng(1), [])\n"
        "st.start(0, BROADCAST)\n"
        "st.resolve()\n"
        "print(before, 'scipy.spatial' in sys.modules)\n"
    )
    outs = [subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                           text=True, check=True).stdout.split() for code in (designed, sparse)]
    assert outs[0] == ["False"]
    assert outs[1] == ["False", "True"]
