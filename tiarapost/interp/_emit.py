"""Cartesian mode's sample emission: the state carried from one look-ahead window to the
next (clock, path state, jerk-filter history, the last samples) with the central-difference
stencils that turn IK positions into velocity, acceleration and jerk (:class:`WindowState`),
and the per-block bookkeeping of which samples belong to which block (:class:`BlockRecorder`).
"""
from __future__ import annotations

import numpy as np

from ..kinematics import inverse_slides
from ..samples import SampleChunk
from .base import BlockTimings, InterpLimits, InterpSummary
from .pieces import PieceArrays


#: the stream starts with this many sample periods at rest (sample 0 then has v = a = j = 0)
START_REST_SAMPLES = 2
#: a window's σ is taken relative to a multiple of this (mm, a power of two) ...
SIGMA_REF_STEP_MM = 1024.0
#: ... chosen anew once the path has moved this far from it (mm)
SIGMA_REF_SPAN_MM = 4096.0


#: rows of 6 reduced together by :func:`_abs_column_max`
PEAK_FOLD_ROWS = 16


def _abs_column_max(D: np.ndarray) -> np.ndarray:
    """max |D| over axis 1 of D (3, m, 6) → (3, 6). A reduction over the middle axis runs
    along a stride of 6; folded as (3, m / 16, 96) it runs along contiguous rows (5× faster)."""
    A = np.abs(D)
    m = A.shape[1]
    k = m // PEAK_FOLD_ROWS * PEAK_FOLD_ROWS
    if not k:
        return A.max(axis=1)
    w = PEAK_FOLD_ROWS * A.shape[2]
    r = A[:, :k].reshape(3, k // PEAK_FOLD_ROWS, w).max(axis=1)
    r = r.reshape(3, PEAK_FOLD_ROWS, A.shape[2]).max(axis=1)
    return np.maximum(r, A[:, k:].max(axis=1)) if k < m else r


class WindowState:
    """Carried between windows: clock, path state, filter history, the last samples."""

    def __init__(self, nf: int):
        self.t = 0.0
        # the clock as t = t_k · T + t_off (t_off small): sample times are taken relative to
        # sample t_k, so they keep their precision however long the program runs
        self.t_k = 0
        self.t_off = 0.0
        # σ of the filter history (and of a window's samples) relative to sigma_ref, a multiple
        # of SIGMA_REF_STEP_MM (exact differences): σ keeps its precision however long the path
        self.sigma_ref = 0.0
        self.k_next = 0
        self.k_next_emit = 0
        self.sigma = 0.0
        self.v = 0.0
        self.sigma_f_last = 0.0
        self.hist = np.zeros(max(nf - 1, 0))
        self.q_tail = None
        self.meta_tail = None
        self.peaks = np.zeros((3, 6))
        self.max_ratio = 0.0

    def start(self, machine, pa: PieceArrays, T: float) -> None:
        """Rest at the first pose: the motion starts at ``t = START_REST_SAMPLES · T``, so
        sample 0 and its two neighbours on each side hold ``q0`` and sample 0 has v = a = j = 0."""
        self.t = START_REST_SAMPLES * T
        self.t_k, self.t_off = 0, self.t
        G, n, _ = pa.pose(np.array([pa.sigma0[0]]))
        q0 = inverse_slides(machine, G, n)       # the same IK as every later sample
        self.sigma = self.sigma_f_last = float(pa.sigma0[0])
        self.sigma_ref = 0.0
        self.hist[:] = self.sigma
        self.q_tail = np.repeat(q0, 2, axis=0)
        self.meta_tail = (np.repeat(G, 2, axis=0), np.repeat(n, 2, axis=0),
                          np.full(2, pa.block[0], np.int32), np.full(2, pa.line[0], np.int32),
                          np.full(2, self.sigma))

    def copy(self) -> "WindowState":
        c = WindowState.__new__(WindowState)
        c.__dict__ = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                      for k, v in self.__dict__.items()}
        return c

    def push(self, q, G, n, block, line, sf, T, lim: InterpLimits, final: bool):
        """Append samples; emit those with two neighbours on each side (central differences).

        Returns the chunk (or None), the per-sample limit ratio max(|j|/J, |a|/A, |v|/V) and the
        path parameter of the emitted samples.
        """
        new = (G, n, block.astype(np.int32), line.astype(np.int32), sf)
        meta = [np.concatenate([old, x]) for old, x in zip(self.meta_tail, new)]
        Q = np.concatenate([self.q_tail, q])
        if final:  # the motion has settled: hold the last position for the stencils
            Q = np.concatenate([Q, Q[-1:], Q[-1:]])
        L = len(Q)
        m = L - 4
        chunk, ratio, sf_e = None, np.zeros(0), np.zeros(0)
        if m > 0:
            e = slice(2, L - 2)
            # jerk, acceleration, velocity in one (3, m, 6) array: one reduction for the peaks
            D = np.empty((3, m, 6))
            d1 = np.subtract(Q[3:L - 1], Q[1:L - 3], out=D[2])
            np.subtract(Q[4:], Q[:L - 4], out=D[0])
            D[0] -= 2.0 * d1
            D[0] *= 0.5 / T**3
            np.add(Q[3:L - 1], Q[1:L - 3], out=D[1])
            D[1] -= 2.0 * Q[2:L - 2]
            D[1] *= 1.0 / (T * T)
            D[2] *= 0.5 / T
            jerk, acc, vel = D
            # the acceleration's change over one period, from the sample before the first
            # (Q[0:3], the same stencil as when it was emitted): verify bounds it by J·T, and
            # at a jerk step it exceeds the central jerk's J·T by up to ≈ 7 %
            step = np.empty((m, 6))
            np.subtract(acc[:1], (Q[2] - 2.0 * Q[1] + Q[0]) * (1.0 / (T * T)), out=step[:1])
            np.subtract(acc[1:], acc[:-1], out=step[1:])
            np.abs(step, out=step)
            step *= 1.0 / T
            # views of this push's fresh arrays (the tails kept below are copies)
            chunk = SampleChunk(k0=self.k_next_emit, position=Q[e], velocity=vel,
                                acceleration=acc, jerk=jerk, block=meta[2][e],
                                line=meta[3][e], G=meta[0][e], n=meta[1][e])
            self.k_next_emit += m
            lim3 = np.array([lim.jerk_mm_s3, lim.accel_mm_s2, lim.vel_mm_s])
            pk = _abs_column_max(D)
            np.maximum(self.peaks, pk, out=self.peaks)
            peak = max(float(np.max(pk / lim3[:, None])), float(step.max()) / lim3[0])
            self.max_ratio = max(self.max_ratio, peak)
            if peak > 1.0:   # per-sample ratios only when something is over a limit
                ratio = np.maximum.reduce([np.abs(jerk).max(axis=1) / lim3[0],
                                           step.max(axis=1) / lim3[0],
                                           np.abs(acc).max(axis=1) / lim3[1],
                                           np.abs(vel).max(axis=1) / lim3[2]])
            else:
                ratio = np.zeros(m)
            sf_e = meta[4][e]
        self.q_tail = Q[L - 4:].copy()      # (after the final push: the settled end position)
        k = len(meta[0]) - 4
        self.meta_tail = tuple(x[k:].copy() for x in meta)
        return chunk, ratio, sf_e


class BlockRecorder:
    """Per-block bookkeeping, one row of 8 float64 per block (64 bytes): index, line, programmed
    length and feed, first and last sample attributed to the block, and the record of the
    block's fastest planned point: speed / feed and what limited it (:mod:`.limiter`)."""

    def __init__(self) -> None:
        self.rows = np.empty((1024, 8))
        self.n = 0

    def add(self, rows: np.ndarray) -> None:
        """Record blocks: rows (B, 4) of index, line, programmed length (mm), feed (mm/s)."""
        need = self.n + len(rows)
        if need > len(self.rows):
            grown = np.empty((max(need, 2 * len(self.rows)), 8))
            grown[:self.n] = self.rows[:self.n]
            self.rows = grown
        self.rows[self.n:need, :4] = rows
        self.rows[self.n:need, 4:] = -1.0
        self.n = need

    def note(self, block: np.ndarray, ratio: np.ndarray, code: np.ndarray) -> None:
        """Planned points ``(block index, speed / feed, limiter code)``: each block keeps its
        fastest."""
        if not len(block) or not self.n:
            return
        idx = self.rows[:self.n, 0]
        pos = np.clip(np.searchsorted(idx, block), 0, self.n - 1)
        ok = idx[pos] == block
        pos, ratio, code = pos[ok], ratio[ok], code[ok]
        order = np.lexsort((ratio, pos))
        pos, ratio, code = pos[order], ratio[order], code[order]
        last = np.concatenate([pos[1:] != pos[:-1], [True]])
        pos, ratio, code = pos[last], ratio[last], code[last]
        better = ratio > self.rows[pos, 6]
        self.rows[pos[better], 6] = ratio[better]
        self.rows[pos[better], 7] = code[better]

    def mark(self, chunk: SampleChunk) -> None:
        b = chunk.block
        if not len(b):
            return
        change = np.flatnonzero(np.concatenate([[True], b[1:] != b[:-1]]))
        ends = np.concatenate([change[1:], [len(b)]]) - 1
        idx = self.rows[:self.n, 0]
        pos = np.searchsorted(idx, b[change])          # blocks arrive in program order
        pos = np.clip(pos, 0, self.n - 1)
        ok = idx[pos] == b[change]
        pos, first, last = pos[ok], (chunk.k0 + change)[ok], (chunk.k0 + ends)[ok]
        rows = self.rows
        rows[pos, 4] = np.where(rows[pos, 4] < 0, first, rows[pos, 4])
        rows[pos, 5] = np.maximum(rows[pos, 5], last)

    def summary(self, samples, duration, peaks, end_err, limits, T) -> InterpSummary:
        rows = self.rows[:self.n]
        idx = rows[:, 0].astype(np.int64)
        first, last = rows[:, 4], rows[:, 5]
        has = first >= 0
        t_start = np.where(has, first * T, np.nan)
        t_m = np.where(has, (last - first + 1) * T, 0.0)
        ach = np.where(t_m > 0, rows[:, 2] / np.where(t_m > 0, t_m, 1.0), 0.0)
        z = np.zeros(len(idx))
        # blocks without a planned point of their own (shorter than the node spacing) take the
        # record of the block before them
        code = rows[:, 7].astype(np.int64)
        moves = has & (rows[:, 2] > 0.0)
        known = np.where((code >= 0) | ~moves, np.arange(len(code)), -1)
        prev = np.maximum.accumulate(known) if len(code) else known
        code = np.where(moves & (code < 0) & (prev >= 0), code[np.maximum(prev, 0)], code)
        bt = BlockTimings(index=idx, line=rows[:, 1].astype(np.int64), t_start_s=t_start,
                          t_m_s=t_m, t_s_s=z, t_l_s=z, t_c_s=z, feed_mm_s=rows[:, 3].copy(),
                          feed_achieved_mm_s=ach, iterations=z.astype(np.int64),
                          limiter=code.astype(np.int8))
        return InterpSummary(mode="cartesian", samples=int(samples), duration_s=float(duration),
                             peak_jerk_mm_s3=peaks[0].copy(), peak_accel_mm_s2=peaks[1].copy(),
                             peak_vel_mm_s=peaks[2].copy(), end_error_mm=end_err, blocks=bt,
                             limits=limits)
