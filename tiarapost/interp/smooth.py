"""Cartesian mode: what a G64 junction becomes — a smooth curve through short-block chains, a
corner blend, or an exact stop where stopping is faster than rounding the corner.

**Chains of short blocks** (CAM polylines sampling a smooth curve, chord chains of arcs) are
replaced by a curvature-continuous (G2) curve through their vertices: at each *smooth* junction
the 6-D pose (tool tip and tool axis) gets a first and second derivative in the path parameter
σ from the parabola through the vertex and its two neighbours (chord-length parametrised; the
tool-tip tangent normalised to unit length, its curvature vector made normal to it), and every
block between two smooth junctions becomes one quintic Hermite piece — position, tangent and
curvature continuous at every vertex, so the slide velocities and accelerations are continuous
and the curvature varies smoothly instead of pulsing at each vertex as corner blends do. A block
with one smooth end has a half-block transition from its straight line (curvature 0) to the
vertex's data. Every such piece is checked at construction: its tool tip, sampled at
``CHECK_POINTS``, stays within ``CHECK_FRACTION`` of the junction tolerance from the block's own
programmed segment (so within the tolerance of the polyline); a junction whose transitions fail
becomes a corner blend, as does the end of a block whose whole-block piece fails.

**Sharp corners** keep the corner blend of :mod:`.path`, unless stopping there is faster: the
blend's peak curvature ``κ ≈ c(θ) θ / d`` caps its speed (centripetal acceleration and jerk), and
slowing to that speed at the filtered profile's path acceleration costs more than a rest-to-rest
stop with the full a_peak and J_peak (``corner_stops``). A 1 µm blend of a 90° corner at
235 mm/s would be crossed at ≈ 3 mm/s; a stop costs ≈ 48 ms, the blend ≈ 115 ms.
"""
from __future__ import annotations

import numpy as np

from ._tol import CONTINUITY_MM, ZERO_LENGTH_MM, ZERO_TILT_RAD

#: junctions turning more than this (rad) are corners, not samples of a smooth curve
SMOOTH_MAX_TURN_RAD = 0.35
#: blocks longer than this (mm) are not part of a smooth chain (a long line stays a line)
SMOOTH_MAX_MM = 20.0
#: adjoining blocks whose lengths differ by more than this factor are not smoothed together
#: (4 → 16: LinuxCNC 3D_Chips 135.5 → 128.3 s, its 0.004–0.7 mm CAM chords; no change on the
#: other CAM programs and examples; 25 was no faster)
SMOOTH_MAX_RATIO = 16.0
#: a smooth piece keeps its tool tip within this fraction of the tolerance of its block,
#: checked at this many points per piece
CHECK_FRACTION = 0.8
CHECK_POINTS = 17
#: peak curvature · d / θ and peak |dκ/ds| · d² / θ of a corner blend (quintic, control points
#: at ±0.2 d, ±0.6 d, ±d), measured at these turn angles θ (rad)
_TURN = np.array([0.0, 0.5, 1.0, 1.57, 2.5, np.pi])
_KAPPA = np.array([0.75, 0.79, 0.93, 1.35, 5.7, 50.0])
_DKAPPA = np.array([1.5, 1.44, 1.26, 2.66, 65.0, 1000.0])
#: the corner-speed estimate uses these fractions of A and J (about the planner's curvature
#: terms), and this path acceleration for slowing down to it — estimates for a decision, tuned
#: on the zigzag, random-move and rectangle programs (docs/interpolation.md)
CORNER_ACCEL_FRACTION = 0.7 * 1.3**2
CORNER_JERK_FRACTION = 0.3 * 1.3**3
CORNER_PATH_ACCEL_FRACTION = 0.2
#: a blend slower than this fraction of the S-curve speed on its shorter block is a stop (1.0:
#: 3–6 % faster than 0.7 on random sharp moves, equal elsewhere; 0.5 and 0.3 were slower)
CORNER_KEEP_FRACTION = 1.0

#: vertex relocation (CAM chord noise): each interior vertex of a smooth chain moves to a local
#: weighted least-squares polynomial of this degree in arc length through the chain's vertices
#: within this arc length (mm) and this many blocks on each side, by at most this fraction of the
#: junction tolerance (3D_Chips, P0.1: 128.1 → 121.8 s; other CAM programs unchanged)
RELOC_DEGREE = 3
RELOC_WINDOW_MM = 2.0
RELOC_CONTEXT = 8
RELOC_FRACTION = 0.3
#: weight floor of the first point beyond the window (a chain end or a far vertex)
RELOC_WEIGHT_FLOOR = 1e-3
#: a G64 block shorter than this fraction of its tolerance, between two G64 tool-tip moves, is
#: collapsed to a vertex at its midpoint (CAM chords of a few µm next to a corner made corner
#: blends of a few µm and stops)
COLLAPSE_FRACTION = 0.5

_U = np.linspace(0.0, 1.0, CHECK_POINTS)
_BERN = np.stack([np.array([1, 5, 10, 10, 5, 1])[i] * _U**i * (1 - _U)**(5 - i)
                  for i in range(6)], axis=1)                       # (CHECK_POINTS, 6)


def corner_stops(theta: np.ndarray, d: np.ndarray, feed: np.ndarray, length: np.ndarray,
                 limits) -> np.ndarray:
    """Which corners (turn ``theta`` rad, blend half-length ``d`` mm, feed mm/s, shorter
    adjoining block ``length`` mm) are better stopped at than blended (estimates in tool space,
    slide ≈ tool motion).

    A blend is kept only if its speed is at least ``CORNER_KEEP_FRACTION`` of what a
    rest-to-rest S-curve reaches on the shorter block, and slowing to it costs less than a stop:
    the filtered profile's path acceleration near a slow blend is small (its ``3 Q2 σ̇ σ̈`` term),
    so a slow blend costs far more than the estimate, a stop (S-curve spans) only its ramps.
    """
    if limits is None:
        return np.zeros(len(theta), bool)
    A, J = limits.accel_mm_s2, limits.jerk_mm_s3
    dd = np.maximum(d, 1e-100)
    kappa = np.interp(theta, _TURN, _KAPPA) * theta / dd
    dkappa = np.interp(theta, _TURN, _DKAPPA) * theta / dd**2
    v_b = np.minimum.reduce([feed, np.sqrt(CORNER_ACCEL_FRACTION * A / np.maximum(kappa, 1e-300)),
                             np.cbrt(CORNER_JERK_FRACTION * J / np.maximum(dkappa, 1e-300))])
    blend_cost = (feed - v_b) ** 2 / (CORNER_PATH_ACCEL_FRACTION * A * feed)
    stop_cost = np.where(feed > A * A / J, feed / A + A / J, 2.0 * np.sqrt(feed / J))
    v1 = (length * np.sqrt(J) / 2.0) ** (2.0 / 3.0)
    v2 = 0.5 * A * (-A / J + np.sqrt((A / J) ** 2 + 4.0 * length / A))
    v_reach = np.minimum(feed, np.where(v1 <= A * A / J, v1, v2))
    return (stop_cost < blend_cost) | (v_b < CORNER_KEEP_FRACTION * v_reach)


def move_vertices(G, nn, kind_ok, blend_ok, tol, passed):
    """Tool-tip ends (K, 2, 3) of the blocks ``G`` (tool axes ``nn`` (K, 2, 3); ``kind_ok``: a
    linear or arc move, ``blend_ok``: G64 with no program stop; ``tol`` (K,) the tolerance)
    with tiny blocks collapsed and the vertices at the ends of the ``passed`` blocks relocated
    (:func:`relocate_vertices`), and how far each block's ends moved (K,) at most."""
    K = len(G)
    Gn = G.copy()
    # tiny blocks inside a G64 tool-tip chain become a vertex at their midpoint (the block
    # has no motion left; its neighbours move by half its length at most)
    dG = G[:, 1] - G[:, 0]
    L = np.sqrt(np.einsum("ni,ni->n", dG, dG))
    dn = nn[:, 1] - nn[:, 0]
    tiny = kind_ok & (L > ZERO_LENGTH_MM) & (L <= COLLAPSE_FRACTION * tol) \
        & (np.einsum("ni,ni->n", dn, dn) < ZERO_TILT_RAD**2)
    inner = np.zeros(K, bool)
    if K > 2:
        gp = G[1:-1, 0] - G[:-2, 1]
        gn = G[2:, 0] - G[1:-1, 1]
        inner[1:-1] = kind_ok[:-2] & kind_ok[2:] & blend_ok[:-2] & blend_ok[1:-1] \
            & (np.einsum("ni,ni->n", gp, gp) < CONTINUITY_MM**2) \
            & (np.einsum("ni,ni->n", gn, gn) < CONTINUITY_MM**2)
    tiny &= inner
    col = tiny & ~np.concatenate([[False], tiny[:-1]]) \
        & ~np.concatenate([tiny[1:], [False]])
    ci = np.flatnonzero(col)
    if len(ci):
        mid = 0.5 * (G[ci, 0] + G[ci, 1])
        Gn[ci, 0] = Gn[ci, 1] = Gn[ci - 1, 1] = Gn[ci + 1, 0] = mid
    # smooth chains: relocate their vertices (over the blocks left)
    keep = np.flatnonzero(~col)
    Gc = Gn[keep]
    tj = tol[keep][:-1]
    ok, Lc = chainable(kind_ok[keep], blend_ok[keep], Gc[:, 0], Gc[:, 1], tj)
    # vertices at the start and end of the blocks passed (junction j: blocks j, j+1)
    pk = passed[keep]
    sel = np.flatnonzero(ok & (pk[:-1] | pk[1:]))
    if len(sel):
        V, _ = relocate_vertices(Gc[:, 0], Gc[:, 1], ok, Lc, tj, sel)
        Gc[sel, 1] = V
        Gc[sel + 1, 0] = V
        Gn[keep] = Gc
    moved = Gn - G
    return Gn, np.sqrt(np.einsum("nei,nei->ne", moved, moved)).max(axis=1)


def chainable(kind_ok, blend_ok, G0, G1, tol):
    """Junctions (K−1,) between blocks k and k+1 (arrays (K,) and (K, 3)) that may be smoothed
    and their vertex relocated: both G64 tool-tip moves, joined, within the smooth-chain limits
    (turn, length, length ratio)."""
    dG = G1 - G0
    L = np.sqrt(np.einsum("ni,ni->n", dG, dG))
    La, Lb = L[:-1], L[1:]
    gap = G1[:-1] - G0[1:]
    t = dG / np.where(L > 0.0, L, 1.0)[:, None]
    cos = np.clip(np.einsum("ni,ni->n", t[:-1], t[1:]), -1.0, 1.0)
    return (kind_ok[:-1] & kind_ok[1:] & blend_ok[:-1]
            & (np.einsum("ni,ni->n", gap, gap) < 1e-12) & (La > 1e-9) & (Lb > 1e-9)
            & (La <= SMOOTH_MAX_MM) & (Lb <= SMOOTH_MAX_MM) & (La <= SMOOTH_MAX_RATIO * Lb)
            & (Lb <= SMOOTH_MAX_RATIO * La) & (np.arccos(cos) <= SMOOTH_MAX_TURN_RAD)
            & (tol > 0.0)), L


def relocate_vertices(G0, G1, ok, L, tol, sel):
    """New positions (V, 3) of the vertices ``sel`` (junction indices into ``ok`` (K−1,), the
    vertex between blocks j and j+1 of ``G0``/``G1`` (K, 3), lengths ``L`` (K,)) and how far
    each moved (V,).

    CAM programs give a smooth surface as chords whose vertices are rounded (3 decimals) and
    faceted: a curve through every vertex has curvature that jumps from vertex to vertex. Each
    vertex of a smooth chain moves to the local weighted least-squares polynomial
    (``RELOC_DEGREE`` in arc length; a cubic keeps curvature and its slope) of the vertices
    around it, along the chain up to ``RELOC_WINDOW_MM`` and ``RELOC_CONTEXT`` blocks each
    side, by at most ``RELOC_FRACTION`` of its tolerance. The result depends only on the blocks
    within ``RELOC_CONTEXT`` of the vertex (sums taken outward from it), not on batches.
    """
    m, W = RELOC_CONTEXT, RELOC_WINDOW_MM
    K = len(L)
    X = np.concatenate([G0[:1], G1], axis=0)          # polyline points; vertex j is X[j + 1]
    okp = np.concatenate([[False], ok, [False]])        # (K+1,) may the walk pass this point
    c = sel + 1
    o = np.arange(1, m + 1)
    fwd_i, bwd_i = c[:, None] + o, c[:, None] - o      # (V, m) point indices
    fv, bv = fwd_i <= K, bwd_i >= 0
    s_f = np.cumsum(np.where(fv, L[np.minimum(fwd_i - 1, K - 1)], 0.0), axis=1)
    s_b = -np.cumsum(np.where(bv, L[np.maximum(bwd_i, 0)], 0.0), axis=1)

    def included(valid, idx, s):
        passable = valid & okp[np.clip(idx, 0, K)] & (np.abs(s) <= W)
        first = np.ones((len(idx), 1), bool)
        before = np.cumprod(np.concatenate([first, passable[:, :-1]], axis=1), axis=1) > 0
        return valid & before

    inc = np.concatenate([included(bv, bwd_i, s_b)[:, ::-1], np.ones((len(c), 1), bool),
                          included(fv, fwd_i, s_f)], axis=1)
    idx = np.clip(np.concatenate([bwd_i[:, ::-1], c[:, None], fwd_i], axis=1), 0, K)
    s = np.concatenate([s_b[:, ::-1], np.zeros((len(c), 1)), s_f], axis=1) / W
    w = np.where(inc, np.maximum((1.0 - np.minimum(s * s, 1.0)) ** 2, RELOC_WEIGHT_FLOOR), 0.0)
    A = s[:, :, None] ** np.arange(RELOC_DEGREE + 1)         # (V, n, D+1)
    Aw = A * w[:, :, None]
    Xr = X[idx] - X[c][:, None, :]                      # relative to the vertex (precision)
    # the normal matrix and the right-hand sides in one product (the same sums)
    Mr = np.einsum("vnk,vnl->vkl", Aw, np.concatenate([A, Xr], axis=2))
    M, rhs = Mr[:, :, :RELOC_DEGREE + 1], Mr[:, :, RELOC_DEGREE + 1:]
    enough = inc.sum(axis=1) >= RELOC_DEGREE + 2
    M[~enough] = np.eye(RELOC_DEGREE + 1)
    rhs[~enough] = 0.0
    disp = np.linalg.solve(M, rhs)[:, 0, :]
    dn = np.sqrt(np.einsum("vi,vi->v", disp, disp))
    lim = RELOC_FRACTION * tol[sel]
    disp *= np.where(dn > lim, lim / np.maximum(dn, 1e-300), 1.0)[:, None]
    return X[c] + disp, np.minimum(dn, lim)


def node_derivatives(Pm: np.ndarray, P: np.ndarray, Pp: np.ndarray, La: np.ndarray,
                     Lb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and second σ-derivatives (N, 6) at vertices ``P`` with neighbours ``Pm``, ``Pp``
    (N, 6) at chord distances ``La``, ``Lb``: the parabola through the three, the tool-tip
    tangent scaled to unit length and its second derivative made normal to it."""
    S = (La + Lb)[:, None]
    a, b = La[:, None], Lb[:, None]
    d1 = -b / (a * S) * Pm + (b - a) / (a * b) * P + a / (b * S) * Pp
    d2 = 2.0 * (Pm / (a * S) - P / (a * b) + Pp / (b * S))
    g = np.linalg.norm(d1[:, :3], axis=1)[:, None]
    d1 = d1 / g
    d2 = d2 / (g * g)
    tau = d1[:, :3]
    d2[:, :3] -= np.einsum("ni,ni->n", d2[:, :3], tau)[:, None] * tau
    return d1, d2


def hermite_ctrl(p0, d10, d20, p1, d11, d21, h) -> np.ndarray:
    """Quintic Bézier control points (N, 6, 6) with the given value, first and second
    derivative at both ends over a σ-length ``h`` (N,)."""
    hh = h[:, None]
    return np.stack([p0, p0 + hh * d10 / 5.0, p0 + 2.0 * hh * d10 / 5.0 + hh * hh * d20 / 20.0,
                     p1 - 2.0 * hh * d11 / 5.0 + hh * hh * d21 / 20.0, p1 - hh * d11 / 5.0, p1],
                    axis=1)


def deviation(ctrl: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Largest distance (N,) of the tool tip of pieces ``ctrl`` (N, 6, 6), at CHECK_POINTS, from
    the segments ``A`` → ``B`` (N, 3)."""
    if not len(ctrl):
        return np.zeros(0)
    ab = B - A
    # per coordinate (U, N): trailing axes of 3 make slow numpy reductions
    rel = [_BERN @ ctrl[:, :, d].T - A[:, d] for d in range(3)]
    l2 = np.maximum(ab[:, 0] ** 2 + ab[:, 1] ** 2 + ab[:, 2] ** 2, 1e-300)
    t = np.clip((rel[0] * ab[:, 0] + rel[1] * ab[:, 1] + rel[2] * ab[:, 2]) / l2, 0.0, 1.0)
    e2 = sum((rel[d] - t * ab[:, d]) ** 2 for d in range(3))
    return np.sqrt(e2.max(axis=0))


def smooth_junctions(s: dict, X0, X1, candidate, theta, tol):
    """Smooth junctions (J,) of the blocks ``s`` (the dict of :class:`.path.PathBuilder`, poses
    ``X0``/``X1`` (K, 6)) among ``candidate`` (J,), and the pose derivatives there (J, 6) × 2."""
    J = len(theta)
    La, Lb = s["length"][:J], s["length"][1:J + 1]
    # a block much longer than its neighbour counts as SMOOTH_MAX_RATIO times it (the parabola
    # through a point that far along it, a transition of half that): a CAM line running into
    # a chord chain gets a transition of a few mm instead of a corner blend of half a chord
    Ea = np.minimum(La, SMOOTH_MAX_RATIO * Lb)
    Eb = np.minimum(Lb, SMOOTH_MAX_RATIO * La)
    cand = candidate & (theta <= SMOOTH_MAX_TURN_RAD) & (Ea <= SMOOTH_MAX_MM) \
        & (Eb <= SMOOTH_MAX_MM)
    d1, d2 = np.zeros((J, 6)), np.zeros((J, 6))
    hA, hB = 0.5 * Ea, 0.5 * Eb
    ci = np.flatnonzero(cand)
    if len(ci):
        ta = (X1[ci] - X0[ci]) / La[ci, None]
        tb = (X1[ci + 1] - X0[ci + 1]) / Lb[ci, None]
        d1[ci], d2[ci] = node_derivatives(X1[ci] - Ea[ci, None] * ta, X1[ci],
                                          X0[ci + 1] + Eb[ci, None] * tb, Ea[ci], Eb[ci])
        z = np.zeros((len(ci), 6))
        ca = hermite_ctrl(X1[ci] - hA[ci, None] * ta, ta, z, X1[ci], d1[ci], d2[ci], hA[ci])
        cb = hermite_ctrl(X0[ci + 1], d1[ci], d2[ci], X0[ci + 1] + hB[ci, None] * tb, tb, z,
                          hB[ci])
        lim = CHECK_FRACTION * tol[ci]
        ok = (deviation(ca, s["G0"][ci], s["G1"][ci]) <= lim) \
            & (deviation(cb, s["G0"][ci + 1], s["G1"][ci + 1]) <= lim)
        cand[ci[~ok]] = False
    return cand, d1, d2, hA, hB


def chain_pieces(s: dict, X0, X1, k, d1_in, d2_in, d1_out, d2_out, whole, tol, out=False,
                 h=None):
    """Smooth pieces (columns of :class:`.path.PieceArrays`) of blocks ``k``: from the start
    vertex (derivatives ``d1_in``, ``d2_in``) to the end vertex (``whole``: ``d1_out``,
    ``d2_out``) or over the transition length ``h`` (N,) (half the block if not given) onto its
    line; with ``out``, from ``h`` before the end vertex to it."""
    L = s["length"][k]
    t6 = (X1[k] - X0[k]) / np.where(L > 0.0, L, 1.0)[:, None]
    z = np.zeros((len(k), 6))
    ht = 0.5 * L if h is None else h
    if out:
        h = ht
        ctrl = hermite_ctrl(X1[k] - ht[:, None] * t6, t6, z, X1[k], d1_out, d2_out, h)
    else:
        w = whole[:, None]
        mid = X0[k] + ht[:, None] * t6
        h = np.where(whole, L, ht)
        d1o = t6 if d1_out is None else np.where(w, d1_out, t6)
        d2o = z if d2_out is None else np.where(w, d2_out, z)
        ctrl = hermite_ctrl(X0[k], d1_in, d2_in, np.where(w, X1[k], mid), d1o, d2o, h)
    n = len(k)
    zi = np.full(n, -1, np.int64)
    return dict(length=h, ctrl=ctrl.reshape(n, 6, 6), block=s["index"][k],
                block2=s["index"][k], line=s["line"][k], line2=s["line"][k],
                feed=s["feed"][k], tolerance=tol, stop_after=np.zeros(n, bool),
                rest_s=np.zeros(n), dwell_block=zi, dwell_line=zi,
                is_blend=np.ones(n, bool))
