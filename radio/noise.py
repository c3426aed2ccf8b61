"""Noise power: dBm/mW conversion, summation in milliwatts and the observation's noise states."""

from __future__ import annotations

import numpy as np

from radio.propagation import Dbm

__all__ = ["NOISE_STATE_EDGES_DBM", "TOP_EDGE_DBM", "dbm_to_mw", "mw_to_dbm", "noise_dbm", "noise_state"]

# Lower edges of noise states 1..5 (dBm); an edge value belongs to the state above it. State 6 is
# "above 0 dBm" (strictly), so exactly 0 dBm is still state 5. See noise_state.
NOISE_STATE_EDGES_DBM = (-95.0, -85.5, -71.25, -47.5, -23.75)
TOP_EDGE_DBM = 0.0


def dbm_to_mw(dbm):
    """Power in mW from dBm, ``10^(dBm/10)``; -inf dBm is 0 mW. Scalar or array in, same out."""
    out = np.power(10.0, np.asarray(dbm, dtype=float) / 10.0)
    return float(out) if out.ndim == 0 else out


def mw_to_dbm(mw):
    """Power in dBm from mW, ``10·log10(mW)``; 0 mW is -inf dBm; negative mW is a ValueError."""
    x = np.asarray(mw, dtype=float)
    if np.isnan(x).any() or (x < 0).any():
        raise ValueError(f"mw: {mw!r} must be >= 0 milliwatts")
    with np.errstate(divide="ignore"):
        out = 10.0 * np.log10(x)
    return float(out) if out.ndim == 0 else out


def noise_dbm(floor_dbm: Dbm, jammer_mw=0.0, transmissions_mw=0.0):
    """Total noise in dBm: thermal floor + jammer power + concurrent transmissions, summed in mW.

    jammer_mw, transmissions_mw: scalars or arrays (broadcast together), already in milliwatts
    (e.g. ``Jammers.total_mw_at`` and the sum of the other transmissions' received power).
    """
    total = dbm_to_mw(floor_dbm) + np.asarray(jammer_mw, dtype=float) + np.asarray(
        transmissions_mw, dtype=float)
    return mw_to_dbm(total)


def noise_state(sensed_dbm):
    """The observation's noise state 0..6 of a sensed noise power in dBm (DESIGN §4.3).

    ====== =========================== ======
    state  sensed power (dBm)          edges
    ====== =========================== ======
    0      x < −95                     −95 is state 1
    1      −95 ≤ x < −85.5             −85.5 is state 2
    2      −85.5 ≤ x < −71.25          −71.25 is state 3
    3      −71.25 ≤ x < −47.5          −47.5 is state 4
    4      −47.5 ≤ x < −23.75          −23.75 is state 5
    5      −23.75 ≤ x ≤ 0              0 is state 5 (the spec says "> 0" for state 6)
    6      x > 0
    ====== =========================== ======

    Every edge belongs to the state above it except 0 dBm, following the spec's strict "< −95"
    and "> 0". Scalar in → int out; array in → int64 array out. NaN is a ValueError.
    """
    x = np.asarray(sensed_dbm, dtype=float)
    if np.isnan(x).any():
        raise ValueError(f"sensed_dbm: {sensed_dbm!r} must not be NaN")
    out = np.searchsorted(NOISE_STATE_EDGES_DBM, x, side="right") + (x > TOP_EDGE_DBM)
    return int(out) if out.ndim == 0 else out.astype(np.int64)
