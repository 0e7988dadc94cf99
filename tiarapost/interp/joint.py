"""The thesis' interpolator ("joint" mode, chapter 5): straight joint-space moves between block ends.

Per block (§5.2.4): inverse kinematics at the start and end pose only, the common move time
``t_m = |ΔG| / F`` (eq 5.7), per-axis displacement (eq 5.8), and one set of S-curve time
parameters for all six slides from the largest velocity change (eqs 5.17–5.24). Exact-stop blocks
(G61) are the single moves of §5.3; consecutive blended blocks (G64) follow §5.4 with its
convergence loop (eqs 5.25–5.28). Rules where the thesis is silent are in docs/interpolation.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import islice
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import NumericalError, ProgramError
from ..samples import SampleChunk
from .base import BlockTimings, IKFunction, InterpLimits, InterpSummary
from .scurve import (LIMIT_REL_TOL, SCurveTimes, acceleration_times, blend_target_velocity,
                     min_move_time, move_phases)
from .timeline import Timeline

#: default samples per emitted chunk (1.2 s at 0.3 ms; its 1 MB buffer stays in cache)
CHUNK_SAMPLES = 4096
#: blocks whose inverse kinematics is evaluated in one vectorised call
IK_BATCH_BLOCKS = 1024
#: a block moving the tool tip less than this is a pure reorientation (t_m from the slides)
ZERO_LENGTH_MM = 1e-9
#: t_m grows by this factor (≥) each time a blended block breaks t_a ≤ t_m (short move)
STRETCH_FACTOR = 1.001
#: t_m grows by this factor when the §5.4 loop diverges (t_m far below t_a)
DIVERGED_STRETCH = 1.5
#: give up stretching a block after this many rounds
MAX_STRETCH_ROUNDS = 200


@dataclass(frozen=True)
class _Item:
    block: Block
    lam_start: np.ndarray  # (6,) IK of the start pose, mm from home
    lam_end: np.ndarray    # (6,) IK of the end pose
    is_motion: bool = field(init=False)
    is_null: bool = field(init=False)
    """A motion block that moves neither the tool tip nor any slide."""

    def __post_init__(self) -> None:
        motion = self.block.kind != "dwell"
        object.__setattr__(self, "is_motion", motion)
        object.__setattr__(self, "is_null", motion and float(
            abs(self.lam_end - self.lam_start).max()) < ZERO_LENGTH_MM
            and self.block.length_mm < ZERO_LENGTH_MM)


class JointInterpolator:
    """Thesis-mode interpolator (implements :class:`~tiarapost.interp.Interpolator`).

    Parameters
    ----------
    ik : callable
        ``ik(G (N,3), n (N,3)) -> (N,6)`` slide displacements from home, mm.
    limits : InterpLimits
    chunk_samples : int
        Maximum samples per yielded :class:`SampleChunk`.
    thesis_short_moves : bool
        False (default): a block whose feed would break ``v_peak`` or need ``t_a > t_m`` has its
        move time stretched (the feed lowered) so every slide stays within ``J``, ``a``, ``v``.
        True: the thesis verbatim, short-move rules 5.22–5.24 and no velocity check (limits can be
        exceeded; used to reproduce the thesis).
    """

    mode = "joint"

    def __init__(self, ik: IKFunction, limits: InterpLimits, chunk_samples: int = CHUNK_SAMPLES,
                 thesis_short_moves: bool = False):
        if int(chunk_samples) < 1:
            raise ValueError("chunk_samples must be ≥ 1")
        self.ik = ik
        self.limits = limits
        self.chunk_samples = int(chunk_samples)
        self.thesis_short_moves = bool(thesis_short_moves)
        self.summary: InterpSummary | None = None

    # ------------------------------------------------------------------ public
    def generate(self, blocks: Iterable[Block]) -> Iterator[SampleChunk]:
        """Yield the program's samples in chunks; sets :attr:`summary` when exhausted."""
        self.summary = None
        lim = self.limits
        rec = _Recorder()
        items = self._with_ik(blocks, rec)
        first = next(items, None) or rec.first_null   # only null blocks: one sample at rest
        if first is None:
            self.summary = rec.summary(self.mode, 0, 0.0, np.zeros(6), np.zeros(6), np.zeros(6),
                                       0.0, lim)
            return
        G0, n0 = first.block.start.arrays()
        tl = Timeline(lim.sample_period_s, self.chunk_samples, G0, n0 / np.linalg.norm(n0))
        t, p, v = 0.0, first.lam_start.astype(float).copy(), np.zeros(6)
        peak_v, peak_a, peak_j = np.zeros(6), np.zeros(6), np.zeros(6)
        last = first
        for item, nxt in _pairs(first, items):
            last = item
            b = item.block
            if item.is_null:
                continue
            if not item.is_motion:
                rec.add(b, t, 0.0, None, 0)
                if b.dwell_s > 0.0:
                    tl.add(t, np.array([b.dwell_s]), np.zeros((1, 6)), p, v, b.index, b.line)
                    t += b.dwell_s
                if nxt is not None:     # the last block is compiled with the final hold
                    yield from tl.chunks()
                continue
            blend_out = (b.blend == "blended" and b.stop is None and nxt is not None
                         and nxt.is_motion)
            p_move = item.lam_end - item.lam_start                        # eq 5.8
            p_rem = item.lam_end - p                                      # P_disp − P_ini
            dG_vec = np.subtract(b.end.G, b.start.G)
            dG = float(np.sqrt(dG_vec @ dG_vec))
            t_m = self._move_time(b, dG, p_move, p_rem, v)
            v_c, times, iters = self._plan(p_rem, v, p_move, t_m, b)
            durs, jerk = move_phases(v, v_c, times, stop=not blend_out)
            tl.add(t, durs, jerk, p, v, b.index, b.line, times, dG_vec,
                   np.subtract(b.end.n, b.start.n), stop=not blend_out)
            rec.add(b, t, dG, times, iters)
            # exact peaks of this block (monotone S transitions, eqs 5.10, 5.11)
            dv = np.abs(v_c - v) if blend_out else np.maximum(np.abs(v_c - v), np.abs(v_c))
            np.maximum(peak_j, np.abs(jerk).max(axis=0), out=peak_j)
            if times.t_s + times.t_l > 0.0:
                np.maximum(peak_a, dv / (times.t_s + times.t_l), out=peak_a)
            np.maximum(peak_v, np.maximum(np.abs(v), np.abs(v_c)), out=peak_v)
            # end state in closed form: eqs 5.12, 5.13 (blended) and 5.16 (return to stop)
            p = p + 0.5 * (v + v_c) * times.t_a + v_c * times.t_c
            if blend_out:
                v = v_c                                                   # a = 0 at block ends
            else:
                p = p + 0.5 * v_c * times.t_a
                v = np.zeros(6)
            t += float(durs.sum())
            if nxt is not None:
                yield from tl.chunks()
        # hold the final state from the end of motion on (the last sample may fall after it)
        tl.add(t, np.array([lim.sample_period_s]), np.zeros((1, 6)), p, v, last.block.index,
               last.block.line)
        tl.commit(t)
        yield from tl.chunks(final=True)
        end_err = float(np.max(np.abs(p - last.lam_end)))
        self.summary = rec.summary(self.mode, tl.samples_emitted, t, peak_j, peak_a, peak_v,
                                   end_err, lim)

    # ----------------------------------------------------------------- helpers
    def _with_ik(self, blocks: Iterable[Block], rec: "_Recorder") -> Iterator[_Item]:
        """Blocks with IK at their start and end pose, one vectorised call per batch.

        Null blocks (a motion block that moves neither the tool tip nor any slide) are recorded
        and dropped here, so the look-ahead sees only blocks that take time.
        """
        it = iter(blocks)
        while batch := list(islice(it, IK_BATCH_BLOCKS)):
            G = np.array([b.start.G for b in batch] + [b.end.G for b in batch], dtype=float)
            n = np.array([b.start.n for b in batch] + [b.end.n for b in batch], dtype=float)
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            lam = np.asarray(self.ik(G, n), dtype=float)
            if lam.shape != (2 * len(batch), 6):
                raise NumericalError(f"inverse kinematics returned shape {lam.shape}, "
                                     f"expected {(2 * len(batch), 6)}")
            if not np.all(np.isfinite(lam)):
                bad = batch[int(np.flatnonzero(~np.isfinite(lam).all(axis=1))[0]) % len(batch)]
                raise NumericalError(f"inverse kinematics is not finite for block {bad.index} "
                                     f"(line {bad.line})")
            for i, b in enumerate(batch):
                item = _Item(b, lam[i], lam[len(batch) + i])
                if item.is_null:
                    rec.add(b, np.nan, 0.0, None, 0)
                    if rec.first_null is None:
                        rec.first_null = item
                    continue
                yield item

    def _move_time(self, b: Block, dG: float, p_move: np.ndarray, p_rem: np.ndarray,
                   v_prev: np.ndarray) -> float:
        """Eq 5.7, the reorientation rule, and (limit mode) the single-move lower bound."""
        if not (math.isfinite(b.feed_mm_s) and b.feed_mm_s > 0.0):
            raise ProgramError("<program>", b.line, b.column,
                               f"{b.kind} block {b.index} has feed {b.feed_mm_s!r} mm/s; "
                               f"it must be positive")
        if dG >= ZERO_LENGTH_MM:
            t_m = dG / b.feed_mm_s                                        # eq 5.7
        else:  # pure reorientation: F is the speed of the slide that moves farthest
            t_m = float(abs(p_move).max()) / b.feed_mm_s
        if self.thesis_short_moves:
            return t_m
        lim = self.limits
        if not v_prev.any():    # single-move start: the exact lower bound
            return max(t_m, min_move_time(float(abs(p_rem).max()), lim.jerk_mm_s3,
                                          lim.accel_mm_s2, lim.vel_mm_s))
        # blended start: dv_max ≥ max|v_prev|/2 (eq 5.17), so t_a ≥ t_a(max|v_prev|/2) ≤ t_m
        t_s, t_l = acceleration_times(0.5 * float(abs(v_prev).max()), lim.jerk_mm_s3,
                                      lim.accel_mm_s2)
        return max(t_m, 2.0 * t_s + t_l)

    def _plan(self, p_rem: np.ndarray, v_prev: np.ndarray, p_move: np.ndarray, t_m: float,
              b: Block) -> tuple[np.ndarray, SCurveTimes, int]:
        """Target velocity and times (§5.4 loop), stretching ``t_m`` until the limits hold."""
        lim = self.limits
        total = 0
        for _ in range(MAX_STRETCH_ROUNDS):
            try:
                v_c, times, iters, _ = blend_target_velocity(
                    p_rem, v_prev, p_move, t_m, lim.jerk_mm_s3, lim.accel_mm_s2, lim.blu_mm,
                    short_moves=self.thesis_short_moves)
            except NumericalError:
                if self.thesis_short_moves:
                    raise
                t_m *= DIVERGED_STRETCH                    # loop diverged: t_m ≪ t_a
                continue
            total += iters
            if self.thesis_short_moves:
                return v_c, times, total
            v_max = float(abs(v_c).max())
            if v_max > lim.vel_mm_s * (1.0 + LIMIT_REL_TOL):
                t_m *= v_max / lim.vel_mm_s * (1.0 + LIMIT_REL_TOL)
                continue
            if times.t_c < -LIMIT_REL_TOL * t_m:                           # short move
                t_m = max(times.t_a, t_m) * STRETCH_FACTOR
                continue
            if times.t_c < 0.0:     # within LIMIT_REL_TOL of t_a = t_m
                times = SCurveTimes(times.t_s, times.t_l, 0.0, times.t_m)
            return v_c, times, total
        raise NumericalError(f"block {b.index} (line {b.line}): no move time found that keeps "
                             f"the slides within their limits")


def _pairs(first: _Item, rest: Iterator[_Item]) -> Iterator[tuple[_Item, _Item | None]]:
    """``(item, next item)`` with one block of look-ahead."""
    cur = first
    for nxt in rest:
        yield cur, nxt
        cur = nxt
    yield cur, None


class _Recorder:
    """Collects :class:`BlockTimings`: one row of 10 float64 per block (80 bytes)."""

    _FIELDS = ("index", "line", "t_start_s", "t_m_s", "t_s_s", "t_l_s", "t_c_s", "feed_mm_s",
               "feed_achieved_mm_s", "iterations")

    def __init__(self) -> None:
        self._rows = np.empty((1024, len(self._FIELDS)))
        self._n = 0
        self.first_null: _Item | None = None

    def add(self, b: Block, t0: float, dG: float, times: SCurveTimes | None, iters: int) -> None:
        if self._n == len(self._rows):
            self._rows = np.concatenate([self._rows, np.empty_like(self._rows)])
        if times is None:
            row = (b.index, b.line, t0, 0.0, 0.0, 0.0, 0.0, b.feed_mm_s, 0.0, 0)
        else:
            row = (b.index, b.line, t0, times.t_m, times.t_s, times.t_l, times.t_c, b.feed_mm_s,
                   dG / times.t_m if times.t_m > 0 else 0.0, iters)
        self._rows[self._n] = row
        self._n += 1

    def summary(self, mode, samples, duration, pj, pa, pv, end_err, limits) -> InterpSummary:
        rows = self._rows[:self._n]
        rows = rows[np.argsort(rows[:, 0], kind="stable")]
        arrays = {f: rows[:, i] for i, f in enumerate(self._FIELDS)}
        for f in ("index", "line", "iterations"):
            arrays[f] = arrays[f].astype(np.int64)
        return InterpSummary(mode=mode, samples=int(samples), duration_s=float(duration),
                             peak_jerk_mm_s3=pj.copy(), peak_accel_mm_s2=pa.copy(),
                             peak_vel_mm_s=pv.copy(), end_error_mm=end_err,
                             blocks=BlockTimings(**arrays), limits=limits)
