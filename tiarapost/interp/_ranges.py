"""Interval minima over arrays, vectorised (sparse tables): the minimum over each index range,
and the minimum each index gets from the ranges that cover it (the planner's caps and erosion)."""
from __future__ import annotations

import numpy as np


def range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min(values[lo_i : hi_i + 1]) for each i (sparse table, vectorised); lo ≤ hi."""
    table = [values]
    k = 1
    while 2 * k <= len(values):
        prev = table[-1]
        table.append(np.minimum(prev[:-k], prev[k:]))
        k *= 2
    span = hi - lo + 1
    level = np.floor(np.log2(np.maximum(span, 1))).astype(int)
    out = np.empty(len(lo))
    for lv in np.unique(level):
        sel = level == lv
        t = table[lv]
        out[sel] = np.minimum(t[lo[sel]], t[hi[sel] - (1 << lv) + 1])
    return out


def cover_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """out_i = min(values_j for every j whose index interval [lo_j, hi_j] contains i).

    Each interval is split into two power-of-two blocks (as in a sparse-table query), written
    with ``np.minimum.at`` at its level, then levels are pushed down to single points.
    """
    n = len(values)
    span = hi - lo + 1
    level = np.floor(np.log2(np.maximum(span, 1))).astype(int)
    top = int(level.max()) if n else 0
    tables = [np.full(n, np.inf) for _ in range(top + 1)]
    for lv in np.unique(level):
        sel = level == lv
        np.minimum.at(tables[lv], lo[sel], values[sel])
        np.minimum.at(tables[lv], hi[sel] - (1 << lv) + 1, values[sel])
    for lv in range(top, 0, -1):
        half = 1 << (lv - 1)
        t = tables[lv]
        np.minimum(tables[lv - 1], t, out=tables[lv - 1])
        np.minimum(tables[lv - 1][half:], t[:n - half], out=tables[lv - 1][half:])
    return tables[0]
