"""Compiled nearest recall of the HGN (numba, cached on disk after the first compile): the walk
of hgn.py's module docstring over the layout `rhgn.hgn` builds for it.

Integer comparisons and additions only: the results are those of the pure-Python walk it
replaces (tests/test_rhgn_kernels.py holds that walk and checks the two agree).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["nearest_walk"]

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _search(keys, lo, hi, key):
    """Index of `key` in the sorted keys[lo:hi], else -1."""
    a = lo
    b = hi
    while a < b:
        mid = (a + b) >> 1
        if keys[mid] < key:
            a = mid + 1
        else:
            b = mid
    return a if a < hi and keys[a] == key else -1


@_jit
def nearest_walk(queries, width, gvals, gslots, goff, keys, nodes, koff, starts, soff,
                 gnodes, greps, wlo, whi, patterns, size, ids, agree):
    """Nearest recall (hgn.py's module docstring) of each padded query row (m, width).

    Gates: column c's seen values sorted, gvals[goff[c]:goff[c+1]], and their GN slots gslots.
    Positions p = 0, 1, ... layer by layer, left to right: the sorted entry keys
    keys[koff[p]:koff[p+1]] and their nodes; the same range of gnodes / greps holds the
    position's nodes grouped by centre (ties by node), with a stored pattern through each;
    starts[soff[p] + centre] is where a centre's group begins; wlo[p]:whi[p] is the window of
    components an entry covers. patterns: (n, width) stored codes, padded. Writes ids[i] and
    agree[i], the components (of the first `size`) on which the query equals the pattern.
    """
    bits = 21
    prev = np.empty(width, np.int64)
    cur = np.empty(width, np.int64)
    for i in range(queries.shape[0]):
        for c in range(width):
            v = queries[i, c]
            lo = goff[c]
            hi = goff[c + 1]
            a = lo
            b = hi
            while a < b:
                mid = (a + b) >> 1
                if gvals[mid] < v:
                    a = mid + 1
                else:
                    b = mid
            if not (a < hi and gvals[a] == v):  # the nearest seen value, a tie to the smaller
                if a == hi or (a > lo and v - gvals[a - 1] <= gvals[a] - v):
                    a -= 1
            prev[c] = gslots[a]
        p = 0
        m = width
        layer = 0
        while m > 0:
            last = m - 1
            for j in range(m):
                off = 0 if layer == 0 else 1
                left = prev[j + off - 1] if j > 0 else 0
                centre = prev[j + off]
                right = prev[j + off + 1] if j < last else 0
                key = (left << (2 * bits)) | (centre << bits) | right
                k = _search(keys, koff[p], koff[p + 1], key)
                if k >= 0:
                    cur[j] = nodes[k]
                else:  # the closest stored entry with this centre, the first of the best
                    base = koff[p]
                    g0 = base + starts[soff[p] + centre]
                    g1 = base + starts[soff[p] + centre + 1]
                    best = -1
                    node = gnodes[g0]
                    if g1 - g0 > 1:
                        for g in range(g0, g1):
                            rep = greps[g]
                            n_same = 0
                            for x in range(wlo[p], whi[p]):
                                if patterns[rep, x] == queries[i, x]:
                                    n_same += 1
                            if n_same > best:
                                best = n_same
                                node = gnodes[g]
                    cur[j] = node
                p += 1
            for j in range(m):
                prev[j] = cur[j]
            m -= 2
            layer += 1
        pid = prev[0]
        ids[i] = pid
        n_same = 0
        for x in range(size):
            if patterns[pid, x] == queries[i, x]:
                n_same += 1
        agree[i] = n_same
