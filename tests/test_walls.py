"""Tests for radio.walls: link attenuation, agreement with shapely, distance and collision."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point

from radio import Channel, LogDistance, Shadowing, Walls


def _two_walls():
    return Walls([[[5, -10], [5, 10]], [[8, -10], [8, 10]]], [5.0, 100.0])


def test_link_through_two_walls_loses_their_sum():
    """A link through a 5 dB and a 100 dB wall loses 105 dB; through one only, that one."""
    w = _two_walls()
    loss = w.loss_db([[0, 0], [10, 0], [6, 3]])
    assert loss[0, 1] == loss[1, 0] == 105.0
    assert loss[0, 2] == 5.0 and loss[1, 2] == 100.0
    assert np.all(np.diag(loss) == 0.0)


def test_parallel_link_loses_nothing():
    """A link parallel to a wall (not touching it) and one collinear but disjoint lose 0 dB."""
    w = Walls([[[0, 0], [10, 0]]], [7.0])
    assert w.loss_pairs([[0, 1], [12, 0]], [[10, 1], [20, 0]]).tolist() == [0.0, 0.0]


def test_touching_an_end_point_counts_once():
    """Through a wall's end point, ending on a wall, or overlapping it: the wall counts once."""
    w = Walls([[[0, 0], [0, 5]], [[3, 3], [6, 3]]], [7.0, 2.0])
    a = [[-1, -1], [-2, 2], [1, 3], [-1, 8]]
    b = [[1, 1], [0, 2], [7, 3], [3, 3]]  # via (0,0); ends on wall 0; overlaps wall 1; ends (3,3)
    assert w.loss_pairs(a, b).tolist() == [7.0, 7.0, 2.0, 2.0]
    assert w.loss_pairs(b, a).tolist() == [7.0, 7.0, 2.0, 2.0]  # either direction
    assert w.crossed(a, b).sum(axis=1).tolist() == [1, 1, 1, 1]
    assert np.diag(w.loss_between(a, b)).tolist() == [7.0, 7.0, 2.0, 2.0]


def test_no_walls():
    """With k = 0 every loss is 0, distances are inf and every motion is clear."""
    w = Walls(np.zeros((0, 2, 2)), [])
    assert not w.loss_db(np.ones((3, 2))).any()
    dist, direction = w.distance_to_nearest([[1.0, 2.0]])
    assert dist[0] == np.inf and direction.tolist() == [[0.0, 0.0]]
    assert w.motion_clear([[0, 0]], [[1, 1]], 0.2).all()
    assert w.geometry.is_empty


def _random_links(rng, count, grid=None):
    """Links (count, 2, 2) either uniform in [0, 20)² or on an integer grid (many touches)."""
    if grid is None:
        s = rng.uniform(0, 20, (count, 2, 2))
    else:
        s = rng.integers(0, grid, (count, 2, 2)).astype(float)
    return s[np.any(s[:, 0] != s[:, 1], axis=1)]  # shapely treats zero-length lines as empty


@pytest.mark.parametrize("grid", [None, 5])
def test_agrees_with_shapely_intersects(grid):
    """crossed() equals shapely intersects for thousands of random links against random walls."""
    rng = np.random.default_rng(3 if grid is None else 4)
    links = _random_links(rng, 4000, grid)
    walls = _random_links(rng, 30, grid)
    w = Walls(walls, np.ones(len(walls)))
    ours = w.crossed(links[:, 0], links[:, 1])
    theirs = shapely.intersects(shapely.linestrings(links)[:, None],
                                shapely.linestrings(walls)[None])
    assert ours.shape == theirs.shape and ours.size >= 60_000
    assert 0 < ours.sum() < ours.size
    np.testing.assert_array_equal(ours, theirs)
    # The summed-loss kernels too: attenuation 2^w makes each sum spell out the walls crossed.
    bits = Walls(walls, 2.0 ** np.arange(len(walls)))
    decode = (bits.loss_pairs(links[:, 0], links[:, 1]).astype(np.int64)[:, None]
              >> np.arange(len(walls))) & 1
    np.testing.assert_array_equal(decode.astype(bool), theirs)
    a, b = links[:60, 0], links[:70, 1]
    between = bits.loss_between(a, b).astype(np.int64)[..., None] >> np.arange(len(walls)) & 1
    every = shapely.linestrings(np.stack(np.broadcast_arrays(a[:, None], b[None]), axis=2))
    expected = shapely.intersects(every[..., None], shapely.linestrings(walls))
    zero_length = np.all(a[:, None] == b[None], axis=-1)
    np.testing.assert_array_equal(between.astype(bool)[~zero_length], expected[~zero_length])


def test_loss_forms_agree():
    """loss_db, loss_between and loss_pairs give the same sums; loss_db is symmetric."""
    rng = np.random.default_rng(8)
    w = Walls(_random_links(rng, 25), rng.uniform(0, 20, 25))
    p = rng.uniform(0, 20, (40, 2))
    full = w.loss_db(p)
    np.testing.assert_array_equal(full, full.T)
    between = w.loss_between(p, p)
    off = ~np.eye(40, dtype=bool)
    np.testing.assert_allclose(between[off], full[off], atol=1e-9)
    i, j = np.triu_indices(40, 1)
    np.testing.assert_allclose(w.loss_pairs(p[i], p[j]), full[i, j], atol=1e-9)
    expected = (w.crossed(p[i], p[j]) * w.attenuation_db).sum(axis=1)
    np.testing.assert_allclose(full[i, j], expected, atol=1e-9)


@pytest.mark.parametrize("dense_max_n", [1000, 0])
def test_incremental_update_equals_full_recompute(dense_max_n):
    """After random partial moves the channel's budget equals a fresh channel's, and only pairs
    with a moved end point were recomputed."""
    rng = np.random.default_rng(21)
    walls = Walls(rng.uniform(0, 60, (20, 2, 2)), rng.uniform(1, 30, 20))
    kw = dict(shadowing=Shadowing(0.0), dense_max_n=dense_max_n)
    ch = Channel(LogDistance(), walls, None, **kw)
    p = rng.uniform(0, 60, (50, 2))
    ch.update(p)
    for _ in range(5):
        moved = rng.random(50) < 0.3
        p = p.copy()
        p[moved] += rng.normal(0, 3.0, (moved.sum(), 2))
        ch.update(p)
        fresh = Channel(LogDistance(), walls, None, **kw)
        fresh.update(p)
        np.testing.assert_allclose(ch.mean_rx_dbm, fresh.mean_rx_dbm, rtol=0, atol=1e-9)
        i, j, _ = fresh.mean_rx_pairs()
        touched = moved[i] | moved[j]
        if dense_max_n == 0:
            assert ch.recomputed_pairs == touched.sum()
        else:
            q = moved.sum()
            assert ch.recomputed_pairs == q * (50 - q) + q * (q - 1) // 2
    ch.update(p)
    assert ch.recomputed_pairs == 0


def test_distance_to_nearest_agrees_with_shapely():
    """Distance equals shapely's, and point + distance·direction lies on a wall."""
    rng = np.random.default_rng(13)
    w = Walls(_random_links(rng, 15), np.ones(15))
    pts = rng.uniform(-5, 25, (500, 2))
    dist, direction = w.distance_to_nearest(pts)
    np.testing.assert_allclose(dist, shapely.distance(shapely.points(pts), w.geometry), atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(direction, axis=1), 1.0, atol=1e-12)
    on = shapely.points(pts + dist[:, None] * direction)
    assert shapely.distance(on, w.geometry).max() < 1e-9


def test_distance_direction_points_at_wall():
    """Hand case: from (2, 3) the wall x = 5 is 3 m away in direction (1, 0)."""
    w = Walls([[[5, 0], [5, 10]]], [1.0])
    dist, direction = w.distance_to_nearest([[2.0, 3.0], [5.0, 4.0], [5.0, 13.0]])
    assert dist.tolist() == [3.0, 0.0, 3.0]
    assert direction.tolist() == [[1.0, 0.0], [0.0, 0.0], [0.0, -1.0]]


def test_motion_clear_agrees_with_shapely():
    """motion_clear matches shapely distance > r and the buffered capsule not intersecting."""
    rng = np.random.default_rng(17)
    w = Walls(_random_links(rng, 12), np.ones(12))
    start = rng.uniform(0, 20, (3000, 2))
    end = start + rng.normal(0, 1.0, (3000, 2))
    r = 0.4
    ours = w.motion_clear(start, end, r)
    d = shapely.distance(shapely.linestrings(np.stack([start, end], axis=1)), w.geometry)
    np.testing.assert_array_equal(ours, d > r)
    far = np.abs(d - r) > 0.01  # the buffer is a polygon: compare away from its boundary
    capsule = shapely.buffer(shapely.linestrings(np.stack([start, end], axis=1)[far]), r)
    np.testing.assert_array_equal(ours[far], ~shapely.intersects(capsule, w.geometry))
    assert 0 < ours.sum() < ours.size


def test_motion_clear_hand_cases():
    """A disc stopping 0.3 m short of a wall is clear at r 0.2, not at r 0.3; staying put works."""
    w = Walls([[[5, 0], [5, 10]]], [1.0])
    assert w.motion_clear([[0, 5]], [[4.7, 5]], 0.2).tolist() == [True]
    assert w.motion_clear([[0, 5]], [[4.7, 5]], 0.3).tolist() == [False]
    assert w.motion_clear([[4, 5], [6, 5]], [[4, 5], [4, 5]], 0.2).tolist() == [True, False]
    assert Point(4, 5).distance(LineString([(5, 0), (5, 10)])) == 1.0


def test_bad_walls():
    """Wrong shapes, a missing attenuation and negative attenuation are ValueErrors."""
    with pytest.raises(ValueError, match=r"segments: shape \(2, 2\)"):
        Walls([[0, 0], [1, 1]], [1.0])
    with pytest.raises(ValueError, match="one per wall"):
        Walls([[[0, 0], [1, 1]]], [1.0, 2.0])
    with pytest.raises(ValueError, match=r"attenuation_db\[0\]: -5.0 must be finite and >= 0"):
        Walls([[[0, 0], [1, 1]]], [-5.0])
    with pytest.raises(ValueError, match="radius"):
        _two_walls().motion_clear([[0, 0]], [[1, 0]], -1.0)


def _segment_point_sq(px, py, cx, cy, wx, wy, ww):
    """Squared distance from points (px, py) to segments c + t·w, t in [0, 1]; broadcasts.

    Also returns the nearest point (qx, qy). `ww` = |w|²; zero-length segments are points.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        t = ((px - cx) * wx + (py - cy) * wy) / ww
    t = np.clip(np.nan_to_num(t, nan=0.0, posinf=0.0, neginf=0.0), 0.0, 1.0)
    qx = cx + t * wx
    qy = cy + t * wy
    return (qx - px) ** 2 + (qy - py) ** 2, qx, qy


def _motion_distance_reference(w: Walls, s: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Min distance from each segment s[i]→e[i] to the walls, as numpy arrays over (n, k): the
    vectorised form the compiled motion test replaced (the same formula, kept as the reference)."""
    sx, sy, ex, ey = s[:, 0:1], s[:, 1:2], e[:, 0:1], e[:, 1:2]
    hit = w._crossed(sx, sy, ex, ey, w._sides(s), w._sides(e))
    d2 = np.minimum(_segment_point_sq(sx, sy, w._cx, w._cy, w._wx, w._wy, w._ww)[0],
                    _segment_point_sq(ex, ey, w._cx, w._cy, w._wx, w._wy, w._ww)[0])
    mx, my = ex - sx, ey - sy
    mm = mx ** 2 + my ** 2
    d2 = np.minimum(d2, _segment_point_sq(w._cx, w._cy, sx, sy, mx, my, mm)[0])
    d2 = np.minimum(d2, _segment_point_sq(w._ex, w._ey, sx, sy, mx, my, mm)[0])
    return np.sqrt(np.where(hit, 0.0, d2)).min(axis=1)


def test_compiled_motion_distance_is_bit_identical_to_the_array_form():
    """The compiled motion test returns exactly the numpy distances, on random floats and on an
    integer grid full of touches and collinear cases, and motion_clear is `distance > r`."""
    from radio._wall_kernels import motion_distances

    rng = np.random.default_rng(7)
    for grid in (False, True):
        for _ in range(60):
            k = int(rng.integers(1, 9))
            if grid:
                seg = rng.integers(0, 6, size=(k, 2, 2)).astype(float)
                s = rng.integers(0, 6, size=(5, 2)).astype(float)
                e = rng.integers(0, 6, size=(5, 2)).astype(float)
            else:
                seg = rng.uniform(0, 10, size=(k, 2, 2))
                s = rng.uniform(0, 10, size=(5, 2))
                e = s + rng.normal(0, 0.5, size=(5, 2))
            w = Walls(seg, np.full(k, 5.0))
            ref = _motion_distance_reference(w, s, e)
            got = motion_distances(s, e, w._cx, w._cy, w._ex, w._ey, w._wx, w._wy, w._ww)
            assert np.array_equal(ref, got), (seg, s, e, ref, got)
            for r in (0.0, 0.2, 1.0):
                assert np.array_equal(w.motion_clear(s, e, r), ref > r)
                assert np.array_equal(w.motion_clear_unchecked(s, e, r), ref > r)


def _stop_reference(w, pos, new, v, step, wd, wdir, r, dt):
    """The agents' stop and slide at walls as numpy arrays (the form `Walls.stop_moves`
    compiles): swept-disc test of the agents within reach, slide of the blocked ones."""
    new = new.copy()
    near = (step > 0) & (wd <= r + step + 1e-6)
    if not near.any():
        return new, 0
    idx = np.flatnonzero(near)
    blocked = idx[~w.motion_clear(pos[idx], new[idx], r)]
    if len(blocked):
        nrm, vb = wdir[blocked], v[blocked]
        into = np.sum(vb * nrm, axis=1, keepdims=True)
        alt = pos[blocked] + (vb - np.maximum(into, 0.0) * nrm) * dt - 1e-3 * nrm
        ok2 = w.motion_clear(pos[blocked], alt, r)
        new[blocked] = np.where(ok2[:, None], alt, pos[blocked])
    return new, len(blocked)


def test_stop_moves_equals_the_array_form_and_never_ends_in_a_wall():
    """The compiled stop and slide gives the array form's positions to the last bit, blocks
    some moves (agents driven at walls), and no disc it lets move ends within its radius of a
    wall it was clear of."""
    rng = np.random.default_rng(11)
    r, dt, total_blocked, slid = 0.2, 0.1, 0, 0
    for _ in range(80):
        k = int(rng.integers(1, 5))
        seg = rng.uniform(0, 10, size=(k, 2, 2))
        w = Walls(seg, np.full(k, 5.0))
        # Agents near a wall point, commanded toward or along it.
        t = rng.uniform(0, 1, 12)[:, None]
        which = rng.integers(0, k, 12)
        on = seg[which, 0] + t * (seg[which, 1] - seg[which, 0])
        pos = np.ascontiguousarray(on + rng.normal(0, 0.4, (12, 2)))
        wd, wdir = w.distance_to_nearest(pos)
        keep = wd > r
        pos, wd, wdir = pos[keep], wd[keep], np.ascontiguousarray(wdir[keep])
        v = np.ascontiguousarray(wdir * rng.uniform(0, 3, (len(pos), 1))
                                 + rng.normal(0, 1, (len(pos), 2)))
        new = np.ascontiguousarray(pos + v * dt)
        step = np.hypot(*(new - pos).T)
        ref, n_ref = _stop_reference(w, pos, new, v, step, wd, wdir, r, dt)
        got = new.copy()
        blocked, moved = w.stop_moves(pos, got, v, step, wd, wdir, r, dt)
        assert blocked == n_ref
        assert np.array_equal(got, ref)
        if blocked:
            assert moved == bool((got != pos).any())
        total_blocked += blocked
        went = (got != pos).any(axis=1) & (got != new).any(axis=1)
        slid += int(went.sum())
        assert w.motion_clear(pos[went], got[went], r).all()
    assert total_blocked > 20 and slid > 5
