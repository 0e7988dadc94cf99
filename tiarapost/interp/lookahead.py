"""Cartesian mode: feed planning along the path with look-ahead, within per-slide J, a, v limits.

Slides follow ``q(σ(t))`` with ``q = IK(pose(σ))``. With ``Q_k(σ) = max_i |d^k q_i / dσ^k|``:

    |q̇_i| ≤ Q1 σ̇,   |q̈_i| ≤ Q2 σ̇² + Q1 |σ̈|,   |q⃛_i| ≤ Q3 σ̇³ + 3 Q2 σ̇ |σ̈| + Q1 |σ⃛|.

Method (see docs/interpolation_cartesian.md):

1. ``σ̇`` is limited to a cap ``v_cap(σ)`` that keeps ``Q1 σ̇ ≤ α_v V``, ``Q2 σ̇² ≤ α_c A``,
   ``Q3 σ̇³ ≤ β3 J`` and the programmed feed; exact stops have ``v_cap = 0``. ``σ̈`` is limited to
   ``a_path = min(α_s A / Q1, β2 J / (3 Q2 v_cap))`` (so ``3 Q2 σ̇ |σ̈| ≤ β2 J``).
2. An acceleration-limited velocity profile ``v(σ)`` on a node grid (forward and backward passes,
   each a cumulative minimum — vectorised) with ``v = 0`` assumed at the end of the look-ahead
   window, so the machine can always stop within the path it has seen; only nodes farther than a
   stopping distance from the window end are committed.
3. The resulting ``σ(t)`` (piecewise constant ``σ̈``) is smoothed by a moving average of length
   ``T_f = 2 α_s A / (β1 J)`` (in :mod:`.cartesian`): the filtered ``σ⃛ ≤ 2 a_path / T_f``, so
   ``Q1 |σ⃛| ≤ β1 J``; the filtered ``σ̇`` and ``σ̈`` are means over the filter window. Because
   the filter only re-times the path parameter, the tool stays on the path. The window at a point
   σ* spans ``T_f · σ̇_f`` of path, so the caps are *eroded*: every point within
   ``T_f · v_cap(σ*)`` of σ* also gets σ*'s caps (:func:`_cover_min`) — a slow corner slows only
   the little path its own filter window covers.
4. :mod:`.cartesian` differentiates the emitted samples and, where one breaks a limit (the bounds
   above are continuous-time), re-plans with a slow-down zone there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import inverse_slides
from .base import InterpLimits
from . import limiter
from .path import PieceArrays

#: fractions of the slide limits given to each term (sum ≤ 1 leaves margin for discretisation)
ALPHA_V = 0.97   # Q1 σ̇ ≤ α_v V
ALPHA_S = 0.1    # Q1 |σ̈| ≤ α_s A   (small: a short filter erodes less and costs less at
ALPHA_C = 0.8    # Q2 σ̇² ≤ α_c A      every stop; 0.1 was 5 % faster than 0.2 on 3D_Chips)
BETA_1 = 0.55    # Q1 |σ⃛| ≤ β1 J   (sets the filter length T_f = 2 α_s A / (β1 J))
BETA_2 = 0.1     # 3 Q2 σ̇ |σ̈| ≤ β2 J
BETA_3 = 0.3     # Q3 σ̇³ ≤ β3 J
#: optimism on the curvature terms (Q2, Q3): the bounds add all six slides' worst cases, measured
#: peaks stay near 0.4 of the limits; what the sample check still finds is slowed by zones
CAP_GAIN = 1.3
#: node spacing of the velocity profile, mm of path parameter; grid nodes closer than
#: NODE_EPS_MM to a stop are dropped (1 → 0.5 mm: the speed bound of the path-acceleration term
#: follows the profile more closely; 3D_Chips 106.29 → 103.57 s, 0.25 mm 102.33 s; the other
#: CAM programs ≤ 0.1 % faster, the examples unchanged, CPU within noise)
NODE_MM = 0.5
NODE_EPS_MM = 1e-6
#: extra nodes this far (mm of σ) before and after each exact stop: the cells near a stop are
#: short, so their speed bound (and with it the path acceleration) follows the speed there
STOP_NODES_MM = np.array([0.02, 0.05, 0.1, 0.2, 0.4])
#: points per corner blend at which the path derivatives are sampled
BLEND_POINTS = 7
#: finite-difference step for q', q'', q''' (mm of σ), and at least this many steps per piece
STENCIL_MM = 0.005
STENCIL_PER_PIECE = 8.0
#: tool-tip speed factor |dG/dσ| below which a piece is a pure reorientation
ROT_ONLY_G = 1e-6
#: Q values are floored at this to avoid division by zero, 1/mm^k
Q_FLOOR = 1e-12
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
#: rest at an exact stop between two S-curve spans, samples (velocity exactly 0 at one sample)
SC_REST_SAMPLES = 3
#: rest at the program end after an S-curve span, samples (the last samples then have v = a = j
#: = 0 exactly, like the first)
END_REST_SAMPLES = 4
#: node matching tolerance for S-curve span ends, mm
SC_EPS_MM = 1e-9


@dataclass(frozen=True)
class Budget:
    """Path-level limits derived from the slide limits, and the smoothing filter.

    Attributes
    ----------
    limits : InterpLimits
    filter_samples : int
        Moving-average length ``n_f`` (samples); ``T_f = n_f T_s``.
    """

    limits: InterpLimits
    filter_samples: int

    @classmethod
    def from_limits(cls, limits: InterpLimits) -> "Budget":
        t_f = 2.0 * ALPHA_S * limits.accel_mm_s2 / (BETA_1 * limits.jerk_mm_s3)
        return cls(limits, max(1, int(np.ceil(t_f / limits.sample_period_s))))

    @property
    def filter_s(self) -> float:
        return self.filter_samples * self.limits.sample_period_s


@dataclass(frozen=True)
class WindowPlan:
    """Committed part of a window's velocity profile.

    ``sigma`` (M+1,) nodes, ``v`` (M+1,) path speed at the nodes; ``rest_s`` (M+1,) rest after a
    node (exact stops and dwells), ``rest_block``/``rest_line`` (M+1,) the dwell's block (−1 if
    none); ``inconsistent`` True if the start speed exceeded what this window allowed.
    """

    sigma: np.ndarray
    v: np.ndarray
    rest_s: np.ndarray
    rest_block: np.ndarray
    rest_line: np.ndarray
    final: bool
    inconsistent: bool
    split: int
    sc_cell: np.ndarray = None
    sc: "SCurveSpans" = None
    limits: tuple = None


def _range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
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


def _derivatives(machine, pa: PieceArrays, sigma: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 d: np.ndarray):
    """Q1, Q2, Q3 (max over slides of |d^k q / dσ^k|), |dG/dσ| and the piece at ``sigma`` (N,)
    by 5-point stencils of step ``d`` (N,) kept inside [lo, hi] (N,)."""
    c = np.clip(sigma, lo + 2 * d, hi - 2 * d)
    offs = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    pts = (c[None, :] + offs[:, None] * d[None, :]).ravel()
    G, n, idx = pa.pose(pts)
    q = inverse_slides(machine, G, n).reshape(5, len(sigma), 6)
    Gs = G.reshape(5, len(sigma), 3)
    dd = d[:, None]
    q1 = (-q[4] + 8 * q[3] - 8 * q[1] + q[0]) / (12 * dd)
    q2 = (-q[4] + 16 * q[3] - 30 * q[2] + 16 * q[1] - q[0]) / (12 * dd**2)
    q3 = (q[4] - 2 * q[3] + 2 * q[1] - q[0]) / (2 * dd**3)
    g = np.linalg.norm((-Gs[4] + 8 * Gs[3] - 8 * Gs[1] + Gs[0]) / (12 * dd), axis=1)
    Q1 = np.maximum(np.max(np.abs(q1), axis=1), Q_FLOOR)
    Q2 = np.maximum(np.max(np.abs(q2), axis=1), Q_FLOOR)
    Q3 = np.maximum(np.max(np.abs(q3), axis=1), Q_FLOOR)
    return Q1, Q2, Q3, g, idx.reshape(5, -1)[2]


def path_caps(machine, pa: PieceArrays, budget: Budget, sigma: np.ndarray,
              stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw speed cap ``v_cap`` (mm/s of σ), the path acceleration terms ``a1 = α_s A / Q1`` and
    ``c2`` (``a_path = min(a1, c2 / σ̇)`` keeps ``3 Q2 σ̇ σ̈ ≤ β2 J``) and the cap's source
    (:func:`.limiter.cap_code`) at points ``sigma``.

    Derivatives of q by a 5-point stencil kept inside the stop-to-stop segment of each point (a
    stop is where q' may jump). ``stops`` sorted (S,) includes both ends of the window's path.
    """
    lim = budget.limits
    seg = np.clip(np.searchsorted(stops, sigma, side="right") - 1, 0, len(stops) - 2)
    lo, hi = stops[seg], stops[seg + 1]
    # the step resolves the piece it is in and its neighbours (blends can be µm long)
    pid = np.clip(np.searchsorted(pa.sigma0, sigma, side="right") - 1, 0, len(pa.length) - 1)
    near = np.minimum.reduce([pa.length[pid], pa.length[np.maximum(pid - 1, 0)],
                              pa.length[np.minimum(pid + 1, len(pa.length) - 1)]])
    d = np.minimum.reduce([np.full(len(sigma), STENCIL_MM), (hi - lo) / 6.0,
                           near / STENCIL_PER_PIECE])
    Q1, Q2, Q3, g, idx = _derivatives(machine, pa, sigma, lo, hi, d)
    feed = pa.feed[idx]
    A, J, V = lim.accel_mm_s2, lim.jerk_mm_s3, lim.vel_mm_s
    k = CAP_GAIN
    v_dyn = np.minimum.reduce([ALPHA_V * V / Q1, k * np.sqrt(ALPHA_C * A / Q2),
                               k * np.cbrt(BETA_3 * J / Q3)])
    v_feed = np.where(g > ROT_ONLY_G, feed / np.maximum(g, ROT_ONLY_G), feed)
    v = np.minimum(v_feed, v_dyn)
    code = limiter.cap_code(v_feed, ALPHA_V * V / Q1, v_dyn)
    return v, ALPHA_S * A / Q1, k * k * BETA_2 * J / (3.0 * Q2), code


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
    feed = _range_min(pa.feed, p_first, p_last)
    m = np.clip(np.ceil(L / SC_POINT_MM).astype(np.int64) + 1, SC_POINTS, SC_POINTS_MAX)
    first = np.r_[0, np.cumsum(m)[:-1]]
    span = np.repeat(np.arange(len(p_first)), m)
    u = (np.arange(int(m.sum())) - first[span]) / (m[span] - 1.0)
    pts = s0[span] + u * L[span]
    lo, hi = s0[span], (s0 + L)[span]
    d = np.minimum(STENCIL_MM, (hi - lo) / STENCIL_PER_PIECE)
    Q1, Q2, Q3, g = (np.maximum.reduceat(x, first)
                     for x in _derivatives(machine, pa, pts, lo, hi, d)[:4])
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


def _cover_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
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


def zone_scale(sigma: np.ndarray, zones: list[tuple[float, float, float]]) -> np.ndarray:
    """Speed scale (≤ 1) at ``sigma`` from slow-down zones ``(lo, hi, scale)`` found by the
    sample check of :mod:`.cartesian`."""
    out = np.ones(len(sigma))
    for lo, hi, r in zones:
        sel = (sigma >= lo) & (sigma <= hi)
        out[sel] = np.minimum(out[sel], r)
    return out


def plan_window(machine, pa: PieceArrays, budget: Budget, sigma_start: float, v_start: float,
                final: bool, zones: list[tuple[float, float, float]] = ()) -> WindowPlan | None:
    """Velocity profile from ``sigma_start`` (speed ``v_start``) to the end of ``pa``.

    Returns the committed part, or ``None`` when the window is too short to commit anything (the
    caller adds pieces and asks again). ``plan.split`` is the node up to which the caller may
    emit samples (a stopping distance before the committed end, so that the next window can still
    slow down for anything its sample check finds after the committed end).
    """
    sigma_end = pa.end
    ends = pa.sigma0 + pa.length
    stop_sel = pa.stop_after & (ends > sigma_start + 1e-12)
    stop_sig = ends[stop_sel]
    v_hi = float(np.max(pa.feed)) * 1.25
    t_f = budget.filter_s
    back_mm = t_f * v_hi + 2.0 * NODE_MM
    grid = np.arange(np.ceil(sigma_start / NODE_MM) * NODE_MM, sigma_end, NODE_MM)
    near = (stop_sig[:, None] + np.r_[-STOP_NODES_MM, STOP_NODES_MM][None, :]).ravel()
    near = near[(near > sigma_start) & (near < sigma_end)]
    nodes = np.unique(np.concatenate([[sigma_start], grid, near, stop_sig, [sigma_end]]))
    # grid nodes a round-off away from a stop (σ sums of 1 mm pieces) would make empty cells
    keep_at = np.unique(np.concatenate([[sigma_start], stop_sig, [sigma_end]]))
    k = np.clip(np.searchsorted(keep_at, nodes), 1, len(keep_at) - 1)
    gap = np.minimum(np.abs(nodes - keep_at[k - 1]), np.abs(keep_at[k] - nodes)) \
        if len(keep_at) > 1 else np.zeros(len(nodes))
    nodes = nodes[(gap == 0.0) | (gap > NODE_EPS_MM)]
    # short exact-stop spans moved by an S-curve: one cell from stop to stop
    sc = scurve_spans(machine, pa, budget, sigma_start, zones)
    sc_hi = ends[sc.last]
    sc_lo = np.where(sc.first > 0, ends[np.maximum(sc.first - 1, 0)], pa.sigma0[sc.first])
    if len(sc.first):
        k = np.searchsorted(sc_lo, nodes, side="right") - 1
        kk = np.maximum(k, 0)
        inside = (k >= 0) & (nodes > sc_lo[kk] + SC_EPS_MM) & (nodes < sc_hi[kk] - SC_EPS_MM)
        nodes = nodes[~inside]
    zero = np.isin(nodes, stop_sig)
    zero[0] |= v_start == 0.0
    zero[-1] = True
    sc_cell = _sc_cells(nodes, sc_lo, sc_hi)
    # a cell between two rests needs an interior node (unless an S-curve moves it)
    both = zero[:-1] & zero[1:] & (sc_cell < 0)
    if np.any(both):
        nodes = np.unique(np.concatenate([nodes, 0.5 * (nodes[:-1] + nodes[1:])[both]]))
        sc_cell = _sc_cells(nodes, sc_lo, sc_hi)
    is_stop = np.isin(nodes, stop_sig)
    # points where the caps are sampled: nodes, blend interiors, and the path behind the start
    # (corner blends at BLEND_POINTS; the smooth pieces of a chain, whose curvature varies
    # slowly, at their midpoint)
    blend = pa.is_blend & (pa.block != pa.block2)
    smooth = pa.is_blend & (pa.block == pa.block2)
    u = np.linspace(0.0, 1.0, BLEND_POINTS)[1:-1]
    bl = np.r_[(pa.sigma0[blend, None] + u[None, :] * pa.length[blend, None]).ravel(),
               pa.sigma0[smooth] + 0.5 * pa.length[smooth]]
    lo_path = float(pa.sigma0[0])
    back = np.arange(np.floor((sigma_start - back_mm) / NODE_MM) * NODE_MM, sigma_start, NODE_MM)
    fine = np.unique(np.concatenate([nodes, bl[bl >= sigma_start - back_mm], back]))
    fine = fine[(fine >= lo_path) & (fine <= sigma_end)]
    seg_stops = np.unique(np.concatenate([[lo_path], ends[pa.stop_after], [sigma_end]]))
    v_raw, a1_raw, c2_raw, raw_code = path_caps(machine, pa, budget, fine, seg_stops)
    r = zone_scale(fine, list(zones))
    v_raw = np.minimum(v_raw * r, v_hi)
    a1_raw = a1_raw * r * r
    c2_raw = c2_raw * r**3
    a_raw = np.minimum(a1_raw, c2_raw / v_raw)
    # erosion for the moving-average filter (module docstring): the filter window at a point
    # σ* spans exactly T_f · (filtered speed) of path around it; so every point within
    # T_f · v_raw(σ*) of σ* gets σ*'s caps (self-consistent: the speed there is ≤ v_raw(σ*))
    radius = t_f * v_raw
    g_lo = np.searchsorted(fine, fine - radius, side="left")
    g_hi = np.searchsorted(fine, fine + radius, side="right") - 1
    v_fine = _cover_min(v_raw, g_lo, g_hi)
    a_fine = _cover_min(a_raw, g_lo, g_hi)
    # a cell takes the minimum over the fine points inside it (both end nodes included)
    node_i = np.searchsorted(fine, nodes)
    v_cell = _range_min(v_fine, node_i[:-1], node_i[1:])
    raw_cell, src_cell = limiter.cell_codes(_range_min, v_raw, raw_code, node_i[:-1], node_i[1:])
    a_cell = _range_min(a_fine, node_i[:-1], node_i[1:])
    cap = np.minimum(np.r_[v_cell[0], v_cell], np.r_[v_cell, v_cell[-1]])
    cap[is_stop] = 0.0
    cap_open = cap.copy()
    cap[-1] = 0.0
    cap[0] = cap_open[0] = v_start
    h = np.diff(nodes)
    # the 3 Q2 σ̇ σ̈ term at the speed the profile can have, not at its cap: near a stop the
    # speed is far below the cap. Any profile here is below v_ub, the profile with the a1 term
    # alone (and no stop at the window end); within the filter window of a cell it is below
    # v_ub + a1 T_f. So a = c2 / that keeps the term (3D_Chips: its stops were approached at
    # 400 mm/s² where a1 allowed 1000–2500)
    a1_cell = _range_min(_cover_min(a1_raw, g_lo, g_hi), node_i[:-1], node_i[1:])
    c2_cell = _range_min(_cover_min(c2_raw, g_lo, g_hi), node_i[:-1], node_i[1:])
    a1_max = -_range_min(-a1_raw, node_i[:-1], node_i[1:])
    A1 = np.r_[0.0, np.cumsum(2.0 * a1_cell * h)]
    B1 = A1[-1] - A1
    v_ub = np.sqrt(np.maximum(np.minimum(
        A1 + np.minimum.accumulate(cap_open**2 - A1),
        B1 + np.minimum.accumulate((cap_open**2 - B1)[::-1])[::-1]), 0.0))
    v_ref = np.maximum(v_ub[:-1], v_ub[1:]) + a1_max * t_f
    a_cell = np.maximum(a_cell, np.minimum(a1_cell, c2_cell / np.maximum(v_ref, 1e-300)))
    A = np.r_[0.0, np.cumsum(2.0 * a_cell * h)]
    fwd = A + np.minimum.accumulate(cap**2 - A)
    B = A[-1] - A

    def backward(c):
        return B + np.minimum.accumulate((c**2 - B)[::-1])[::-1]

    bwd = backward(cap)
    w = np.minimum(fwd, bwd)
    inconsistent = bool(bwd[0] < v_start**2 * (1.0 - 1e-9) - 1e-12)
    w[0] = v_start**2
    v = np.sqrt(np.maximum(w, 0.0))
    if final:
        c = split = len(nodes) - 1
    else:
        # commit only where the assumed stop at the window end does not reach back
        free = np.minimum(fwd, backward(cap_open))
        free[0] = v_start**2
        differs = np.flatnonzero(w < free * (1.0 - 1e-12) - 1e-12)
        first = int(differs[0]) if len(differs) else len(nodes) - 1
        margin = t_f * v_hi + 2.0 * NODE_MM
        c = int(np.searchsorted(nodes, nodes[first] - margin, side="right")) - 1
        # straight pieces after the last stop may join the pieces still to come into one
        # S-curve span: commit nothing of them before their span is complete
        tail = np.flatnonzero(pa.stop_after)
        t0 = int(tail[-1]) + 1 if len(tail) else 0
        if t0 < len(pa) and not pa.is_blend[t0:].any() and (t0 > 0 or pa.sigma0[0] == 0.0):
            at = ends[t0 - 1] if t0 > 0 else pa.sigma0[0]
            c = min(c, int(np.searchsorted(nodes, at + SC_EPS_MM, side="right")) - 1)
        stop_d = v[:c + 1] ** 2 / (2.0 * a_cell[:c + 1].clip(1e-300)) if c >= 0 else v[:0]
        E = (float(np.max(stop_d)) if len(stop_d) else 0.0) + margin
        split = int(np.searchsorted(nodes, nodes[max(c, 0)] - E, side="right")) - 1
        if c <= 0 or split <= 0:
            return None
    # an exact stop between two S-curve spans rests SC_REST_SAMPLES; next to a filtered span the
    # filter must settle (its history constant) before the other kind starts: T_f + 2 T_s
    T = budget.limits.sample_period_s
    sc_prev = np.r_[False, sc_cell >= 0]
    sc_next = np.r_[sc_cell >= 0, False]       # (the program end: the filter settles)
    node_rest = np.where(sc_prev & sc_next, SC_REST_SAMPLES * T, budget.filter_s + 2.0 * T)
    if final and sc_prev[-1]:                  # the program ends after an S-curve: no filter
        node_rest[-1] = END_REST_SAMPLES * T   # to settle, the last sample is at rest
    nodes, v, is_stop = nodes[:c + 1], v[:c + 1], is_stop[:c + 1]
    rest = np.zeros(c + 1)
    rblock = np.full(c + 1, -1, np.int64)
    rline = np.full(c + 1, -1, np.int64)
    where = np.flatnonzero(is_stop | (np.arange(c + 1) == c) & final)
    pid = np.searchsorted(ends, nodes[where] - 1e-12, side="left")
    pid = np.clip(pid, 0, len(ends) - 1)
    rest[where] = node_rest[where] + pa.rest_s[pid]
    rblock[where], rline[where] = pa.dwell_block[pid], pa.dwell_line[pid]
    rec = _limit_records(pa, nodes, v, v_cell[:c], raw_cell[:c], src_cell[:c], zones,
                         sc_cell[:c], sc, split)
    return WindowPlan(nodes, v, rest, rblock, rline, final, inconsistent, split, sc_cell[:c], sc,
                      rec)


def _limit_records(pa: PieceArrays, nodes, v, v_cell, raw_cell, src_cell, zones, sc_cell, sc,
                   split):
    """``(block, speed / feed, code)`` of the nodes and S-curve spans before ``split``
    (:mod:`.limiter`)."""
    M = len(v_cell)
    if M == 0:
        z = np.zeros(0)
        return z.astype(np.int64), z, z.astype(np.int8)
    mid = 0.5 * (nodes[:-1] + nodes[1:])
    pid_c = np.clip(np.searchsorted(pa.sigma0, mid, side="right") - 1, 0, len(pa) - 1)
    blend_cell = pa.is_blend[pid_c] & (pa.block[pid_c] != pa.block2[pid_c])
    zoned = zone_scale(mid, list(zones)) < 1.0
    code = limiter.node_codes(v, v_cell, raw_cell, src_cell, zoned, blend_cell)
    n = M + 1 if split >= M else split          # nodes emitted by this window
    filt = np.r_[sc_cell < 0, True] & np.r_[True, sc_cell < 0]   # not inside an S-curve span
    sel = np.flatnonzero(filt[:n])
    pid = np.clip(np.searchsorted(pa.sigma0, nodes[sel], side="right") - 1, 0, len(pa) - 1)
    u = (nodes[sel] - pa.sigma0[pid]) / pa.length[pid]
    blk = np.where(pa.is_blend[pid] & (u >= 0.5), pa.block2[pid], pa.block[pid])
    ratio = v[sel] / pa.feed[pid]
    cells = np.flatnonzero(sc_cell[:split] >= 0)
    span = sc_cell[cells]
    sc_pid = sc.first[span]
    vpk = _scurve_peak(sc.seg_t[span], sc.seg_j[span])
    return (np.r_[blk, pa.block[sc_pid]].astype(np.int64), np.r_[ratio, vpk / pa.feed[sc_pid]],
            np.r_[code[sel], sc.code[span]].astype(np.int8))


def _scurve_peak(seg_t: np.ndarray, seg_j: np.ndarray) -> np.ndarray:
    """Peak speed of rest-to-rest S-curves from their phase durations and jerks (S, 7)."""
    j, tj, ta = seg_j[:, 0], seg_t[:, 0], seg_t[:, 1]
    return j * tj * tj + j * tj * ta


def _sc_cells(nodes: np.ndarray, sc_lo: np.ndarray, sc_hi: np.ndarray) -> np.ndarray:
    """Per cell (M,): the S-curve span it is (index into the spans), or −1."""
    out = np.full(len(nodes) - 1, -1, np.int64)
    if len(sc_lo) and len(nodes) > 1:
        k = np.clip(np.searchsorted(sc_lo, nodes[:-1] + SC_EPS_MM, side="right") - 1, 0,
                    len(sc_lo) - 1)
        hit = (np.abs(nodes[:-1] - sc_lo[k]) <= SC_EPS_MM) & (np.abs(nodes[1:] - sc_hi[k])
                                                             <= SC_EPS_MM)
        out[hit] = k[hit]
    return out
