"""Cartesian mode: what limited each block's feed (``BlockTimings.limiter``, codes into
:data:`~tiarapost.interp.base.LIMITERS`).

Per look-ahead window, each committed node of the velocity profile and each S-curve span gets a
record ``(block, speed / feed, code)``; the block keeps the record of its fastest point (the
reason its peak speed is not higher). At a node whose speed reaches its cap, the cap's source
decides: the programmed feed, a slide's speed (``Q1 σ̇ ≤ α_v V``), the curvature terms
(``Q2``, ``Q3``; *tolerance* where the point lies in a corner blend, whose size the path
tolerance sets), or the jerk limit where the cap was lowered by the jerk filter's erosion or a
slow-down zone from the sample check. A node below its cap is on an acceleration ramp. An
S-curve span (between two exact stops) that reaches its cap reports the cap's source, else
*block length*.
"""
from __future__ import annotations

import numpy as np

from .base import LIMITERS

FEED, VELOCITY, ACCELERATION, JERK, CURVATURE, TOLERANCE, BLOCK_LENGTH = range(len(LIMITERS))
#: a speed within this fraction of its cap is limited by it
AT_CAP = 0.98


def cap_code(v_feed: np.ndarray, v_vel: np.ndarray, v_curv: np.ndarray) -> np.ndarray:
    """Source (int8 code) of ``min(v_feed, v_vel, v_curv)`` per point (ties: the feed)."""
    code = np.where(v_vel < v_feed, VELOCITY, FEED)
    return np.where(v_curv < np.minimum(v_feed, v_vel), CURVATURE, code).astype(np.int8)


def cell_codes(range_min, v_raw: np.ndarray, code: np.ndarray, lo: np.ndarray,
               hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell [lo, hi] of fine points: the smallest raw cap and the code of its source."""
    per = range_min(np.stack([np.where(code == c, v_raw, np.inf)
                              for c in (FEED, VELOCITY, CURVATURE)]), lo, hi)
    src = np.array([FEED, VELOCITY, CURVATURE], np.int8)[np.argmin(per, axis=0)]
    return per.min(axis=0), src


def node_codes(v: np.ndarray, v_cell: np.ndarray, raw_cell: np.ndarray, src_cell: np.ndarray,
               zoned_cell: np.ndarray, blend_cell: np.ndarray) -> np.ndarray:
    """Code per node (M+1,) from its speed ``v`` and the caps of its two cells (M,)."""
    M = len(v_cell)
    left, right = np.r_[0, np.arange(M)], np.r_[np.arange(M), M - 1]
    k = np.where(v_cell[left] <= v_cell[right], left, right)     # the tighter adjoining cell
    src = np.where(src_cell[k] == CURVATURE, np.where(blend_cell[k], TOLERANCE, CURVATURE),
                   src_cell[k])
    eroded = v_cell[k] < AT_CAP * raw_cell[k]
    capped = np.where(eroded | zoned_cell[k], JERK, src)
    return np.where(v >= AT_CAP * v_cell[k], capped, ACCELERATION).astype(np.int8)


def sc_code(reach: np.ndarray, v_feed: np.ndarray, v_vel: np.ndarray,
            v_curv: np.ndarray) -> np.ndarray:
    """Code per S-curve span: its cap's source if it reaches its cap, else block length."""
    return np.where(reach, cap_code(v_feed, v_vel, v_curv), BLOCK_LENGTH).astype(np.int8)
