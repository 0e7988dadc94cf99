"""Turn planned constant-jerk pieces into fixed-period sample chunks, with bounded memory.

The planner appends, in time order, *pieces* (a :class:`PiecewiseJerk` of the six slides with a
block index and source line per phase) and *pose segments* (one per motion block: the block's
normalised single-move profile ``s(t)`` from 0 to 1 that carries the commanded pose from start to
end). Every sample earlier than the end of the last piece is final; :meth:`Timeline.chunks`
evaluates them in closed form, ``chunk_samples`` at a time, and forgets what lies behind.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..samples import SampleChunk
from .scurve import PiecewiseJerk, SCurveTimes, move_phases

#: a sample time within this fraction of a period of the motion end counts as the end
SAMPLE_TIME_EPS = 1e-9


@dataclass(frozen=True)
class _Piece:
    profile: PiecewiseJerk
    block: np.ndarray  # (M,) int32
    line: np.ndarray   # (M,) int32
    t_end: float


@dataclass(frozen=True)
class _PoseSegment:
    s: PiecewiseJerk   # one axis: normalised progress 0 -> 1
    t0: float
    t_end: float
    dG: np.ndarray     # (3,)
    dn: np.ndarray     # (3,)


class Timeline:
    """Buffer of planned motion, emitted as :class:`SampleChunk` of ≤ ``chunk_samples``."""

    def __init__(self, period_s: float, chunk_samples: int, G0: np.ndarray, n0: np.ndarray):
        self.period_s = float(period_s)
        self.chunk_samples = int(chunk_samples)
        self._pieces: list[_Piece] = []
        self._poses: list[_PoseSegment] = []
        self._G_base = np.asarray(G0, dtype=float).copy()
        self._n_base = np.asarray(n0, dtype=float).copy()
        self._k_next = 0
        self._t_committed = 0.0
        self.peak_jerk = np.zeros(6)
        self.peak_accel = np.zeros(6)
        self.peak_vel = np.zeros(6)

    @property
    def samples_emitted(self) -> int:
        return self._k_next

    def add_piece(self, profile: PiecewiseJerk, t_end: float, block: int, line: int) -> None:
        m = len(profile.t0)
        if m == 0:
            return
        self._pieces.append(_Piece(profile, np.full(m, block, np.int32), np.full(m, line, np.int32),
                                   float(t_end)))
        self._t_committed = float(t_end)

    def add_pose(self, t0: float, times: SCurveTimes, dG: np.ndarray, dn: np.ndarray) -> None:
        """Pose segment of a motion block: ``s`` is the block's single move of unit length."""
        if times.t_m <= 0.0:
            return
        one = np.ones(1) / times.t_m
        durs, jerk = move_phases(np.zeros(1), one, times, stop=True)
        s, end = PiecewiseJerk.integrate(t0, durs, jerk, np.zeros(1), np.zeros(1), np.zeros(1))
        self._poses.append(_PoseSegment(s, float(t0), end[0], np.asarray(dG, float),
                                        np.asarray(dn, float)))

    def chunks(self, final: bool = False) -> Iterator[SampleChunk]:
        """Yield every full chunk that is final (and, if ``final``, the rest up to the end)."""
        while self._pieces:
            if final:
                k_stop = int(np.ceil(self._t_committed / self.period_s - SAMPLE_TIME_EPS)) + 1
            else:  # samples strictly before the committed time
                k_stop = int(np.ceil(self._t_committed / self.period_s - SAMPLE_TIME_EPS))
            n = min(k_stop - self._k_next, self.chunk_samples)
            if n <= 0 or (not final and n < self.chunk_samples):
                return
            yield self._emit(n)
            if final and self._k_next >= k_stop:
                return

    def _emit(self, n: int) -> SampleChunk:
        k0 = self._k_next
        t = (k0 + np.arange(n, dtype=np.int64)) * self.period_s
        pieces = self._pieces
        prof = PiecewiseJerk(np.concatenate([p.profile.t0 for p in pieces]),
                             np.concatenate([p.profile.jerk for p in pieces]),
                             np.concatenate([p.profile.p0 for p in pieces]),
                             np.concatenate([p.profile.v0 for p in pieces]),
                             np.concatenate([p.profile.a0 for p in pieces]))
        pos, vel, acc, jerk = prof.evaluate(t)
        idx = np.clip(np.searchsorted(prof.t0, t, side="right") - 1, 0, len(prof.t0) - 1)
        block = np.concatenate([p.block for p in pieces])[idx]
        line = np.concatenate([p.line for p in pieces])[idx]
        G, nvec = self._pose(t)
        self._k_next = k0 + n
        t_next = self._k_next * self.period_s
        # forget pieces that end before the next sample (keep the last one: it extends to +inf)
        while len(self._pieces) > 1 and self._pieces[0].t_end <= t_next:
            self._pieces.pop(0)
        np.maximum(self.peak_jerk, np.max(np.abs(jerk), axis=0), out=self.peak_jerk)
        np.maximum(self.peak_accel, np.max(np.abs(acc), axis=0), out=self.peak_accel)
        np.maximum(self.peak_vel, np.max(np.abs(vel), axis=0), out=self.peak_vel)
        return SampleChunk(k0=k0, position=pos, velocity=vel, acceleration=acc, jerk=jerk,
                           block=block, line=line, G=G, n=nvec)

    def _pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Commanded pose: base + Σ_k s_k(t) ΔG_k (superposed block profiles), n renormalised."""
        n_t = len(t)
        G = np.broadcast_to(self._G_base, (n_t, 3)).copy()
        nv = np.broadcast_to(self._n_base, (n_t, 3)).copy()
        step = np.zeros((n_t + 1, 6))   # contributions that are complete from a sample onwards
        for seg in self._poses:
            i0 = int(np.searchsorted(t, seg.t0, side="left"))
            i1 = int(np.searchsorted(t, seg.t_end, side="left"))
            if i1 > i0:
                s = np.clip(seg.s.evaluate(t[i0:i1])[0][:, 0], 0.0, 1.0)[:, None]
                G[i0:i1] += s * seg.dG
                nv[i0:i1] += s * seg.dn
            step[i1, :3] += seg.dG
            step[i1, 3:] += seg.dn
        done = np.cumsum(step[:-1], axis=0)
        G += done[:, :3]
        nv += done[:, 3:]
        norm = np.linalg.norm(nv, axis=1, keepdims=True)
        nv /= np.where(norm > 0.0, norm, 1.0)
        t_next = (self._k_next + n_t) * self.period_s if n_t else 0.0
        while self._poses and self._poses[0].t_end <= t_next:
            seg = self._poses.pop(0)
            self._G_base = self._G_base + seg.dG
            self._n_base = self._n_base + seg.dn
        return G, nv
