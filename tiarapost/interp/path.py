"""Cartesian mode: the geometric path through the programmed blocks, as path pieces.

The path is a chain of *pieces* (:class:`.pieces.PieceArrays`: quintic Béziers in tool tip ``G``
and tool axis ``n`` over the path parameter ``σ``, mm), built block by block in vectorised batches
(:class:`PathBuilder`):

* a block's straight part is a Bézier with six equally spaced collinear control points — exactly
  the linear move ``G0 + σ t`` with ``n`` the linear interpolation of the block's start and end axis
  (the programmed path, as :class:`~tiarapost.blocks.Block` defines it); ``σ`` is tool-tip arc
  length, or ``ROT_WEIGHT_MM`` · tilt angle for a pure reorientation;
* a G64 junction between two blocks that are not tangent is rounded by a corner blend: control
  points ``C − d t1, C − 0.6 d t1, C − 0.2 d t1, C + 0.2 d t2, C + 0.6 d t2, C + d t2`` (``n``
  likewise along each block's own interpolation). Three collinear control points at each end
  make position, tangent (``dG/dσ = t``) and curvature (0) continuous with the adjoining lines, so
  the slide velocities and accelerations are continuous through the blend. Its point farthest
  from the corner C is the midpoint: ``|B(½) − C| = (3/16) d |t2 − t1| = 0.375 d sin(θ/2)``
  (θ the turn angle), so ``d`` keeps that ``≤`` the junction tolerance (G64 P,
  else the path tolerance), and ``d ≤`` half of each adjoining block.

A junction stops exactly (v = 0) after a G61 block, before/after a dwell or a program stop, and
where either side is a pure reorientation. Arcs arrive as chains of short ``"arc"`` blocks and
are blended like any other near-tangent polyline.
"""
from __future__ import annotations

from math import sqrt
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import ProgramError
from ._blockcols import block_columns, column_batches, concat_columns, slice_columns
from ._tol import CONTINUITY_MM, ZERO_LENGTH_MM, ZERO_TILT_RAD
from .pieces import W_LINE, PieceArrays
from .smooth import (CHECK_FRACTION, RELOC_CONTEXT, chain_pieces, corner_stops, deviation,
                     hermite_ctrl, move_vertices, smooth_junctions)

#: path parameter per radian of tool-axis tilt for a pure reorientation, mm/rad (≈ R_plat)
ROT_WEIGHT_MM = 270.0
#: junctions whose 6-D tangents differ by less than this are tangent: no blend needed
TANGENT_TOL = 1e-9
#: |B(½) − C| = BLEND_REACH · d · sin(θ/2) for the control points above (= 6/16 · 2)
BLEND_REACH = 0.375
#: the blend uses at most this fraction of each adjoining block
BLEND_MAX_FRACTION = 0.5
#: blends are planned to this fraction of the allowed corner tolerance (margin for FK round-off)
BLEND_TOL_FRACTION = 0.95
#: a block's straight part before a corner blend or a smooth chain's transition shorter than
#: this fraction of the junction's tolerance goes into that piece: a sub-µm piece
#: (an arc's equal chords, each taken whole by its two blends, leave 1e-8 mm) has round-off
#: derivatives that capped the feed near zero — a G64 arc of R10 at P 1 µm ran for hours. The
#: longer side moves the blend's midpoint by ≤ half the extension (:func:`_blend_offsets`):
#: ≤ 0.025 of the tolerance on top of BLEND_TOL_FRACTION's 0.95
STRAIGHT_ABSORB_FRACTION = 0.05
#: ... and into a smooth chain's transition only up to this fraction of the transition's length
#: (a transition's distance from its line grows about as its length squared: ≤ 1.21 × its check's
#: 0.8 of the tolerance)
TRANSITION_ABSORB_FRACTION = 0.1
#: start and end poses of consecutive blocks further apart than CONTINUITY_MM do not join (a
#: stop), and further apart than this (mm, or unit-vector difference) are an error (a jump)
GAP_MM = 1e-3

#: blocks kept behind and ahead of those passed on: the relocation walks RELOC_CONTEXT blocks
#: left after collapsing (non-adjacent tiny blocks: at most 2 RELOC_CONTEXT + 1 programmed ones),
#: and a block's collapse depends on its neighbours' tininess
_BACK = 2 * RELOC_CONTEXT + 3
_AHEAD = 2 * RELOC_CONTEXT + 4

#: blocks read from the stream per vectorised batch (bounded memory, few numpy calls per block)
BATCH_BLOCKS = 512


def _blend_offsets(d_a: np.ndarray, d_b: np.ndarray) -> np.ndarray:
    """(N, 6) signed distances from the corner of a blend's control points along the incoming
    (−) and outgoing (+) lines, for sides ``d_a``, ``d_b`` (mm): over σ ∈ [0, ℓ], ℓ = d_a + d_b,
    a quintic has dB/dσ = 5 (P1 − P0)/ℓ and zero curvature with P2 − P1 = P1 − P0, so unit speed
    along each line at each end asks for steps of ℓ/5 there. d_a = d_b = d: −d, −0.6 d, −0.2 d,
    0.2 d, 0.6 d, d (a side longer by ε moves the midpoint by ≤ ε/2)."""
    step = 0.2 * (d_a + d_b)
    return np.stack([-d_a, step - d_a, 2.0 * step - d_a, d_b - 2.0 * step, d_b - step, d_b],
                    axis=1)


def _unit_rows(n: np.ndarray) -> np.ndarray:
    return n / np.sqrt(np.einsum("ni,ni->n", n, n))[:, None]


def _tilt(n0: np.ndarray, n1: np.ndarray) -> np.ndarray:
    """Angle (rad) between unit rows of ``n0`` and ``n1`` (K, 3)."""
    return np.arccos(np.clip(np.einsum("ni,ni->n", n0, n1), -1.0, 1.0))


class PathBuilder:
    """Blocks → path pieces, vectorised over batches of blocks, one motion block of look-ahead.

    ``add(blocks)`` returns the pieces that are final after these blocks (the last motion block
    waits for its successor, which decides its end); ``finish()`` returns the rest. Dwell blocks
    become a rest at the end of the previous exact stop (accumulated until one is emitted).
    """

    def __init__(self, path_tolerance_mm: float, feed_cap_mm_s: float = np.inf, limits=None):
        self.tol = float(path_tolerance_mm)
        self.limits = limits                      # InterpLimits: corners may become stops
        self.feed_cap_mm_s = float(feed_cap_mm_s)   # feeds above are clamped (absurd F words)
        self.sigma = 0.0
        self.prev: dict | None = None      # the last motion block (its piece not emitted yet)
        self.offset = 0                    # stream position of the next batch's first block
        self.dwell_total = 0.0             # dwell time of all blocks so far, s
        self.consumed = 0.0                # ... of it already given to an exact stop
        self.consumed_pos = 0              # dwells before this stream position are given
        self.last_dwell = (-1, -1, -1)     # stream position, index, line of the last dwell
        #: per-block rows of the last ``add``: index, line, tool-tip length, feed
        self.rows = np.zeros((0, 4))
        # block columns (:func:`block_columns`): the last _BACK blocks passed on (programmed
        # poses), and the blocks waiting for their look-ahead (vertex relocation)
        self._hist = self._pend = block_columns([])

    def add(self, cols: dict) -> PieceArrays:
        """Pieces that are final after the blocks ``cols`` (their columns,
        :func:`._blockcols.block_columns`); :attr:`rows` are those of these blocks.

        Blocks are passed on ``_AHEAD`` blocks late: tiny blocks collapse and a smooth chain's
        vertex moves (:func:`.smooth.relocate_vertices`) by what the blocks around it say."""
        dG = cols["G"][:, 1] - cols["G"][:, 0]
        self.rows = np.stack([cols["index"], cols["line"], np.sqrt(np.einsum("ni,ni->n", dG, dG)),
                              cols["feed"]], axis=1).astype(float)
        self._pend = concat_columns(self._pend, cols)
        ready = len(self._pend["index"]) - _AHEAD
        return self._pass_on(ready, False) if ready > 0 else PieceArrays.empty()

    def _pass_on(self, n: int, final: bool) -> PieceArrays:
        """Collapse tiny blocks and relocate the vertices of the first ``n`` pending blocks
        (:func:`.smooth.move_vertices`), then build their pieces."""
        ctx = concat_columns(self._hist, self._pend)
        h = len(self._hist["index"])
        K = len(ctx["index"])
        tolp = ctx["tolp"]
        passed = np.zeros(K, bool)
        passed[h:h + n] = True
        Gn, shift = move_vertices(ctx["G"], ctx["n"], ctx["kind_ok"], ctx["blend"],
                                  np.where(tolp > 0.0, tolp, self.tol), passed)
        out = self._add(slice_columns(self._pend, slice(0, n)), Gn[h:h + n], shift[h:h + n])
        self._hist = slice_columns(ctx, slice(max(0, h + n - _BACK), h + n))
        self._pend = slice_columns(self._pend, slice(n, None))
        return out

    def _add(self, c: dict, Gover: np.ndarray, shift: np.ndarray) -> PieceArrays:
        """Pieces of the blocks ``c`` (columns, :func:`block_columns`) whose tool-tip ends are
        ``Gover`` (B, 2, 3), each within ``shift`` (B,) mm of the programmed ones."""
        B = len(c["index"])
        o = self.offset
        self.offset += B
        is_dwell = c["dwell"]
        P = np.concatenate([Gover, c["n"]], axis=1)
        feed, index, line = c["feed"], c["index"], c["line"]
        dG = P[:, 1] - P[:, 0]
        length = np.sqrt(np.einsum("ni,ni->n", dG, dG))
        n0, n1 = _unit_rows(P[:, 2]), _unit_rows(P[:, 3])
        rot_only = length < ZERO_LENGTH_MM
        tilt = _tilt(n0, n1)
        motion = ~is_dwell & ~(rot_only & (tilt < ZERO_TILT_RAD))
        badf = motion & ~(np.isfinite(feed) & (feed > 0.0))
        if badf.any():
            i = int(np.argmax(badf))
            raise ProgramError("<program>", int(line[i]), int(c["column"][i]),
                               f"{c['kind'][i]} block {int(index[i])} has feed "
                               f"{float(feed[i])!r} mm/s; it must be positive")
        feed = np.minimum(feed, self.feed_cap_mm_s)
        # dwells: total dwell before each position of the batch, and the last dwell before it
        dw = np.where(is_dwell, c["dwell_s"], 0.0)
        cum = self.dwell_total + np.concatenate([[0.0], np.cumsum(dw)])   # (B+1,) before position
        ldl = np.maximum.accumulate(np.where(is_dwell, np.arange(B), -1))
        pos_b, idx_b, line_b = self.last_dwell
        lk = np.maximum(ldl, 0)
        ld_pos = np.concatenate([[pos_b], np.where(ldl >= 0, o + ldl, pos_b)])
        ld_idx = np.concatenate([[idx_b], np.where(ldl >= 0, index[lk], idx_b)])
        ld_line = np.concatenate([[line_b], np.where(ldl >= 0, line[lk], line_b)])
        self.dwell_total = float(cum[-1])
        self.last_dwell = (int(ld_pos[-1]), int(ld_idx[-1]), int(ld_line[-1]))
        mi = np.flatnonzero(motion)
        seg = {
            "pos": o + mi, "G0": P[mi, 0], "G1": P[mi, 1], "n0": n0[mi], "n1": n1[mi],
            "length": length[mi], "rot": rot_only[mi], "tilt": tilt[mi], "feed": feed[mi],
            "index": index[mi], "line": line[mi],
            "column": c["column"][mi], "blend": c["blend"][mi], "tolp": c["tolp"][mi],
            "d_in": np.zeros(len(mi)), "sm_in": np.zeros(len(mi), bool),
            "d1_in": np.zeros((len(mi), 6)), "d2_in": np.zeros((len(mi), 6)),
            "tol_in": np.zeros(len(mi)), "shift": shift[mi], "h_in": np.zeros(len(mi)),
        }
        if self.prev is not None:
            seg = {k: np.concatenate([self.prev[k], v]) for k, v in seg.items()}
        if len(seg["pos"]) < 2:
            self.prev = seg if len(seg["pos"]) else self.prev
            return PieceArrays.empty()
        out, carry = self._junctions(seg, (cum, ld_pos, ld_idx, ld_line, o))
        self.prev = {k: v[-1:] for k, v in seg.items()}
        self.prev.update(carry)
        return out

    def _junctions(self, s, dwells):
        cum, ld_pos, ld_idx, ld_line, o = dwells
        K = len(s["pos"])
        J = K - 1                        # junctions 1..K-1 between s[k-1] and s[k]
        a, b = slice(0, J), slice(1, K)
        gap = s["G1"][a] - s["G0"][b]
        ngap = s["n1"][a] - s["n0"][b]
        g2 = np.einsum("ni,ni->n", gap, gap)
        n2 = np.einsum("ni,ni->n", ngap, ngap)
        jump = (g2 > GAP_MM**2) | (n2 > GAP_MM**2)
        if jump.any():
            j = int(np.argmax(jump))
            raise ProgramError("<program>", int(s["line"][j + 1]), int(s["column"][j + 1]),
                               f"block {int(s['index'][j + 1])} starts {sqrt(g2[j]):.4g} mm away"
                               f" from where block {int(s['index'][j])} ended; the path must be "
                               f"continuous")
        pb = s["pos"][b] - o                  # batch positions of the blocks after junctions
        # a dwell lies between s[k-1] and s[k] if the last dwell before s[k] is after s[k-1]
        dwell_between = ld_pos[pb] > s["pos"][a]
        joined = (g2 < CONTINUITY_MM**2) & (n2 < CONTINUITY_MM**2)
        blended = s["blend"][a] & ~dwell_between & joined & ~s["rot"][a] & ~s["rot"][b]
        L = np.where(s["length"] > 0.0, s["length"], 1.0)
        t = np.where(s["length"][:, None] > 0.0, (s["G1"] - s["G0"]) / L[:, None], 0.0)
        ns = np.where(s["length"][:, None] > 0.0, (s["n1"] - s["n0"]) / L[:, None], 0.0)
        dt, dn = t[b] - t[a], ns[b] - ns[a]
        two_sin = np.sqrt(np.einsum("ni,ni->n", dt, dt))
        tangent = two_sin + np.sqrt(np.einsum("ni,ni->n", dn, dn)) < TANGENT_TOL
        # relocated vertices: a piece within tol_eff of the moved segments is within its share
        # of the tolerance of the programmed ones (a moved segment is within `shift` of its own)
        tol = np.where(s["tolp"][a] > 0.0, s["tolp"][a], self.tol) \
            - np.maximum(s["shift"][a], s["shift"][b]) / CHECK_FRACTION
        d = BLEND_MAX_FRACTION * np.minimum(s["length"][a], s["length"][b])
        safe = np.where(two_sin > 0.0, two_sin, 1.0)
        d = np.where(two_sin > 0.0,
                     np.minimum(d, BLEND_TOL_FRACTION * tol / (BLEND_REACH * 0.5 * safe)), d)
        theta = 2.0 * np.arcsin(np.clip(0.5 * two_sin, 0.0, 1.0))
        X0 = np.concatenate([s["G0"], s["n0"]], axis=1)
        X1 = np.concatenate([s["G1"], s["n1"]], axis=1)
        smooth, d1, d2, hA, hB = smooth_junctions(s, X0, X1, blended & ~tangent, theta, tol)
        h_in = np.concatenate([s["h_in"][:1], hB[:-1]])    # transition length at a block's start
        sm_in = np.concatenate([s["sm_in"][:1], smooth[:-1]])
        d1_in = np.concatenate([s["d1_in"][:1], d1[:-1]])
        d2_in = np.concatenate([s["d2_in"][:1], d2[:-1]])
        tol_in = np.concatenate([s["tol_in"][:1], tol[:-1]])
        # a block between two smooth junctions is one piece: if it leaves its tolerance, its
        # end junction becomes a corner blend (this never creates a whole-block piece)
        full = np.flatnonzero(sm_in & smooth)
        if len(full):
            c = hermite_ctrl(X0[full], d1_in[full], d2_in[full], X1[full], d1[full], d2[full],
                             s["length"][full])
            bad = deviation(c, s["G0"][full], s["G1"][full]) > CHECK_FRACTION * np.minimum(
                tol_in[full], tol[full])
            # in path order, as one block at a time would: a block whose start junction has
            # just become a corner is no whole piece, so its failed check does not count
            failed = np.zeros(J, bool)
            failed[full[bad]] = True
            first, s0 = s["sm_in"][:1], smooth.copy()
            for _ in range(J + 1):
                new = s0 & ~(np.concatenate([first, smooth[:-1]]) & failed)
                if np.array_equal(new, smooth):
                    break
                smooth = new
            sm_in = np.concatenate([s["sm_in"][:1], smooth[:-1]])
        # a sharp corner where stopping is faster than its blend becomes an exact stop
        blended &= ~(blended & ~tangent & ~smooth & corner_stops(
            theta, d, np.minimum(s["feed"][a], s["feed"][b]),
            np.minimum(s["length"][a], s["length"][b]), self.limits))
        corner = blended & ~tangent & ~smooth
        d = np.where(corner, d, 0.0)
        d_in = np.concatenate([s["d_in"][:1], d])     # (K,)
        stop = ~blended
        # rest at each exact stop: all dwell time not yet given to an earlier stop
        rest = np.zeros(J)
        rb = np.full(J, -1, np.int64)
        rl = np.full(J, -1, np.int64)
        st = np.flatnonzero(stop)
        if len(st):
            at = cum[pb[st]]
            rest[st] = np.diff(np.concatenate([[self.consumed], at]))
            lp = ld_pos[pb[st]]
            since = np.concatenate([[self.consumed_pos], s["pos"][st + 1][:-1]])
            has = lp >= since
            rb[st] = np.where(has, ld_idx[pb[st]], -1)
            rl[st] = np.where(has, ld_line[pb[st]], -1)
            self.consumed, self.consumed_pos = float(at[-1]), int(s["pos"][st[-1] + 1])
        L = s["length"][:J]
        a_off = np.where(sm_in, np.where(smooth, L, h_in[:J]), d_in[:J])
        b_off = np.where(smooth, np.where(sm_in, L, L - hA), L - d)
        # a tiny straight part goes into the piece after it, built in this same call for any
        # batch size: a corner blend, whose incoming side d_a grows by it, or a smooth chain's
        # transition from the line, which starts that much earlier (hA_s; by at most
        # TRANSITION_ABSORB_FRACTION of its length: its check at 0.8 of the tolerance holds)
        S = b_off - a_off
        short = (S > 0.0) & (S < STRAIGHT_ABSORB_FRACTION * tol)
        into = short & corner
        d_a = d + np.where(into, S, 0.0)
        into_chain = short & smooth & ~sm_in & (S < TRANSITION_ABSORB_FRACTION * hA)
        hA_s = hA + np.where(into_chain, S, 0.0)
        b_off = np.where(into | into_chain, a_off, b_off)
        pieces = self._straight(s, slice(0, J), a_off, b_off, stop, rest, rb, rl)
        # smooth pieces: from the block's start vertex (whole block, or to its midpoint), and
        # from its midpoint to the end vertex
        i_in = np.flatnonzero(sm_in)
        ci_in = chain_pieces(s, X0, X1, i_in, d1_in[i_in], d2_in[i_in], d1[i_in], d2[i_in],
                             smooth[i_in], np.where(smooth[i_in],
                                                    np.minimum(tol_in[i_in], tol[i_in]),
                                                    tol_in[i_in]), h=h_in[i_in])
        i_out = np.flatnonzero(smooth & ~sm_in)
        ci_out = chain_pieces(s, X0, X1, i_out, None, None, d1[i_out], d2[i_out],
                              np.zeros(len(i_out), bool), tol[i_out], out=True, h=hA_s[i_out])
        # corner blends
        cj = np.flatnonzero(corner)
        first = (np.arange(6) < 3)[None, :, None]
        w = _blend_offsets(d_a[cj], d[cj])[:, :, None]
        tG = np.where(first, t[cj][:, None, :], t[cj + 1][:, None, :])
        tn = np.where(first, ns[cj][:, None, :], ns[cj + 1][:, None, :])
        bctrl = np.concatenate([s["G1"][cj][:, None, :] + w * tG,
                                s["n1"][cj][:, None, :] + w * tn], axis=2)
        nb = len(cj)
        zi = np.full(nb, -1, np.int64)
        blends = dict(length=d_a[cj] + d[cj], ctrl=bctrl, block=s["index"][cj],
                      block2=s["index"][cj + 1], line=s["line"][cj], line2=s["line"][cj + 1],
                      feed=np.minimum(s["feed"][cj], s["feed"][cj + 1]), tolerance=tol[cj],
                      stop_after=np.zeros(nb, bool), rest_s=np.zeros(nb), dwell_block=zi,
                      dwell_line=zi, is_blend=np.ones(nb, bool))
        # interleave per block k: its smooth start (key 4k), straight part (4k+1), smooth end
        # (4k+2), the corner blend after it (4k+3)
        keys = np.concatenate([4 * i_in, 4 * np.arange(J) + 1, 4 * i_out + 2, 4 * cj + 3])
        valid = np.concatenate([np.ones(len(i_in), bool), pieces.pop("valid"),
                                np.ones(len(i_out) + nb, bool)])
        order = np.argsort(keys, kind="stable")
        order = order[valid[order]]
        cols = {k: np.concatenate([ci_in[k], pieces[k], ci_out[k], blends[k]])[order]
                for k in blends}
        carry = {"d_in": d_in[-1:], "sm_in": smooth[-1:], "d1_in": d1[-1:], "d2_in": d2[-1:],
                 "h_in": hB[-1:],
                 "tol_in": tol[-1:]}
        return self._emit(cols), carry

    def _straight(self, s, sel, a_off, b_off, stop, rest, rb, rl) -> dict:
        """Straight parts of blocks ``sel``, from ``a_off`` to ``b_off`` mm along each."""
        G0, G1, n0, n1 = s["G0"][sel], s["G1"][sel], s["n0"][sel], s["n1"][sel]
        ln = s["length"][sel]
        rot = s["rot"][sel]
        Lr = np.where(ln > 0.0, ln, 1.0)[:, None]
        t = np.where(ln[:, None] > 0.0, (G1 - G0) / Lr, 0.0)
        ns = np.where(ln[:, None] > 0.0, (n1 - n0) / Lr, 0.0)
        A_G = np.where(rot[:, None], G0, G0 + a_off[:, None] * t)
        B_G = np.where(rot[:, None], G0, G0 + b_off[:, None] * t)
        A_n = np.where(rot[:, None], n0, n0 + a_off[:, None] * ns)
        B_n = np.where(rot[:, None], n1, n0 + b_off[:, None] * ns)
        A = np.concatenate([A_G, A_n], axis=1)[:, None, :]
        Bc = np.concatenate([B_G, B_n], axis=1)[:, None, :]
        ctrl = A + W_LINE[None, :, None] * (Bc - A)
        L = np.where(rot, ROT_WEIGHT_MM * s["tilt"][sel], b_off - a_off)
        return dict(length=L, ctrl=ctrl, block=s["index"][sel], block2=s["index"][sel],
                    line=s["line"][sel], line2=s["line"][sel], feed=s["feed"][sel],
                    tolerance=np.zeros(len(L)), stop_after=stop, rest_s=rest, dwell_block=rb,
                    dwell_line=rl, is_blend=np.zeros(len(L), bool), valid=L > ZERO_LENGTH_MM)

    def _emit(self, cols: dict) -> PieceArrays:
        sig = self.sigma + np.concatenate([[0.0], np.cumsum(cols["length"])])
        self.sigma = float(sig[-1])
        # each piece ends exactly where the next starts: the rounded running sum σ0 + length
        # was up to one float step of σ off the next σ0 (a position jump of 3e-11 mm at 200 m of
        # path, a 2 mm/s³ jerk blip at the junction's sample; 0.1 mm/s³ with the lengths taken
        # from the rounded σ, a re-timing ≤ 3e-10 s)
        cols["length"] = np.diff(sig)
        return PieceArrays(sigma0=sig[:-1], **cols)

    def finish(self) -> PieceArrays:
        """The rest of the pieces: the pending blocks, then the last motion block's piece
        (stops exactly, with the pending rest)."""
        n = len(self._pend["index"])
        out = self._pass_on(n, True) if n else PieceArrays.empty()
        return PieceArrays.concat([out, self._finish()])

    def _finish(self) -> PieceArrays:
        if self.prev is None:
            return PieceArrays.empty()
        s, self.prev = self.prev, None
        has = self.last_dwell[0] >= self.consumed_pos
        rb = np.array([self.last_dwell[1] if has else -1], np.int64)
        rl = np.array([self.last_dwell[2] if has else -1], np.int64)
        ln = s["length"]
        p = self._straight(s, slice(0, 1), np.where(s["sm_in"], s["h_in"], s["d_in"]), ln,
                           np.ones(1, bool), np.array([self.dwell_total - self.consumed]), rb, rl)
        valid = p.pop("valid")
        k = np.flatnonzero(s["sm_in"])
        X0 = np.concatenate([s["G0"], s["n0"]], axis=1)
        X1 = np.concatenate([s["G1"], s["n1"]], axis=1)
        c = chain_pieces(s, X0, X1, k, s["d1_in"][k], s["d2_in"][k], None, None,
                         np.zeros(len(k), bool), s["tol_in"][k], h=s["h_in"][k])
        return self._emit({f: np.concatenate([c[f], v[valid]]) for f, v in p.items()})


def build_pieces(blocks: Iterable[Block], path_tolerance_mm: float,
                 batch: int = BATCH_BLOCKS, limits=None) -> Iterator[PieceArrays]:
    """Path pieces for a block stream, in batches (streaming, bounded memory); with ``limits``
    sharp corners may become stops, as in cartesian mode."""
    pb = PathBuilder(path_tolerance_mm, limits=limits)
    for cols in column_batches(blocks, batch):
        p = pb.add(cols)
        if len(p):
            yield p
    p = pb.finish()
    if len(p):
        yield p
