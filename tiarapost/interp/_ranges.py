"""Interval minima over arrays, vectorised (sparse tables): the minimum over each index range,
and the minimum each index gets from the ranges that cover it (the planner's caps and erosion).
Both take one array (n,) or several of the same length stacked (k, n): the ranges' levels are
then worked out once for all of them (the minima are the same as one array at a time)."""
from __future__ import annotations

import numpy as np


def _levels(lo: np.ndarray, hi: np.ndarray):
    """Power-of-two level of each range [lo, hi], and the ranges at each level present."""
    level = np.floor(np.log2(np.maximum(hi - lo + 1, 1))).astype(int)
    return level, [(int(lv), level == lv) for lv in np.unique(level)]


def range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min(values[..., lo_i : hi_i + 1]) for each i (sparse table, vectorised); lo ≤ hi."""
    table = [values]
    k = 1
    while 2 * k <= values.shape[-1]:
        prev = table[-1]
        table.append(np.minimum(prev[..., :-k], prev[..., k:]))
        k *= 2
    out = np.empty(values.shape[:-1] + (len(lo),))
    for lv, sel in _levels(lo, hi)[1]:
        t = table[lv]
        out[..., sel] = np.minimum(t[..., lo[sel]], t[..., hi[sel] - (1 << lv) + 1])
    return out


def cover_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """out_i = min(values_j for every j whose index interval [lo_j, hi_j] contains i), along
    the last axis.

    Each interval is split into two power-of-two blocks (as in a sparse-table query), written
    with ``np.minimum.at`` at its level, then levels are pushed down to single points.
    """
    n = values.shape[-1]
    level, groups = _levels(lo, hi)
    top = int(level.max()) if n else 0
    rows = values.reshape(-1, n)
    out = np.empty(rows.shape)
    for r, row in enumerate(rows):
        tables = [np.full(n, np.inf) for _ in range(top + 1)]
        for lv, sel in groups:
            np.minimum.at(tables[lv], lo[sel], row[sel])
            np.minimum.at(tables[lv], hi[sel] - (1 << lv) + 1, row[sel])
        for lv in range(top, 0, -1):
            half = 1 << (lv - 1)
            t = tables[lv]
            np.minimum(tables[lv - 1], t, out=tables[lv - 1])
            np.minimum(tables[lv - 1][half:], t[:n - half], out=tables[lv - 1][half:])
        out[r] = tables[0]
    return out.reshape(values.shape)
