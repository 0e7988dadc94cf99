"""Turn planned constant-jerk phases into fixed-period sample chunks, with bounded memory.

The planner appends blocks in batches: per block its seven phases in the fixed layout of
:func:`~.scurve.block_phases` (durations and per-slide jerk; zero-length phases are dropped),
the slides' state at the block start and the block's time parameters. Besides the six slides
every motion block carries its *pose progress* ``s(t)``: the block's own single move of unit
length with the same time parameters, which takes the commanded pose from the block's start to
its end. The commanded pose is the superposition ``G(t) = G_0 + Σ_k s_k(t) ΔG_k`` (likewise
``n``, renormalised). Inside block ``k``'s interval that is ``G_end,k + (s_k − 1) ΔG_k`` plus the
*tails* ``(s_j − 1) ΔG_j`` of earlier blended blocks whose pose is still decelerating, so each
phase is one cubic in time for all 30 output columns ``[p | v | a | j | G | n]``.

A batch is integrated when it is added (each block's phases by an exclusive cumulative sum along
its own row, eqs 5.3–5.5); samples are evaluated by the C kernel ``_ceval.cubics`` (Horner's rule
in each sample's own ``τ``, one call per chunk for the phases it overlaps and one for the pose
tails; docs/native.md). Every sample earlier than the end of the last planned block is final;
:meth:`Timeline.chunks` emits them ``chunk_samples`` at a time and forgets the phases behind them.
A chunk's buffer is reused for a later chunk once the consumer has released every view of it
(:data:`SPARE_BUFFERS`), so a stream of released chunks does not map and fault in 1 MB each.
"""
from __future__ import annotations

import math
import sys
from typing import Iterator

import numpy as np

from ..samples import SampleChunk
from ._native import cubics
from .phases import excl_cumsum, first_sample_at_or_after, integrate_phases
from .scurve import PHASES_PER_BLOCK, jerk_scale

#: a sample time within this fraction of a period of the motion end counts as the end
SAMPLE_TIME_EPS = 1e-9
#: blocks integrated together (their coefficients: ≈ 5 kB a block)
COMPILE_BLOCKS = 512
#: output columns: position, velocity, acceleration, jerk (6 each), G, n (3 each)
_G, _N, _COLS = 24, 27, 30
_EMPTY4 = np.zeros((0, 4, _COLS))
#: ``1 / r!``: the coefficient of ``τ^r`` in derivative ``q`` of a constant-jerk phase is
#: derivative ``q + r`` over ``r!``
_INV_FACT = np.array([1.0 / math.factorial(r) for r in range(4)])
#: chunk buffers kept for reuse: a chunk's buffer is written again once the consumer has let go
#: of every view of it (a fresh 1 MB buffer costs ≈ 240 page faults, ≈ 25 % of a long move)
SPARE_BUFFERS = 2
#: references to a spare buffer that nobody else holds: the spare list, the loop variable and
#: ``sys.getrefcount``'s argument
_FREE_REFS = 3


class Timeline:
    """Buffer of planned motion, emitted as :class:`SampleChunk` of ≤ ``chunk_samples``."""

    def __init__(self, period_s: float, chunk_samples: int, G0: np.ndarray, n0: np.ndarray,
                 spare: list | None = None):
        self.period_s = float(period_s)
        self.chunk_samples = int(chunk_samples)
        self._pose_end = np.concatenate([np.asarray(G0, float), np.asarray(n0, float)])
        #: added blocks not integrated yet: [next block, arrays of the batch]
        self._pending: list[list] = []
        # compiled phases: start time, its first sample index, coefficients, labels, renormalise
        self._t0 = np.zeros(0)
        self._k = np.zeros(0, np.int64)
        self._c = _EMPTY4
        self._labels = np.zeros((2, 0), np.int32)      # block index, program line
        self._reo = np.zeros(0, bool)
        # pose tail phases: start, first sample at/after start and end, coefficients of (G, n)
        self._tail_t0 = np.zeros(0)
        self._tail_k = np.zeros((2, 0), np.int64)
        self._tail_c = np.zeros((0, 4, 6))
        self._tail_reo = np.zeros(0, bool)
        self._k_next = 0
        #: chunk buffers to reuse (``spare``: shared with the caller's later timelines)
        self._spare: list[np.ndarray] = [] if spare is None else spare
        self._t_committed = 0.0
        #: when the last pose tail ends: a blended block's pose decelerates over its own
        #: ``t_a`` after its interval, which can outlast a short next block and the motion
        self._t_pose_end = 0.0

    @property
    def samples_emitted(self) -> int:
        return self._k_next

    def add(self, t0: np.ndarray, durations: np.ndarray, jerk: np.ndarray, p: np.ndarray,
            v: np.ndarray, labels: np.ndarray, times: np.ndarray, d_pose: np.ndarray,
            stop: np.ndarray) -> None:
        """Append ``B`` blocks (integrated later, :data:`COMPILE_BLOCKS` at a time, as samples
        are due).

        Parameters
        ----------
        t0 : (B,) block start times, s (consecutive: each block starts where the last ended)
        durations, jerk : (B, 7) s and (B, 7, 6) mm/s³, the phases of :func:`~.scurve.block_phases`
            (a dwell or hold: one phase of zero jerk)
        p, v : (B, 6) slide state at each block start (acceleration 0)
        labels : (2, B) block index and program line
        times : (4, B) ``t_s, t_l, t_c, t_m`` (zeros for dwells and holds)
        d_pose : (B, 6) pose change ``(ΔG, Δn)`` of each block (zero for dwells and holds)
        stop : (B,) bool, False where the block blends into the next one (its pose then has a
            tail)
        """
        if not len(t0):
            return
        if len(t0) == 1:                                    # (the cumulative sum of one)
            pose_end = self._pose_end + d_pose
        else:
            pose_end = np.cumsum(np.concatenate([self._pose_end[None], d_pose]), axis=0)[1:]
        self._pose_end = pose_end[-1]
        t_end = t0 + durations.sum(axis=1)
        self._t_committed = float(t_end[-1])
        stop = np.asarray(stop, bool)
        t_s, t_l = times[0], times[1]
        tail = d_pose.any(axis=1) & ~stop & (t_s > 0.0)
        if tail.any():
            self._t_pose_end = max(self._t_pose_end,
                                   float((t_end[tail] + (2.0 * t_s[tail] + t_l[tail])).max()))
        # per-block rows (labels and times transposed), sliced by block when compiled
        arrays = (t0, t_end, durations, jerk, p, v, np.asarray(labels, np.int32).T,
                  np.asarray(times).T, d_pose, stop, pose_end)
        if self._pending and self._pending[-1][0] == 0:     # join a batch not integrated yet
            self._pending[-1][1] = tuple(np.concatenate([x, y])
                                         for x, y in zip(self._pending[-1][1], arrays))
        else:
            self._pending.append([0, arrays])

    def commit(self, t_end: float) -> None:
        """Declare the end of motion (after an open-ended hold phase)."""
        self._t_committed = float(t_end)

    def chunks(self, final: bool = False) -> Iterator[SampleChunk]:
        """Yield every full chunk that is final (and, if ``final``, the rest up to the end)."""
        while self._pending or len(self._t0):
            t_end = max(self._t_committed, self._t_pose_end) if final else self._t_committed
            k_stop = math.ceil(t_end / self.period_s - SAMPLE_TIME_EPS)
            if final:
                k_stop += 1     # the last sample, at or just after the end of motion
            n = min(k_stop - self._k_next, self.chunk_samples)
            if n <= 0 or (not final and n < self.chunk_samples):
                return
            self._compile_until((self._k_next + n) * self.period_s)
            yield self._emit(n)
            if final and self._k_next >= k_stop:
                return

    # --------------------------------------------------------------------------- internals
    def _compile_until(self, t: float) -> None:
        """Integrate the pending blocks that start before ``t``, :data:`COMPILE_BLOCKS` at a
        time (samples before ``t`` need no later block: a block's tail starts at its end)."""
        while self._pending:
            entry = self._pending[0]
            i0, arrays = entry
            t0 = arrays[0]
            if t0[i0] >= t:
                return
            i1 = min(i0 + COMPILE_BLOCKS, len(t0))
            self._compile(*(x[i0:i1] for x in arrays))
            entry[0] = i1
            if i1 == len(t0):
                self._pending.pop(0)

    def _compile(self, t0, t_end, durations, jerk, p, v, labels, times, d_pose, stop,
                 pose_end) -> None:
        """Integrate blocks (each block's phases in order, eqs 5.3–5.5) and append their phase
        coefficients."""
        n_blk = len(t0)
        t_s, t_l, t_c, t_m = times.T
        # 7 integrated columns: six slides and the pose progress s (v_c = 1/t_m, jerk k/t_m);
        # phases first: (7, B, 7)
        has_pose = d_pose.any(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            k_s = np.where(has_pose, jerk_scale(t_s, t_l) / t_m, 0.0)
        jk = np.zeros((PHASES_PER_BLOCK, n_blk, 7))
        jk[:, :, :6] = jerk.transpose(1, 0, 2)
        jk[0, :, 6], jk[2, :, 6] = k_s, -k_s
        jk[4, :, 6] = np.where(stop, -k_s, 0.0)
        jk[6, :, 6] = -jk[4, :, 6]
        p0 = np.zeros((n_blk, 7))
        v0 = np.zeros((n_blk, 7))
        p0[:, :6], v0[:, :6] = p, v
        dt = np.ascontiguousarray(durations.T)
        p_s, v_s, a_s = integrate_phases(dt, jk, p0, v0)
        keep = durations > 0.0                           # (B, 7): block by block, in order
        counts = keep.sum(axis=1)
        t_start = (t0 + excl_cumsum(dt)).T[keep]
        # derivatives [p, v, a, j] at each kept phase's start, block by block, and three zero
        # rows: (M, 7, 7)
        m = len(t_start)
        x = np.zeros((m, 7, 7))
        for q, y in enumerate((p_s, v_s, a_s, jk)):
            x[:, q] = y.transpose(1, 0, 2)[keep]
        # coefficient of τ^r in derivative q (eqs 5.2–5.5): derivative q + r over r!
        c = np.empty((m, 4, _COLS))
        for r in range(4):
            c[:, r, :_G] = x[:, r:r + 4, :6].reshape(m, _G)
            if r > 1:
                c[:, r, :_G] *= _INV_FACT[r]
        # pose: G_end,k + (s − 1) ΔG_k (ΔG_k = 0 for dwells and holds)
        s_poly = x[:, :4, 6] * _INV_FACT
        d = np.repeat(d_pose, counts, axis=0)
        np.multiply(s_poly[:, :, None], d[:, None, :], out=c[:, :, _G:])
        c[:, 0, _G:] += np.repeat(pose_end, counts, axis=0) - d
        reo = np.repeat(d_pose[:, 3:].any(axis=1), counts)
        self._append(t_start, c, np.repeat(labels.T, counts, axis=1), reo)
        tail = has_pose & ~stop & (t_s > 0.0)
        if tail.any():
            self._add_tails(t_end[tail], t_s[tail], t_l[tail], t_c[tail], t_m[tail],
                            k_s[tail], d_pose[tail])

    def _add_tails(self, t_tail, ts, tl, tc, tm, k, d) -> None:
        """Decelerating pose of blended blocks after their interval: ``(s − 1) Δ`` pieces.

        Each tail is phases 5–7 of the block's unit single move (jerk ``−k, 0, +k``), starting
        from ``s = (t_a/2 + t_c)/t_m`` (eqs 5.12, 5.13) at velocity ``1/t_m``.
        """
        ta = 2 * ts + tl
        dt = np.stack([ts, tl, ts])                                     # (3, n)
        jk = np.stack([-k, 0 * k, k])[:, :, None]
        s0 = ((0.5 * ta + tc) / tm)[:, None]
        p_s, v_s, a_s = integrate_phases(dt, jk, s0, (1.0 / tm)[:, None])
        keep = dt.T > 0.0
        counts = keep.sum(axis=1)
        t0 = (t_tail + excl_cumsum(dt)).T[keep]
        kept = lambda x: x[:, :, 0].T[keep]                                # noqa: E731
        j = kept(jk)
        poly = np.stack([kept(p_s) - 1.0, kept(v_s), kept(a_s) / 2, j / 6], axis=1)
        self._tail_t0 = np.concatenate([self._tail_t0, t0])
        kk = first_sample_at_or_after(np.stack([t0, t0 + dt.T[keep]]), self.period_s)
        self._tail_k = np.concatenate([self._tail_k, kk], axis=1)
        self._tail_c = np.concatenate([self._tail_c,
                                       poly[:, :, None] * np.repeat(d, counts, axis=0)[:, None]])
        self._tail_reo = np.concatenate([self._tail_reo,
                                         np.repeat(d[:, 3:].any(axis=1), counts)])

    def _append(self, t0, c, labels, reo) -> None:
        self._t0 = np.concatenate([self._t0, t0])
        self._k = np.concatenate([self._k, first_sample_at_or_after(t0, self.period_s)])
        self._c = np.concatenate([self._c, c])
        self._labels = np.concatenate([self._labels, labels], axis=1)
        self._reo = np.concatenate([self._reo, reo])

    def _buffer(self, n: int) -> np.ndarray:
        """An ``(n, 30)`` buffer for the next chunk: a spare one that no earlier chunk's views
        (the consumer's) still reference, else a new one (kept as a spare)."""
        for b in self._spare:
            if len(b) == n and sys.getrefcount(b) <= _FREE_REFS:
                return b
        buf = np.empty((n, _COLS))
        if n == self.chunk_samples:
            self._spare[:] = [buf] + self._spare[:SPARE_BUFFERS - 1]
        return buf

    def _emit(self, n: int) -> SampleChunk:
        k0, T = self._k_next, self.period_s
        buf = self._buffer(n)
        # the phases that hold samples of this chunk: phase i holds rows bounds[i]:bounds[i+1]
        # (phase 0 holds sample k0, the others start in the chunk: _emit keeps _k[0] <= k0 <
        # _k[1])
        e = max(int(self._k.searchsorted(k0 + n, side="left")), 1)
        bounds = np.empty(e + 1, np.int64)
        np.subtract(self._k[:e], k0, out=bounds[:-1])
        bounds[0], bounds[-1] = 0, n
        starts = bounds[:-1]
        rows = np.diff(bounds)
        cubics(starts, rows, (k0 + starts) * T - self._t0[:e], self._c[:e], T, buf, 0, False)
        if e == 1:
            labels = np.empty((2, n), np.int32)
            labels[0], labels[1] = self._labels[0, 0], self._labels[1, 0]
            renorm = np.ones(n, bool) if self._reo[0] else None
        else:
            labels = np.repeat(self._labels[:, :e], rows, axis=1)      # block, line
            reo = self._reo[:e]
            renorm = np.repeat(reo, rows) if reo.any() else None
        if len(self._tail_t0):
            ts, te = np.minimum(np.maximum(self._tail_k - k0, 0), n)   # (np.clip costs more)
            on = te > ts
            if on.any():
                ts = ts[on]
                # added to the pose columns, where the tails overlap one after the other
                cubics(ts, te[on] - ts, (k0 + ts) * T - self._tail_t0[on], self._tail_c[on], T,
                       buf, _G, True)
                tr = self._tail_reo[on]
                for a, b in zip(ts[tr].tolist(), te[on][tr].tolist()):
                    if renorm is None:
                        renorm = np.zeros(n, bool)
                    renorm[a:b] = True
        if renorm is not None and renorm.any():
            nv = buf[renorm, _N:]
            buf[renorm, _N:] = nv / np.sqrt(np.einsum("ij,ij->i", nv, nv))[:, None]
        self._k_next = k0 + n
        keep = max(int(self._k.searchsorted(self._k_next, side="right")) - 1, 0)
        if keep:
            self._t0, self._k, self._c = self._t0[keep:], self._k[keep:], self._c[keep:]
            self._labels, self._reo = self._labels[:, keep:], self._reo[keep:]
        if len(self._tail_t0):      # forget the tails before the first live one
            live = self._tail_k[1] > self._k_next
            i0 = int(np.argmax(live)) if live.any() else len(live)
            if i0:
                self._tail_t0, self._tail_k = self._tail_t0[i0:], self._tail_k[:, i0:]
                self._tail_c, self._tail_reo = self._tail_c[i0:], self._tail_reo[i0:]
        return SampleChunk(k0=k0, position=buf[:, 0:6], velocity=buf[:, 6:12],
                           acceleration=buf[:, 12:18], jerk=buf[:, 18:24], block=labels[0],
                           line=labels[1], G=buf[:, _G:_N], n=buf[:, _N:])
