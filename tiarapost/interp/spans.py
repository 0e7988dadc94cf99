"""Cartesian mode: short exact-stop spans moved by a jerk-limited rest-to-rest S-curve in σ.

Between two exact stops the filtered profile of :mod:`.lookahead` gives ``Q1 |σ̈|`` only
``α_s A`` and always pays the filter length ``T_f``; :func:`scurve_spans` picks the spans an
unfiltered S-curve, using almost all of J and A, moves faster (a single straight move then
follows the thesis' rest-to-rest law with the full a_peak and J_peak).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limiter
from ._ranges import range_min
from .caps import ALPHA_S, ALPHA_V, ROT_ONLY_G, STENCIL_MM, STENCIL_PER_PIECE, Budget, \
    path_derivatives, zone_scale
from .pieces import PieceArrays

#: exact-stop spans up to this long (mm of σ) may be moved by an unfiltered S-curve (a single
#: straight move then follows the thesis' rest-to-rest law with the full a_peak and J_peak)
SC_MAX_MM = 5000.0
#: fraction of J and A an S-curve span may use (the rest is margin), points per span at which
#: Q1..Q3 are sampled (at least SC_POINTS, one every SC_POINT_MM, at most SC_POINTS_MAX), and a
#: safety factor on those maxima
SC_FRACTION = 0.99
SC_POINTS = 9
SC_POINT_MM = 2.0
SC_POINTS_MAX = 513
SC_Q_MARGIN = 1.005
SC_ITERATIONS = 3


@dataclass(frozen=True)
class SCurveSpans:
    """Short exact-stop spans moved by a jerk-limited rest-to-rest S-curve in σ, unfiltered.

    ``first``, ``last`` (S,) the pieces of each span (straight parts from one exact stop to the
    next);
    ``seg_t``, ``seg_j`` (S, 7) the durations (s) and σ-jerks (mm/s³) of its seven phases
    ``+j, 0, −j, 0, −j, 0, +j``; ``duration`` (S,) their sum.
    """

    first: np.ndarray
    last: np.ndarray
    seg_t: np.ndarray
    seg_j: np.ndarray
    duration: np.ndarray
    code: np.ndarray = None


def _scurve(L, v, a, j):
    """Rest-to-rest S-curve over L with |σ̇| ≤ v, |σ̈| ≤ a, |σ⃛| ≤ j (arrays): peak speed, peak
    acceleration, phase durations (S, 7)."""
    v_a = a * a / j                                 # speed at which the acceleration saturates

    def t1(vv):                                      # time to reach vv from rest
        return np.where(vv <= v_a, 2.0 * np.sqrt(vv / j), vv / a + a / j)

    reach = v * t1(v) <= L
    v1 = (L * np.sqrt(j) / 2.0) ** (2.0 / 3.0)
    v2 = 0.5 * a * (-a / j + np.sqrt((a / j) ** 2 + 4.0 * L / a))
    vp = np.where(reach, v, np.where(v1 <= v_a, v1, v2))
    tj = np.where(vp <= v_a, np.sqrt(vp / j), a / j)
    ta = np.maximum(t1(vp) - 2.0 * tj, 0.0)
    tc = np.where(reach, np.maximum(L / np.maximum(vp, 1e-300) - t1(vp), 0.0), 0.0)
    seg = np.stack([tj, ta, tj, tc, tj, ta, tj], axis=1)
    return vp, j * tj, seg


def scurve_spans(machine, pa: PieceArrays, budget: Budget, sigma_start: float,
                 zones=()) -> SCurveSpans:
    """Pick the short exact-stop spans of ``pa`` (at or after ``sigma_start``) that an S-curve
    moves faster than the filtered profile, with their S-curves.

    The filtered profile gives ``Q1 |σ̈|`` only ``α_s A`` and always pays the filter length
    ``T_f``; a short span, slow everywhere, can use almost all of J and A: with the span's
    maxima Q1, Q2, Q3, peak speed v and acceleration a of the S-curve,
    ``Q1 j + 3 Q2 v a + Q3 v³ ≤ SC_FRACTION J``, ``Q1 a + Q2 v² ≤ SC_FRACTION A``,
    ``Q1 v ≤ α_v V`` bound the slide jerk, acceleration and speed (and the finite differences of
    the samples are averages of these). A decision depends on the piece only (not on the window),
    so consecutive windows agree.
    """
    lim = budget.limits
    P = len(pa.length)
    # a span: the straight pieces from one exact stop to the next (collinear blocks joined
    # without a blend are one span), complete within ``pa``
    prev_stop = np.r_[pa.sigma0[0] == 0.0, pa.stop_after[:-1]] if P else np.zeros(0, bool)
    p_first = np.flatnonzero(prev_stop)
    stops = np.flatnonzero(pa.stop_after)
    k = np.searchsorted(stops, p_first)
    complete = k < len(stops)
    p_first, p_last = p_first[complete], stops[k[complete]]
    blends = np.r_[0, np.cumsum(pa.is_blend)]
    ends = pa.sigma0 + pa.length
    ok = ((blends[p_last + 1] - blends[p_first]) == 0) \
        & (ends[p_last] - pa.sigma0[p_first] <= SC_MAX_MM) \
        & (pa.sigma0[p_first] >= sigma_start - 1e-9)
    p_first, p_last = p_first[ok], p_last[ok]
    if not len(p_first):
        z = np.zeros(0, np.int64)
        return SCurveSpans(z, z, np.zeros((0, 7)), np.zeros((0, 7)), np.zeros(0),
                           np.zeros(0, np.int8))
    s0, L = pa.sigma0[p_first], ends[p_last] - pa.sigma0[p_first]
    feed = range_min(pa.feed, p_first, p_last)
    m = np.clip(np.ceil(L / SC_POINT_MM).astype(np.int64) + 1, SC_POINTS, SC_POINTS_MAX)
    first = np.r_[0, np.cumsum(m)[:-1]]
    span = np.repeat(np.arange(len(p_first)), m)
    u = (np.arange(int(m.sum())) - first[span]) / (m[span] - 1.0)
    pts = s0[span] + u * L[span]
    lo, hi = s0[span], (s0 + L)[span]
    d = np.minimum(STENCIL_MM, (hi - lo) / STENCIL_PER_PIECE)
    Q1, Q2, Q3, g = (np.maximum.reduceat(x, first)
                     for x in path_derivatives(machine, pa, pts, lo, hi, d)[:4])
    Q1, Q2, Q3 = Q1 * SC_Q_MARGIN, Q2 * SC_Q_MARGIN, Q3 * SC_Q_MARGIN
    A, J, V = lim.accel_mm_s2 * SC_FRACTION, lim.jerk_mm_s3 * SC_FRACTION, lim.vel_mm_s
    r = zone_scale(s0 + 0.5 * L, list(zones))
    v_feed = np.where(g > ROT_ONLY_G, feed / np.maximum(g, ROT_ONLY_G), feed)
    v_vel, v_curv = ALPHA_V * V / Q1, np.sqrt(0.5 * A / Q2)
    v = np.minimum.reduce([v_feed, v_vel, v_curv]) * r
    a_cap = (A - Q2 * v * v) / Q1 * r * r
    j = J / Q1
    for _ in range(SC_ITERATIONS):                  # give the curvature terms what they use
        vp, ap, seg = _scurve(L, v, a_cap, j)
        j_new = (J - Q3 * vp**3 - 3.0 * Q2 * vp * ap) / Q1
        j = np.minimum(j, j_new)
    vp, ap, seg = _scurve(L, v, a_cap, j * r**3)
    ok = (Q1 * j * r**3 + 3.0 * Q2 * vp * ap + Q3 * vp**3 <= J) & (j > 0.0)
    dur = seg.sum(axis=1)
    # the filtered profile needs at least: its own rest-to-rest time at α_s A, plus T_f
    a_f = ALPHA_S * lim.accel_mm_s2 / Q1
    t_f = np.where(v * v / a_f < L, L / v + v / a_f, 2.0 * np.sqrt(L / a_f)) + budget.filter_s
    keep = ok & (dur < t_f)
    jj = (j * r**3)[keep, None] * np.array([1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])
    code = limiter.sc_code(vp >= limiter.AT_CAP * v, v_feed * r, v_vel * r, v_curv * r)
    if np.any(r < 1.0):
        code = np.where((r < 1.0) & (code != limiter.BLOCK_LENGTH), limiter.JERK, code)
    return SCurveSpans(p_first[keep], p_last[keep], seg[keep], jj, dur[keep],
                       code[keep].astype(np.int8))


def scurve_peak(seg_t: np.ndarray, seg_j: np.ndarray) -> np.ndarray:
    """Peak speed of rest-to-rest S-curves from their phase durations and jerks (S, 7)."""
    j, tj, ta = seg_j[:, 0], seg_t[:, 0], seg_t[:, 1]
    return j * tj * tj + j * tj * ta
