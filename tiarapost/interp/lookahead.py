"""Cartesian mode: feed planning along the path with look-ahead, within per-slide J, a, v limits.

Slides follow ``q(σ(t))`` with ``q = IK(pose(σ))``. With ``Q_k(σ) = max_i |d^k q_i / dσ^k|``:

    |q̇_i| ≤ Q1 σ̇,   |q̈_i| ≤ Q2 σ̇² + Q1 |σ̈|,   |q⃛_i| ≤ Q3 σ̇³ + 3 Q2 σ̇ |σ̈| + Q1 |σ⃛|.

Method (see docs/interpolation_cartesian.md):

1. ``σ̇`` is limited to a cap ``v_cap(σ)`` that keeps ``Q1 σ̇ ≤ α_v V``, ``Q2 σ̇² ≤ α_c A``,
   ``Q3 σ̇³ ≤ β3 J`` and the programmed feed; exact stops have ``v_cap = 0``. ``σ̈`` is limited to
   ``a_path = min(α_s A / Q1, β2 J / (3 Q2 v_cap))`` (so ``3 Q2 σ̇ |σ̈| ≤ β2 J``). The budget
   and the caps are :mod:`.caps`; short exact-stop spans that an unfiltered S-curve moves faster
   are :mod:`.spans`.
2. An acceleration-limited velocity profile ``v(σ)`` on a node grid (forward and backward passes,
   each a cumulative minimum — vectorised) with ``v = 0`` assumed at the end of the look-ahead
   window, so the machine can always stop within the path it has seen; only nodes farther than a
   stopping distance from the window end are committed.
3. The resulting ``σ(t)`` (piecewise constant ``σ̈``) is smoothed by a moving average of length
   ``T_f = 2 α_s A / (β1 J)`` (in :mod:`.cartesian`): the filtered ``σ⃛ ≤ 2 a_path / T_f``, so
   ``Q1 |σ⃛| ≤ β1 J``; the filtered ``σ̇`` and ``σ̈`` are means over the filter window. Because
   the filter only re-times the path parameter, the tool stays on the path. The window at a point
   σ* spans ``T_f · σ̇_f`` of path, so the caps are *eroded*: every point within
   ``T_f · v_cap(σ*)`` of σ* also gets σ*'s caps (:func:`._ranges.cover_min`) — a slow corner slows only
   the little path its own filter window covers.
4. :mod:`.cartesian` differentiates the emitted samples and, where one breaks a limit (the bounds
   above are continuous-time), re-plans with a slow-down zone there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limiter
from ._ranges import cover_min, range_min
from .caps import Budget, path_caps, zone_scale
from .pieces import PieceArrays
from .spans import SCurveSpans, scurve_peak, scurve_spans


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
#: rest at an exact stop between two S-curve spans, samples (velocity exactly 0 at one sample)
SC_REST_SAMPLES = 3
#: rest at the program end after an S-curve span, samples (the last samples then have v = a = j
#: = 0 exactly, like the first)
END_REST_SAMPLES = 4
#: node matching tolerance for S-curve span ends, mm
SC_EPS_MM = 1e-9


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
    near = (stop_sig[:, None] + np.concatenate([-STOP_NODES_MM, STOP_NODES_MM])[None, :]).ravel()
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
    bl = np.concatenate([(pa.sigma0[blend, None] + u[None, :] * pa.length[blend, None]).ravel(),
                         pa.sigma0[smooth] + 0.5 * pa.length[smooth]])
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
    covered = cover_min(np.stack([v_raw, a_raw, a1_raw, c2_raw]), g_lo, g_hi)
    # a cell takes the minimum over the fine points inside it (both end nodes included):
    # v, a, the a1 and c2 terms after erosion, and −a1 before it (its maximum)
    node_i = np.searchsorted(fine, nodes)
    v_cell, a_cell, a1_cell, c2_cell, a1_neg = range_min(
        np.concatenate([covered, -a1_raw[None]]), node_i[:-1], node_i[1:])
    raw_cell, src_cell = limiter.cell_codes(range_min, v_raw, raw_code, node_i[:-1], node_i[1:])
    cap = np.minimum(np.concatenate([v_cell[:1], v_cell]), np.concatenate([v_cell, v_cell[-1:]]))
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
    a1_max = -a1_neg
    A1 = np.concatenate([[0.0], np.cumsum(2.0 * a1_cell * h)])
    B1 = A1[-1] - A1
    v_ub = np.sqrt(np.maximum(np.minimum(
        A1 + np.minimum.accumulate(cap_open**2 - A1),
        B1 + np.minimum.accumulate((cap_open**2 - B1)[::-1])[::-1]), 0.0))
    v_ref = np.maximum(v_ub[:-1], v_ub[1:]) + a1_max * t_f
    a_cell = np.maximum(a_cell, np.minimum(a1_cell, c2_cell / np.maximum(v_ref, 1e-300)))
    A = np.concatenate([[0.0], np.cumsum(2.0 * a_cell * h)])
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
    sc_prev = np.concatenate([[False], sc_cell >= 0])
    sc_next = np.concatenate([sc_cell >= 0, [False]])       # (the program end: the filter settles)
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
    # not inside an S-curve span
    filt = np.concatenate([sc_cell < 0, [True]]) & np.concatenate([[True], sc_cell < 0])
    sel = np.flatnonzero(filt[:n])
    pid = np.clip(np.searchsorted(pa.sigma0, nodes[sel], side="right") - 1, 0, len(pa) - 1)
    u = (nodes[sel] - pa.sigma0[pid]) / pa.length[pid]
    blk = np.where(pa.is_blend[pid] & (u >= 0.5), pa.block2[pid], pa.block[pid])
    ratio = v[sel] / pa.feed[pid]
    cells = np.flatnonzero(sc_cell[:split] >= 0)
    span = sc_cell[cells]
    sc_pid = sc.first[span]
    vpk = scurve_peak(sc.seg_t[span], sc.seg_j[span])
    return (np.concatenate([blk, pa.block[sc_pid]]).astype(np.int64),
            np.concatenate([ratio, vpk / pa.feed[sc_pid]]),
            np.concatenate([code[sel], sc.code[span]]).astype(np.int8))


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
