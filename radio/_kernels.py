"""Compiled loops of the radio package (numba, cached on disk after the first compile).

Same contract as desim/_kernels.py: IEEE arithmetic, comparisons, sqrt and hypot (libm's, as
np.hypot) only, no fast-math, so every value equals the array formulation it replaces to the
last bit; logarithms and powers stay numpy ufuncs outside.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["beacon_rows", "budget_rows", "capture", "find_sorted", "link_changes",
           "moved_rows", "point_ratios", "pairs_within", "row_distances", "rx_from_log",
           "two_way_metrics", "two_way_metrics_pairs", "within_reach"]


@numba.njit(cache=True, nogil=True)
def row_distances(P, idx, d0):
    """(q, m) distances |P[j] − P[idx[i]]| (np.hypot of the coordinate differences) and the
    (q, m) path-loss ratios max(d, d0) / d0 of radio.propagation.LogDistance (not divided when
    d0 is 1, as there)."""
    q, m = idx.shape[0], P.shape[0]
    d = np.empty((q, m))
    ratio = np.empty((q, m))
    for i in range(q):
        ax, ay = P[idx[i], 0], P[idx[i], 1]
        for j in range(m):
            x = math.hypot(P[j, 0] - ax, P[j, 1] - ay)
            d[i, j] = x
            x = max(x, d0)
            ratio[i, j] = x / d0 if d0 != 1.0 else x
    return d, ratio


@numba.njit(cache=True, nogil=True)
def point_ratios(p, q, d0):
    """(n, m) path-loss ratios max(d, d0) / d0 (see `row_distances`) of the distances
    |p[i] − q[j]| (np.hypot)."""
    n, m = p.shape[0], q.shape[0]
    ratio = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            x = max(math.hypot(p[i, 0] - q[j, 0], p[i, 1] - q[j, 1]), d0)
            ratio[i, j] = x / d0 if d0 != 1.0 else x
    return ratio


@numba.njit(cache=True, nogil=True)
def rx_from_log(log_ratio, neg_slope, offset, add):
    """(n, m) mean received power ``log_ratio · neg_slope + offset + add[j]`` in dBm, in that
    order (radio.propagation.LogDistance._rx, ``offset`` = tx − PL(d0), plus a per-column
    term such as a jammer's power)."""
    n, m = log_ratio.shape
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            out[i, j] = log_ratio[i, j] * neg_slope + offset + add[j]
    return out


@numba.njit(cache=True, nogil=True)
def budget_rows(budget, dist, log_ratio, d, idx, reach, neg_slope, offset, loss, jam_delta,
                jam_exp, jam_offset, jam_power, jam_dbm):
    """The dense budget's moved rows, in place (radio.channel.Channel._update_dense): the mean
    received power v = log_ratio · neg_slope + offset (LogDistance._rx) minus the wall
    ``loss`` (q, m) when it has rows, written into rows idx then columns idx of the (n, n)
    budget and distances (the column write wins where both ends moved), -inf beyond ``reach``
    m and on the diagonal. Columns n.. of the (q, m) inputs are folded jammers: rows idx of
    ``jam_exp`` (n, m − n) get their (v + jam_delta) / 10, the exponent of their power in mW
    at the moved devices, and, when ``jam_dbm`` has rows (no walls), rows idx of ``jam_dbm``
    their power in dBm as radio.jammers.Jammers computes it (`rx_from_log` with
    ``jam_offset`` = 0 − PL(d0) and ``jam_power``)."""
    n = budget.shape[0]
    q, m = d.shape
    v = np.empty((q, m))
    for i in range(q):
        for j in range(m):
            x = log_ratio[i, j] * neg_slope + offset
            if loss.shape[0]:
                x -= loss[i, j]
            v[i, j] = x
    for i in range(q):
        r = idx[i]
        for j in range(n):
            budget[r, j] = v[i, j] if d[i, j] <= reach else -np.inf
            dist[r, j] = d[i, j]
    for i in range(q):
        c = idx[i]
        for j in range(n):
            budget[j, c] = v[i, j] if d[i, j] <= reach else -np.inf
            dist[j, c] = d[i, j]
    for j in range(n):
        budget[j, j] = -np.inf
    for i in range(q):
        r = idx[i]
        for j in range(m - n):
            jam_exp[r, j] = (v[i, n + j] + jam_delta[j]) / 10.0
            if jam_dbm.shape[0]:
                jam_dbm[r, j] = log_ratio[i, n + j] * neg_slope + jam_offset + jam_power[j]


@numba.njit(cache=True, nogil=True)
def capture(rx_dbm, snir_db, senders, targets, sensitivity_dbm, snir_threshold_db, broadcast):
    """(captured (n,), taken (n,)) of radio.channel.Reception: at each device that does not
    transmit (half duplex), the strongest transmission with rx >= sensitivity and SNIR >=
    threshold (ties: lower k), -1 if none; taken where it is a broadcast or addressed to j."""
    m, n = rx_dbm.shape
    captured = np.full(n, -1, np.intp)
    taken = np.full(n, -1, np.intp)
    for j in range(n):
        sending = False
        for k in range(m):
            if senders[k] == j:
                sending = True
        if sending:
            continue
        best = -1
        bv = -np.inf
        for k in range(m):
            if rx_dbm[k, j] >= sensitivity_dbm and snir_db[k, j] >= snir_threshold_db:
                if best < 0 or rx_dbm[k, j] > bv:
                    best = k
                    bv = rx_dbm[k, j]
        captured[j] = best
        if best >= 0 and (targets[best] == broadcast or targets[best] == j):
            taken[j] = best
    return captured, taken


@numba.njit(cache=True, nogil=True)
def beacon_rows(budget, dist, need, k):
    """(decoded, rx_dbm, distance), each (k, n): receiver r < k decodes sender s when
    ``budget[s, r] >= need[r]``; -inf and inf where it does not (radio.channel.Channel
    .beacon_matrix)."""
    n = budget.shape[0]
    ok = np.zeros((k, n), np.bool_)
    rx = np.full((k, n), -np.inf)
    d = np.full((k, n), np.inf)
    for r in range(k):
        for s in range(n):
            if budget[s, r] >= need[r]:
                ok[r, s] = True
                rx[r, s] = budget[s, r]
                d[r, s] = dist[r, s]
    return ok, rx, d


@numba.njit(cache=True, nogil=True)
def moved_rows(p, old):
    """(indices of the rows of p that differ from old (q,), all of p finite)."""
    n = p.shape[0]
    idx = np.empty(n, np.intp)
    q = 0
    finite = True
    for i in range(n):
        x, y = p[i, 0], p[i, 1]
        if not (np.isfinite(x) and np.isfinite(y)):
            finite = False
        if x != old[i, 0] or y != old[i, 1]:
            idx[q] = i
            q += 1
    return idx[:q], finite


@numba.njit(cache=True, nogil=True)
def two_way_metrics(rx, sensitivity, a, b):
    """(hops, components, largest) of the two-way link graph of the (n, n) budget ``rx`` in dBm
    (edge {i, j}, i != j, iff rx[i, j] and rx[j, i] are both >= ``sensitivity``,
    radio.linkgraph.link_graph): the hop count of a shortest path from a to b (0 when a == b,
    -1 when none), the number of connected components and the node count of the largest, as
    radio.linkgraph.link_metrics finds them. The usable pairs listed, then
    `two_way_metrics_pairs` (breadth-first, from a first)."""
    n = rx.shape[0]
    m = 0
    for u in range(n):
        for v in range(u + 1, n):
            if rx[u, v] >= sensitivity and rx[v, u] >= sensitivity:
                m += 1
    i = np.empty(m, np.int64)
    j = np.empty(m, np.int64)
    m = 0
    for u in range(n):
        for v in range(u + 1, n):
            if rx[u, v] >= sensitivity and rx[v, u] >= sensitivity:
                i[m] = u
                j[m] = v
                m += 1
    return two_way_metrics_pairs(n, i, j, a, b)


@numba.njit(cache=True, nogil=True)
def two_way_metrics_pairs(n, i, j, a, b):
    """`two_way_metrics` of the graph whose edges are the pairs {i[e], j[e]} (the links usable
    both ways, listed once each; radio.linkgraph.PairBudget): the same (hops, components,
    largest), since breadth-first levels and component sizes do not depend on the order
    neighbours are met in. O(n + edges) instead of O(n²)."""
    count = np.zeros(n + 1, np.int64)
    for e in range(i.shape[0]):
        count[i[e] + 1] += 1
        count[j[e] + 1] += 1
    for v in range(n):
        count[v + 1] += count[v]
    fill = count.copy()
    adj = np.empty(count[n], np.int64)
    for e in range(i.shape[0]):
        adj[fill[i[e]]] = j[e]
        fill[i[e]] += 1
        adj[fill[j[e]]] = i[e]
        fill[j[e]] += 1
    seen = np.zeros(n, np.bool_)
    hops_from_a = np.full(n, -1, np.int64)
    queue = np.empty(n, np.int64)
    components = 0
    largest = 0
    for start in range(-1, n):
        s = a if start < 0 else start
        if seen[s]:
            continue
        seen[s] = True
        queue[0] = s
        head, tail = 0, 1
        if s == a:
            hops_from_a[a] = 0
        while head < tail:
            u = queue[head]
            head += 1
            for e in range(count[u], count[u + 1]):
                v = adj[e]
                if not seen[v]:
                    seen[v] = True
                    queue[tail] = v
                    tail += 1
                    if s == a:
                        hops_from_a[v] = hops_from_a[u] + 1
        components += 1
        largest = max(largest, tail)
    return hops_from_a[b], components, largest


@numba.njit(cache=True, nogil=True)
def pairs_within(P, r):
    """The pairs of points i < j of P (n, 2) with dx² + dy² ≤ r² as (i, j) int64 arrays sorted
    by (i, j): the pairs of scipy's cKDTree.query_pairs(r) (which tests the same squared
    distance against r²), in the order np.argsort of the keys i·n + j gives.

    A cell grid (cells at least r wide, so a point's pairs lie in its 3 × 3 block; at most
    about four cells per point) visited with j ascending, each cell's points in index order
    with their coordinates beside them: row i receives its j in ascending order, so no sort is
    needed. One sweep counts each row, the second writes it. O(n + candidate pairs)."""
    n = P.shape[0]
    if n < 2:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    xmin = xmax = P[0, 0]
    ymin = ymax = P[0, 1]
    for a in range(1, n):
        xmin = min(xmin, P[a, 0])
        xmax = max(xmax, P[a, 0])
        ymin = min(ymin, P[a, 1])
        ymax = max(ymax, P[a, 1])
    cell = r
    while ((xmax - xmin) / cell + 1.0) * ((ymax - ymin) / cell + 1.0) > 4.0 * n + 16.0:
        cell *= 2.0                  # wider cells stay correct: the 3 × 3 block still covers r
    gx = int((xmax - xmin) / cell) + 1
    gy = int((ymax - ymin) / cell) + 1
    cx = np.empty(n, np.int64)
    cy = np.empty(n, np.int64)
    start = np.zeros(gx * gy + 1, np.int64)
    for a in range(n):
        cx[a] = min(int((P[a, 0] - xmin) / cell), gx - 1)
        cy[a] = min(int((P[a, 1] - ymin) / cell), gy - 1)
        start[cx[a] * gy + cy[a] + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    members = np.empty(n, np.int64)
    mx = np.empty(n)
    my = np.empty(n)
    fill = start[:gx * gy].copy()
    for a in range(n):
        c = cx[a] * gy + cy[a]
        f = fill[c]
        members[f] = a
        mx[f] = P[a, 0]
        my[f] = P[a, 1]
        fill[c] = f + 1
    r2 = r * r
    cnt = np.zeros(n + 1, np.int64)
    out_i = np.empty(0, np.int64)
    out_j = np.empty(0, np.int64)
    at = cnt
    for sweep in range(2):
        if sweep == 1:
            for a in range(n):
                cnt[a + 1] += cnt[a]
            out_i = np.empty(cnt[n], np.int64)
            out_j = np.empty(cnt[n], np.int64)
            at = cnt[:n].copy()
        for j in range(n):
            xj, yj = P[j, 0], P[j, 1]
            for ix in range(max(cx[j] - 1, 0), min(cx[j] + 2, gx)):
                for iy in range(max(cy[j] - 1, 0), min(cy[j] + 2, gy)):
                    c = ix * gy + iy
                    for k in range(start[c], start[c + 1]):
                        i = members[k]
                        if i >= j:
                            break
                        dx = mx[k] - xj
                        dy = my[k] - yj
                        if dx * dx + dy * dy <= r2:
                            if sweep == 0:
                                cnt[i + 1] += 1
                            else:
                                p = at[i]
                                out_i[p] = i
                                out_j[p] = j
                                at[i] = p + 1
    return out_i, out_j


@numba.njit(cache=True, nogil=True)
def pair_lists(pi, pj, pv, pd, need, n):
    """Every device's decoded beacon senders as lists from the pairs i < j in link range
    (sorted by (i, j); mean budget pv, distance pd): (ptr (n + 1,), idx, rx, dist), receiver
    r's senders s (pv ≥ need[r], `Channel.beacon_links`' rule) in ascending order at
    idx[ptr[r]:ptr[r + 1]] with their rx and distance. In pair order a receiver r gets the
    senders i < r of the pairs (i, r) first, i ascending, then those of its own pairs (r, j),
    j ascending, so no sort is needed. O(pairs + n)."""
    ptr = np.zeros(n + 1, np.int64)
    for e in range(pi.shape[0]):
        if pv[e] >= need[pj[e]]:
            ptr[pj[e] + 1] += 1
        if pv[e] >= need[pi[e]]:
            ptr[pi[e] + 1] += 1
    for r in range(n):
        ptr[r + 1] += ptr[r]
    m = ptr[n]
    idx = np.empty(m, np.int64)
    rx = np.empty(m)
    dist = np.empty(m)
    at = ptr[:n].copy()
    for e in range(pi.shape[0]):
        a, b = pi[e], pj[e]
        if pv[e] >= need[b]:
            k = at[b]
            idx[k], rx[k], dist[k] = a, pv[e], pd[e]
            at[b] = k + 1
        if pv[e] >= need[a]:
            k = at[a]
            idx[k], rx[k], dist[k] = b, pv[e], pd[e]
            at[a] = k + 1
    return ptr, idx, rx, dist


@numba.njit(cache=True, nogil=True)
def find_sorted(a, b):
    """(len(b),) int64: the index of b[k] in ``a``, or -1 where it is not there; a and b
    sorted and each without repeats (one merge pass, O(len a + len b))."""
    out = np.full(b.shape[0], -1, np.int64)
    p = 0
    na = a.shape[0]
    for k in range(b.shape[0]):
        x = b[k]
        while p < na and a[p] < x:
            p += 1
        if p < na and a[p] == x:
            out[k] = p
    return out


@numba.njit(cache=True, nogil=True)
def within_reach(budget, dist, reach):
    """(n, n) copy of ``budget`` with -inf where ``dist`` is not <= ``reach``
    (np.where(dist <= reach, budget, -inf); radio.channel.Channel.mean_rx_dbm)."""
    n, m = budget.shape
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            out[i, j] = budget[i, j] if dist[i, j] <= reach else -np.inf
    return out


@numba.njit(cache=True, nogil=True)
def _weaker(a, b):
    """np.minimum(a, b) of two floats: NaN if either is NaN, else the smaller."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a < b else b


@numba.njit(cache=True, nogil=True)
def link_changes(rx, sensitivity, adj, add_i, add_j, add_rx, cut_i, cut_j):
    """The links usable both ways (the weaker of rx[i, j] and rx[j, i] ≥ sensitivity, i < j)
    made and broken against ``adj`` (n, n) bool, the links last recorded (upper triangle;
    not changed here).

    Returns (made, broken), the full counts. The first len(add_i) made links go to add_i, add_j
    (and the weaker direction to add_rx), the first len(cut_i) broken ones to cut_i, cut_j; a
    caller whose arrays were too short calls again with longer ones. The pairs are visited in
    64 × 64 tiles, so that rx[j, i] stays in cache while row i is read; the caller sorts the
    output to (i, j) order. No (n, n) temporaries; the same links and values as the numpy form
    (np.minimum(rx, rx.T))."""
    n = rx.shape[0]
    made = 0
    broken = 0
    B = 64
    for i0 in range(0, n, B):
        i1 = min(i0 + B, n)
        for j0 in range(i0, n, B):
            j1 = min(j0 + B, n)
            for i in range(i0, i1):
                for j in range(max(j0, i + 1), j1):
                    w = _weaker(rx[i, j], rx[j, i])
                    now = w >= sensitivity
                    if now != adj[i, j]:
                        if now:
                            if made < add_i.shape[0]:
                                add_i[made] = i
                                add_j[made] = j
                                add_rx[made] = w
                            made += 1
                        else:
                            if broken < cut_i.shape[0]:
                                cut_i[broken] = i
                                cut_j[broken] = j
                            broken += 1
    return made, broken
