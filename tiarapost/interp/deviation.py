"""Commanded path deviation, both modes: forward kinematics of *every* emitted setpoint vs the
program, measured as the samples stream past (bounded memory).

The programmed path is the polyline of the blocks' tool-tip moves (frame B, mm). A sample
attributed to block ``b`` is compared with the segments of ``b`` and of its neighbouring motion
blocks (cartesian corner blends and joint-mode blends cross block boundaries); the distance to
the nearest of these is ≥ the distance to the whole polyline, so the reported maximum is an
upper bound of the true one, never below it.

Forward kinematics (eq 6.2) starts from the sample's commanded pose. Every sample gets one
chord-Newton step (the leg Jacobian inverted once per ``CHORD_GROUP`` samples) and a bound on
the distance from that estimate to the FK solution that needs no second leg evaluation
(:func:`._fk.chord_estimate`). Only the samples whose estimate plus bound can reach their run's
maximum (a run: consecutive samples of one block) — a few per block — are solved exactly, in
batches of :data:`EXACT_BATCH` across chunks, by the chord method from their estimate
(:func:`._fk.chord_newton`, the anchor's inverse Jacobian kept), Newton for any it leaves above
:data:`FK_EXACT_MM` of leg residual, and the damped Newton of
:func:`tiarapost.kinematics.forward` from the commanded pose for any that do not get there;
every other sample is provably below that maximum. So each block's maximum, and the
program's, is the exact deviation of a sample, at ≈ 0.4 µs a sample on a joint-mode raster
(chunks measured :data:`MEASURE_ROWS` samples at a time). The argument: docs/deviation_meter.md;
the method's measurements: docs/interpolation_cartesian.md §3b.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Iterable

import numpy as np

from ..blocks import Block
from ..blocktable import BlockTable, columns, float_bits
from ..samples import SampleChunk
from .deviation_report import DeviationReport
from ._fk import CHORD_GROUP, FK_EXACT_MM, chord_estimate, chord_newton, newton_tip

#: FK evaluated in batches of this many samples (bounded memory)
FK_BATCH = 65536
#: samples of consecutive chunks measured together (:meth:`DeviationMeter.add_chunk`)
MEASURE_ROWS = 16384
#: candidates (samples that may hold their block's maximum) solved exactly in batches of this
#: many (the batched Newton's fixed cost per call is ≈ 1 ms)
EXACT_BATCH = 8192
#: a tip this close (mm) to its own block's segment is not compared with the neighbours' (its
#: distance to the polyline is at most this much smaller than reported)
ON_SEGMENT_MM = 1e-9
#: blocks a batch's window may span beyond twice its samples before it is made of the blocks
#: touched only (a sort) instead of all between the first and the last
WINDOW_SLACK = 1024


def _segment_distance(P: np.ndarray, S: np.ndarray, with_t: bool = False):
    """Distance of points P (3, N) to segments A + t·AB, t ∈ [0, 1], given as the rows S (7, N)
    of :meth:`DeviationMeter._window`: A (3), AB (3), 1/|AB|² (0 for a point); axis-major.
    ``with_t``: also the unclipped t (N,) of the projection (< 0: before A, > 1: past B)."""
    AP = P - S[:3]
    t = (AP[0] * S[3] + AP[1] * S[4] + AP[2] * S[5]) * S[6]
    tc = np.minimum(np.maximum(t, 0.0), 1.0)
    R = AP - tc * S[3:6]
    d = np.sqrt(R[0] * R[0] + R[1] * R[1] + R[2] * R[2])
    return (d, t) if with_t else d


#: the corners of the rounding box of six slides (64, 6), for :meth:`DeviationMeter._grid_tip`
_SIGNS = np.array(np.meshgrid(*[[-1.0, 1.0]] * 6, indexing="ij")).reshape(6, -1).T


class DeviationMeter:
    """Streaming FK deviation: :meth:`add` every chunk as it goes to the writer, then
    :meth:`report`. Memory: the per-block maxima (8 B a block) beyond ``blocks``, whose end
    points it reads (a :class:`BlockTable`'s own array; from a plain sequence of Blocks, a
    copy: 24 B a block more) with the few starts that are not the previous block's end, and
    nothing per sample beyond one chunk: the segments of the blocks a batch of samples
    touches are derived for that batch (:meth:`_window`).

    ``stored`` maps slide positions (N, 6) to the values the stream stores (its quantisation),
    so that the deviation is that of what the machine will be sent; ``grid_mm`` is that
    quantisation's step (mm), whose largest effect at the tool tip along the program is
    reported as ``grid_tip_mm`` (:meth:`_grid_tip`).
    """

    def __init__(self, machine, blocks: Iterable[Block], stored=None, grid_mm: float = 0.0):
        self.machine = machine
        self.stored = stored
        self.grid_mm = float(grid_mm)
        self.grid_tip = 0.0
        if not isinstance(blocks, Sequence):
            blocks = list(blocks)
        self.blocks = blocks            # a BlockTable stays packed; lines read at the report
        B = self.B = len(blocks)
        # issue 14: the segments are not copied per block. The end points are the table's own
        # array (a view: BlockTable.column("end.G")); a start is the previous block's end but
        # for the few kept here (bit for bit), and the geometry of the blocks a batch of
        # samples touches is derived from them (:meth:`_window`)
        start, self._end, index = columns(blocks, "start.G", "end.G", "index")
        start, self._end = start.reshape(B, 3), self._end.reshape(B, 3)
        same = np.zeros(B, bool)
        if B > 1:
            same[1:] = (float_bits(start[1:]) == float_bits(self._end[:-1])).all(axis=1)
        self._own = np.flatnonzero(~same)
        self._own_G = start[self._own].copy()
        del start
        # non-motion (dwell) blocks, and the first and last block of the run each is in:
        # a block's neighbours are the nearest motion blocks before and after it
        if isinstance(blocks, BlockTable):
            codes, values = blocks.codes("kind")
            dwell = np.isin(codes, [c for c, v in enumerate(values) if v == "dwell"])
        else:
            dwell = columns(blocks, "kind")[0] == "dwell"
        D = self._dwell = np.flatnonzero(dwell)
        brk = np.r_[True, np.diff(D) != 1] if D.size else np.zeros(0, bool)
        run = np.cumsum(brk) - 1
        self._dwell_first = D[brk][run]
        self._dwell_last = D[np.r_[brk[1:], True]][run] if D.size else D
        index = np.asarray(index, np.int64)
        # block indices = positions (as compile's): none kept, a sample's block is its index
        self.order = None
        if B and np.array_equal(index, np.arange(B)):
            self.index = self.sorted_index = None
        else:
            small = not B or (index.min() >= -2 ** 31 and index.max() < 2 ** 31)
            self.index = index.astype(np.int32) if small else index
            if not np.all(index[1:] > index[:-1]):
                self.order = np.argsort(index, kind="stable")
            self.sorted_index = self.index if self.order is None else self.index[self.order]
        del index
        self.per = np.full(B, np.nan)
        self.best, self.at = -1.0, (-1, -1)
        self.bad = self.count = self.newton = self.exact = 0
        self._pending: list = []
        self._n_pending = 0
        self._buf, self._rows, self._rows_k0 = None, 0, 0   # chunks copied, not yet measured

    def _neighbours(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest motion blocks before and after blocks ``pos`` (the block itself where
        there is none)."""
        D = self._dwell
        prev, nxt = pos - 1, pos + 1
        if D.size:
            for q, ends, step in ((prev, self._dwell_first, -1), (nxt, self._dwell_last, 1)):
                j = np.minimum(np.searchsorted(D, q), D.size - 1)
                hit = np.flatnonzero(D[j] == q)
                q[hit] = ends[j[hit]] + step
        return np.where(prev < 0, pos, prev), np.where(nxt >= self.B, pos, nxt)

    def _window(self, bi: np.ndarray):
        """Segments of the blocks ``bi`` (N,) touch and of their neighbours: ``(S, own, prev,
        nxt)`` — S (7, M) the segments' rows for :func:`_segment_distance` (start A (3),
        direction AB (3), 1/|AB|² (0 for a point)), and per block touched the columns of its
        own segment and its neighbours' — and ``ci`` (N,), each sample's block among those
        touched. The same arithmetic per block as over the whole program, so the same
        doubles."""
        lo, hi = int(bi.min()), int(bi.max()) + 1
        dense = hi - lo <= 2 * len(bi) + WINDOW_SLACK      # a stream: blocks in order
        if dense:
            core, ci = np.arange(lo, hi), bi - lo
        else:
            core, ci = np.unique(bi, return_inverse=True)
        prev, nxt = self._neighbours(core)
        if dense:
            base = int(prev.min())
            need = np.arange(base, int(nxt.max()) + 1)
            cols = (core - base, prev - base, nxt - base)
        else:
            need = np.unique(np.concatenate([core, prev, nxt]))
            cols = tuple(np.searchsorted(need, x) for x in (core, prev, nxt))
        A1 = self._end[need]
        A0 = self._end[np.maximum(need - 1, 0)]
        j = np.minimum(np.searchsorted(self._own, need), self._own.size - 1)
        hit = np.flatnonzero(self._own[j] == need)
        A0[hit] = self._own_G[j[hit]]
        S = np.empty((7, len(need)))
        S[:3] = A0.T
        AB = S[3:6]
        np.subtract(A1.T, A0.T, out=AB)
        L2 = np.einsum("in,in->n", AB, AB)
        S[6] = np.where(L2 > 0, 1.0 / np.where(L2 > 0, L2, 1.0), 0.0)
        return (S,) + cols, ci

    def add(self, position: np.ndarray, G: np.ndarray, n: np.ndarray, block: np.ndarray,
            k0: int = 0, step: int = 1) -> None:
        """Measure samples: slides (N, 6), commanded pose G, n (N, 3), block index (N,); sample
        ``i`` is stream sample ``k0 + i·step``."""
        if not self.B or not len(position):
            return
        for i in range(0, len(position), FK_BATCH):
            s = slice(i, i + FK_BATCH)
            self._add(position[s], G[s], n[s], block[s], k0 + i * step, step)

    def add_chunk(self, chunk: SampleChunk, stride: int = 1) -> None:
        """Measure a chunk: with ``stride`` 1, its samples are copied and measured together
        with the chunks after it, :data:`MEASURE_ROWS` at a time (a stream's 4096-sample
        chunks pay the fixed cost of the ≈ 200 numpy calls a batch once per four; the
        chunk's buffer is not held)."""
        step = max(1, int(stride))
        if step != 1:
            s = slice(None, None, step)
            self.add(chunk.position[s], chunk.G[s], chunk.n[s], chunk.block[s], chunk.k0,
                     step)
            return
        n = len(chunk)
        if self._rows and (chunk.k0 != self._rows_k0 + self._rows
                           or self._rows + n > MEASURE_ROWS):
            self._measure_rows()
        if n >= MEASURE_ROWS:
            self.add(chunk.position, chunk.G, chunk.n, chunk.block, chunk.k0)
            return
        if self._buf is None:
            self._buf = np.empty((MEASURE_ROWS, 13))
        if not self._rows:
            self._rows_k0 = chunk.k0
        r = slice(self._rows, self._rows + n)
        b = self._buf
        b[r, :6], b[r, 6:9], b[r, 9:12], b[r, 12] = chunk.position, chunk.G, chunk.n, chunk.block
        self._rows += n

    def _measure_rows(self) -> None:
        """Measure the samples copied by :meth:`add_chunk`."""
        if self._rows:
            b = self._buf[:self._rows]
            self._rows = 0
            self.add(b[:, :6], b[:, 6:9], b[:, 9:12], b[:, 12].astype(np.int64),
                     self._rows_k0)

    def _fk_tip(self, P, G, n, start=None):
        """FK tool tip (N, 3) and converged flags: the vectorised Newton from the commanded
        pose (no step where it is an FK solution to ``FK_EXACT_MM``) or, with ``start`` =
        (tip (N, 3), rotation w (3, N), inverse Jacobians (N, 6, 6) or None), the chord method
        from the chord estimate (Newton from there where it does not converge, and from the
        commanded pose where the estimate has no anchor: ``Minv`` NaN); else the damped one
        from the commanded pose."""
        from ..kinematics import forward

        G0 = np.asarray(G, dtype=float)
        n = np.asarray(n, dtype=float)
        ok = np.ones(len(P), dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            if start is None:
                G, res = newton_tip(self.machine, P, G0, n)
            else:
                Gs, w, Minv = start
                G, res = np.empty_like(G0), np.full(len(P), np.inf)
                chord = np.flatnonzero(np.isfinite(Minv[:, 0, 0]))
                if chord.size:
                    G[chord], res[chord] = chord_newton(self.machine, P[chord], Gs[chord],
                                                        n[chord], w[:, chord], Minv[chord])
                rest = np.flatnonzero(~(res <= FK_EXACT_MM))
                if rest.size:
                    G[rest], res[rest] = newton_tip(self.machine, P[rest], Gs[rest], n[rest],
                                                    w[:, rest])
        hard = np.flatnonzero(~(res <= FK_EXACT_MM))
        if hard.size:                           # damped Newton from the commanded pose
            fk = forward(self.machine, P[hard], G0[hard], n[hard])
            G[hard] = fk.G
            ok[hard] = fk.converged
        return G, ok

    def _distance(self, tip, seg, ci, d_own=None):
        """Distance of tips (3, N) to the segment of their blocks (``ci`` in the window
        ``seg`` of :meth:`_window`; ``d_own`` if known already) and, where that is >
        ``ON_SEGMENT_MM``, to the neighbouring motion blocks' (the nearest)."""
        S, own, prev, nxt = seg
        d = _segment_distance(tip, S.take(own[ci], axis=1)) if d_own is None else d_own.copy()
        near = np.flatnonzero(d > ON_SEGMENT_MM)        # blends, bowing: try the neighbours
        if near.size:
            b = ci[near]
            t = tip if near.size == len(ci) else tip[:, near]
            for c in (prev[b], nxt[b]):
                d[near] = np.minimum(d[near], _segment_distance(t, S.take(c, axis=1)))
        return d

    def _deviation_bounds(self, est, seg, ci, m, start, runs):
        """Lower and upper bounds (N,) of every sample's deviation from the estimates ``est``
        (3, N) and their error bounds ``m`` (``start``/``runs``: runs of consecutive samples of
        one block). First an upper bound of the nearest distance (:meth:`_distance`) of every
        sample: its own segment's distance or, where the projection falls before its start or
        past its end, the neighbour's on that side if nearer (the segment rows repeated per
        run, no gather per sample). The nearest is measured at each run's farthest sample by
        that bound (its lower bound: the run's) and at the samples whose upper bound reaches
        it; elsewhere the lower bound is 0 (such a sample is below the run's maximum)."""
        S, own, prev, nxt = seg
        cr = ci[start]
        d, t = _segment_distance(est, np.repeat(S[:, own[cr]], runs, axis=1), with_t=True)
        d_own = d.copy()
        for side, c in ((t < 0.0, prev), (t > 1.0, nxt)):
            i = np.flatnonzero(side)
            if i.size:
                d[i] = np.minimum(d[i], _segment_distance(est[:, i],
                                                          S.take(c[ci[i]], axis=1)))
        top = np.flatnonzero(d == np.repeat(np.maximum.reduceat(d, start), runs))
        lower = np.full(len(d), -np.inf)
        lower[top] = self._distance(est[:, top], seg, ci[top], d_own[top]) - m[top]
        lo = np.repeat(np.fmax.reduceat(lower, start), runs)
        lower[:] = 0.0
        full = np.flatnonzero(~(d + m < lo))
        if full.size:
            d[full] = self._distance(est[:, full], seg, ci[full], d_own[full])
            lower[full] = d[full] - m[full]
        return lower, d + m

    def _add(self, P, G, n, blk, k0, step) -> None:
        """Every sample's deviation is estimated from one chord-Newton step with an error
        bound; the samples whose bound lets them reach their run's maximum (a run: consecutive
        samples of one block) are solved exactly, so every run's — each block's, the
        program's — maximum is the exact deviation of its sample."""
        P = np.asarray(P, dtype=float)
        if self.stored is not None:
            P = self.stored(P)
        G = np.asarray(G, dtype=float)
        n = np.asarray(n, dtype=float)
        if self.sorted_index is None:                   # indices are positions
            bi = np.clip(np.asarray(blk, np.int64), 0, self.B - 1)
        else:
            bi = np.clip(np.searchsorted(self.sorted_index, blk), 0, self.B - 1)
        if self.order is not None:
            bi = self.order[bi]
        with np.errstate(all="ignore"):
            est, bound, res0, w, Minv = chord_estimate(self.machine, P, G, n,
                                                       with_rotation=True)
        if self.grid_mm and Minv is not None:
            self._grid_tip(Minv)
        m = bound + ON_SEGMENT_MM           # the threshold's jump in _distance included
        start = np.flatnonzero(np.r_[True, bi[1:] != bi[:-1]])
        runs = np.diff(np.r_[start, len(bi)])
        with np.errstate(all="ignore"):
            lower, upper = self._deviation_bounds(est, *self._window(bi), m, start, runs)
        lo = np.fmax.reduceat(np.where(np.isfinite(m), lower, np.nan), start)
        cand = np.flatnonzero(~(upper < np.repeat(lo, runs)))           # NaN: a candidate
        # a sample identical to the one before it (at rest) has its deviation: solved once
        # (identical samples of one block are candidates alike)
        prev = np.maximum(cand - 1, 0)
        same = (cand > 0) & (bi[cand] == bi[prev]) & (P[cand] == P[prev]).all(axis=1) \
            & (G[cand] == G[prev]).all(axis=1) & (n[cand] == n[prev]).all(axis=1)
        keep = np.flatnonzero(~same)
        solve = cand[keep]
        # how many samples each solved one stands for (itself and the identical ones after it)
        mult = np.diff(np.r_[keep, len(cand)])
        self.newton += int(np.sum(~(res0 <= FK_EXACT_MM)))
        self.exact += int(solve.size)
        self.count += len(P)
        # the other samples are below their run's maximum: their lower bounds go in as they
        # are (never above the run's solved maximum), the candidates are solved in batches
        np.fmax.at(self.per, bi[start], np.maximum.reduceat(np.maximum(lower, 0.0), start))
        if solve.size:
            # Newton starts from the chord estimate (one step closer: µm, not mm, off in joint
            # mode), or from the commanded pose where the estimate has no bound
            far = ~np.isfinite(bound[solve])
            Gs, ws = est[:, solve].T, w[:, solve]
            Ms = (np.full((solve.size, 6, 6), np.nan) if Minv is None
                  else Minv[solve // CHORD_GROUP])
            if far.any():
                Gs[far], ws[:, far], Ms[far] = G[solve[far]], 0.0, np.nan
            self._pending.append((P[solve], G[solve], n[solve], bi[solve], k0 + solve * step,
                                  mult, Gs, ws.T, Ms))
            self._n_pending += solve.size
            if self._n_pending >= EXACT_BATCH:
                self._solve_pending()

    def _grid_tip(self, Minv: np.ndarray) -> None:
        """The most the position grid can move the tool tip at these anchors: a slide's
        rounding δλ_i (|δλ_i| ≤ grid/2) changes its leg's length by (u_i·U_i) δλ_i, |u_i·U_i| ≤ 1,
        so the tip moves by ≤ grid/2 · max over s ∈ {±1}⁶ of |(J_a⁻¹)_tip s| (a convex function
        of the rounding is largest at a corner of its box; the anchors' inverse leg Jacobians
        (A, 6, 6); the Jacobian changes by µm-scale amounts within an anchor's group)."""
        with np.errstate(all="ignore"):
            tip = np.einsum("aij,sj->asi", Minv[:, :3], _SIGNS)
            worst = np.sqrt(np.einsum("asi,asi->as", tip, tip)).max(axis=1)
        top = np.fmax.reduce(worst) if worst.size else np.nan
        if np.isfinite(top):
            self.grid_tip = max(self.grid_tip, 0.5 * self.grid_mm * float(top))

    def _solve_pending(self) -> None:
        """Exact FK of the candidates gathered so far (one batched Newton: its fixed cost,
        ≈ 1 ms, is paid per batch of ``EXACT_BATCH`` samples instead of per chunk)."""
        if not self._pending:
            return
        P, G, n, bi, k, mult, Gs, ws, Ms = (np.concatenate(c) for c in zip(*self._pending))
        self._pending, self._n_pending = [], 0
        tip, ok = self._fk_tip(P, G, n, (Gs, ws.T, Ms))
        d = np.where(ok, self._distance(tip.T, *self._window(bi)), 0.0)
        self.bad += int(np.sum(mult[~ok]))
        start = np.flatnonzero(np.r_[True, bi[1:] != bi[:-1]])
        np.fmax.at(self.per, bi[start], np.maximum.reduceat(d, start))
        i = int(np.argmax(d))                  # the first of equal maxima: stream order
        if d[i] > self.best:
            self.best = float(d[i])
            self.at = (int(bi[i]), int(k[i]))

    def report(self) -> DeviationReport:
        self._measure_rows()
        self._solve_pending()
        b, k = self.at
        index = b if b < 0 or self.index is None else int(self.index[b])
        line = int(self.blocks[b].line) if b >= 0 else -1
        return DeviationReport(max(self.best, 0.0), index, line, k,
                               self.per.copy(), self.bad, self.count, self.newton,
                               self.exact, self.grid_tip)


def path_deviation(machine, source: Iterable[SampleChunk] | np.ndarray, blocks: list[Block],
                   stride: int = 1, *, sample_block: np.ndarray | None = None,
                   commanded_G: np.ndarray | None = None,
                   commanded_n: np.ndarray | None = None) -> DeviationReport:
    """Measure how far FK of emitted slide setpoints lies from the programmed path.

    Parameters
    ----------
    machine : Machine
    source : iterable of SampleChunk, or ndarray (N, 6)
        The emitted samples; with an array of slide positions also give ``sample_block`` (N,)
        and the commanded pose ``commanded_G``, ``commanded_n`` (N, 3) (FK warm start).
    blocks : sequence of Block
        The program's blocks, as given to the interpolator.
    stride : int
        Measure every ``stride``-th sample (1 = all; the compiler measures all).
    """
    meter = DeviationMeter(machine, blocks)
    step = max(1, int(stride))
    if isinstance(source, np.ndarray) or (isinstance(source, (list, tuple)) and source
                                          and not isinstance(source[0], SampleChunk)):
        s = slice(None, None, step)
        meter.add(np.asarray(source, dtype=float).reshape(-1, 6)[s],
                  np.asarray(commanded_G, dtype=float)[s], np.asarray(commanded_n, dtype=float)[s],
                  np.asarray(sample_block)[s], 0, step)
    else:
        for ch in source:
            meter.add_chunk(ch, step)
    return meter.report()
