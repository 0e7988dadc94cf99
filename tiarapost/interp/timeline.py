"""Turn planned constant-jerk phases into fixed-period sample chunks, with bounded memory.

The planner appends each block's phases (durations and per-slide jerk, with the slides' state at
the block start). Besides the six slides every motion block carries its *pose progress* ``s(t)``:
the block's own single move of unit length with the same time parameters, which takes the
commanded pose from the block's start to its end. The commanded pose is the superposition
``G(t) = G_0 + Σ_k s_k(t) ΔG_k`` (likewise ``n``, renormalised). Inside block ``k``'s interval that
is ``G_end,k + (s_k − 1) ΔG_k`` plus the *tails* ``(s_j − 1) ΔG_j`` of earlier blended blocks whose
pose is still decelerating, so each phase is one cubic in time for all 30 output columns
``[p | v | a | j | G | n]``.

Pending blocks are integrated together (segmented cumulative sums, eqs 5.3–5.5) when a chunk is
due; samples are evaluated by :func:`~tiarapost.interp.scurve.eval_phases` (a small matrix product
per long phase, one gather for the short ones). Every sample earlier than the end of the
last planned block is final; :meth:`Timeline.chunks` emits them ``chunk_samples`` at a time and
forgets the phases behind them.
"""
from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from ..samples import SampleChunk
from .scurve import (SCurveTimes, eval_phases, first_sample_at_or_after, integrate_segments,
                     seg_excl_cumsum)

#: a sample time within this fraction of a period of the motion end counts as the end
SAMPLE_TIME_EPS = 1e-9
#: output columns: position, velocity, acceleration, jerk (6 each), G, n (3 each)
_G, _N, _COLS = 24, 27, 30
_EMPTY4 = np.zeros((0, 4, _COLS))
#: ``(16, 4)``: row ``4 r + q`` picks derivative ``q + r`` of ``[p, v, a, j]`` over ``r!``, the
#: coefficient of ``τ^r`` in derivative ``q`` of a constant-jerk phase
_TAYLOR = np.array([[1.0 / math.factorial(r) if s == q + r else 0.0 for s in range(4)]
                    for r in range(4) for q in range(4)])


class Timeline:
    """Buffer of planned motion, emitted as :class:`SampleChunk` of ≤ ``chunk_samples``."""

    def __init__(self, period_s: float, chunk_samples: int, G0: np.ndarray, n0: np.ndarray):
        self.period_s = float(period_s)
        self.chunk_samples = int(chunk_samples)
        self._pending: list[tuple] = []
        self._pose_end = np.concatenate([np.asarray(G0, float), np.asarray(n0, float)])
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
        self._t_committed = 0.0
        #: when the last pose tail ends: a blended block's pose decelerates over its own
        #: ``t_a`` after its interval, which can outlast a short next block and the motion
        self._t_pose_end = 0.0

    @property
    def samples_emitted(self) -> int:
        return self._k_next

    def add(self, t0: float, durations: np.ndarray, jerk: np.ndarray, p: np.ndarray,
            v: np.ndarray, block: int, line: int, times: SCurveTimes | None = None,
            dG: np.ndarray | None = None, dn: np.ndarray | None = None,
            stop: bool = True) -> None:
        """Append one block: phases (M,) s and jerk (M, 6) from slide state ``p``, ``v`` (a = 0).

        A motion block also passes its ``times`` and pose change ``dG``, ``dn`` (3,); ``stop`` is
        False when it blends into the next block (its pose progress then has a tail).
        """
        if len(durations) == 0:
            return
        d = np.zeros(6) if times is None or times.t_m <= 0.0 else np.concatenate([dG, dn])
        self._pose_end = self._pose_end + d
        self._pending.append((t0, durations, jerk, p, v, block, line, times, d, stop,
                              self._pose_end))
        self._t_committed = float(t0 + durations.sum())
        if d.any() and not stop and times.t_s > 0.0:
            self._t_pose_end = max(self._t_pose_end, self._t_committed + times.t_a)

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
            self._compile()
            yield self._emit(n)
            if final and self._k_next >= k_stop:
                return

    # --------------------------------------------------------------------------- internals
    def _compile(self) -> None:
        """Integrate the pending blocks together and append their phase coefficients."""
        if not self._pending:
            return
        pend, self._pending = self._pending, []
        counts = np.array([len(x[1]) for x in pend])
        offs = np.cumsum(counts) - counts                                 # block's first phase
        first = np.repeat(offs, counts)
        dt = np.concatenate([x[1] for x in pend])
        # 7 integrated columns: six slides and the pose progress s
        jerk = np.zeros((len(dt), 7))
        jerk[:, :6] = np.concatenate([x[2] for x in pend])
        p0 = np.zeros((len(pend), 7))
        v0 = np.zeros((len(pend), 7))
        p0[:, :6] = [x[3] for x in pend]
        v0[:, :6] = [x[4] for x in pend]
        tails = []
        for i, x in enumerate(pend):
            times, d, stop = x[7], x[8], x[9]
            if d.any():
                k = times.jerk_scale / times.t_m                           # s: v_c = 1/t_m
                jerk[offs[i]:offs[i] + counts[i], 6] = _unit_jerk(times, k, stop)
                if not stop and times.t_s > 0.0:
                    tails.append((x[0] + float(x[1].sum()), times, k, d))
        t_start = np.repeat([x[0] for x in pend], counts) + seg_excl_cumsum(dt, first)
        labels = np.repeat(np.array([[x[5] for x in pend], [x[6] for x in pend]], np.int32),
                           counts, axis=1)
        p_s, v_s, a_s = integrate_segments(dt, jerk, first, np.repeat(p0, counts, axis=0),
                                           np.repeat(v0, counts, axis=0))
        # coefficients of τ^r for [p | v | a | j] of the slides and for s: one product (eqs 5.2–5.5)
        y = _TAYLOR @ np.stack([p_s, v_s, a_s, jerk], axis=1)          # (M, 16, 7)
        c = np.empty((len(dt), 4, _COLS))
        c[:, :, :_G] = y[:, :, :6].reshape(len(dt), 4, _G)
        # pose: G_end,k + (s − 1) ΔG_k (ΔG_k = 0 for dwells and holds)
        d = np.repeat(np.array([x[8] for x in pend]), counts, axis=0)
        np.multiply(y[:, 0::4, 6:], d[:, None, :], out=c[:, :, _G:])
        c[:, 0, _G:] += np.repeat(np.array([x[10] for x in pend]), counts, axis=0) - d
        reo = np.repeat([bool(x[8][3:].any()) for x in pend], counts)
        self._append(t_start, c, labels, reo)
        if tails:
            self._add_tails(tails)

    def _add_tails(self, tails: list) -> None:
        """Decelerating pose of blended blocks after their interval: ``(s − 1) Δ`` pieces.

        Each tail is phases 5–7 of the block's unit single move (jerk ``−k, 0, +k``), starting
        from ``s = (t_a/2 + t_c)/t_m`` (eqs 5.12, 5.13) at velocity ``1/t_m``.
        """
        t_tail = np.array([x[0] for x in tails])
        ts = np.array([x[1].t_s for x in tails])
        tl = np.array([x[1].t_l for x in tails])
        ta, tc, tm = 2 * ts + tl, np.array([x[1].t_c for x in tails]), \
            np.array([x[1].t_m for x in tails])
        k = np.array([x[2] for x in tails])
        d = np.array([x[3] for x in tails])
        durs = np.stack([ts, tl, ts], axis=1)
        jk = np.stack([-k, 0 * k, k], axis=1)
        keep = durs > 0.0
        counts = keep.sum(axis=1)
        offs = np.cumsum(counts) - counts
        first = np.repeat(offs, counts)
        dt, j = durs[keep], jk[keep][:, None]
        s0 = np.repeat((0.5 * ta + tc) / tm, counts)[:, None]
        v0 = np.repeat(1.0 / tm, counts)[:, None]
        p_s, v_s, a_s = integrate_segments(dt, j, first, s0, v0, 0.0)
        t0 = np.repeat(t_tail, counts) + seg_excl_cumsum(dt, first)
        poly = np.stack([p_s[:, 0] - 1.0, v_s[:, 0], a_s[:, 0] / 2, j[:, 0] / 6], axis=1)
        self._tail_t0 = np.concatenate([self._tail_t0, t0])
        k = first_sample_at_or_after(np.stack([t0, t0 + dt]), self.period_s)
        self._tail_k = np.concatenate([self._tail_k, k], axis=1)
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

    def _emit(self, n: int) -> SampleChunk:
        k0, T = self._k_next, self.period_s
        buf = np.empty((n, _COLS))
        bounds = np.empty(len(self._k) + 1, np.int64)       # phase i: rows bounds[i]:bounds[i+1]
        np.subtract(self._k, k0, out=bounds[:-1])
        np.minimum(bounds, n, out=bounds)           # phases after the chunk: no rows
        np.maximum(bounds, 0, out=bounds)
        bounds[0], bounds[-1] = 0, n                # (the first phase holds sample k0)
        starts, ends = bounds[:-1], bounds[1:]
        eval_phases(starts, ends, self._c, buf, (k0 + starts) * T - self._t0, period=T)
        rows = ends - starts
        labels = np.repeat(self._labels, rows, axis=1)                  # block, line
        renorm = np.repeat(self._reo, rows) if self._reo.any() else None
        if len(self._tail_t0):
            ts, te = np.clip(self._tail_k - k0, 0, n)
            eval_phases(ts, te, self._tail_c, buf[:, _G:], (k0 + ts) * T - self._tail_t0,
                        period=T, accumulate=True)
            for a, b in zip(ts[(te > ts) & self._tail_reo], te[(te > ts) & self._tail_reo]):
                if renorm is None:
                    renorm = np.zeros(n, bool)
                renorm[a:b] = True
        if renorm is not None and renorm.any():
            nv = buf[renorm, _N:]
            buf[renorm, _N:] = nv / np.sqrt(np.einsum("ij,ij->i", nv, nv))[:, None]
        self._k_next = k0 + n
        keep = max(int(np.searchsorted(self._k, self._k_next, side="right")) - 1, 0)
        if keep:
            self._t0, self._k, self._c = self._t0[keep:], self._k[keep:], self._c[keep:]
            self._labels, self._reo = self._labels[:, keep:], self._reo[keep:]
        if len(self._tail_t0):
            live = self._tail_k[1] > self._k_next
            self._tail_t0, self._tail_k = self._tail_t0[live], self._tail_k[:, live]
            self._tail_c, self._tail_reo = self._tail_c[live], self._tail_reo[live]
        return SampleChunk(k0=k0, position=buf[:, 0:6], velocity=buf[:, 6:12],
                           acceleration=buf[:, 12:18], jerk=buf[:, 18:24], block=labels[0],
                           line=labels[1], G=buf[:, _G:_N], n=buf[:, _N:])


def _unit_jerk(times: SCurveTimes, k: float, stop: bool) -> np.ndarray:
    """Jerk of the pose progress ``s`` over the block's own phases (zero-length ones dropped)."""
    durs = [times.t_s, times.t_l, times.t_s, times.t_c]
    jk = [k, 0.0, -k, 0.0]
    if stop:
        durs += [times.t_s, times.t_l, times.t_s]
        jk += [-k, 0.0, k]
    return np.array(jk)[np.array(durs) > 0.0]
