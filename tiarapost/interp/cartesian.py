"""Cartesian interpolation mode (the default): the tool tip follows the programmed path exactly.

Pipeline per look-ahead window (:mod:`.path` → :mod:`.lookahead` → here):

1. blocks → path pieces (straight parts and G2-continuous corner blends, :func:`.path.build_pieces`);
2. an acceleration-limited path-speed profile ``v(σ)`` under per-slide caps
   (:func:`.lookahead.plan_window`), committed up to a stopping distance before the window end;
3. ``σ(t)`` sampled at ``k T_s`` in closed form (constant ``σ̈`` per node cell, rests at exact
   stops), smoothed by a moving average of ``n_f`` samples — the jerk limit — which re-times but
   never leaves the path;
4. inverse kinematics (eq 3.33) of ``pose(σ_f(k T_s))`` at every sample; slide velocity,
   acceleration and jerk are the central differences of the emitted positions, so the stream is
   self-consistent, and every sample is checked against J, a, v.

If a window's samples break a limit (beyond ``LIMIT_CHECK_REL``) it is re-planned with all caps
scaled by ``RETRY_SCALE`` (the feed gives way), up to ``MAX_RETRIES`` times.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import NumericalError
from ..kinematics import inverse
from ..samples import SampleChunk
from .base import BlockTimings, InterpLimits, InterpSummary
from .lookahead import Budget, PieceArrays, WindowPlan, plan_window
from .path import Piece, build_pieces

#: default samples per emitted chunk (19.7 s at 0.3 ms)
CHUNK_SAMPLES = 65536
#: path length (σ, mm) gathered into one look-ahead window before planning
WINDOW_MM = 400.0
#: a sample may exceed a limit by this fraction (finite-difference round-off) before re-planning
LIMIT_CHECK_REL = 1e-6
#: cap scale applied to a window whose samples broke a limit, and how often
RETRY_SCALE = 0.7
MAX_RETRIES = 6


@dataclass(frozen=True)
class CartesianReport:
    """Cartesian-mode extras of a run.

    ``planned_s`` is the duration of the acceleration-limited (unfiltered) profile; the jerk filter
    adds ``filter_s`` per stop. ``max_limit_ratio`` is the largest of |j|/J, |a|/A, |v|/V over the
    emitted samples; ``retries`` the windows re-planned slower; ``inconsistent_windows`` the
    windows whose start speed exceeded what their own look-ahead allowed.
    """

    planned_s: float
    filter_s: float
    max_limit_ratio: float
    retries: int
    inconsistent_windows: int
    path_length_mm: float


class CartesianInterpolator:
    """Path-exact interpolator (implements :class:`~tiarapost.interp.base.Interpolator`).

    Parameters
    ----------
    machine : Machine
        Nominal model (:func:`tiarapost.machine.load_machine`).
    limits : InterpLimits, optional
        Defaults to the machine file's dynamics and servo.
    path_tolerance_mm : float, optional
        Corner rounding allowed at G64 junctions without a P word (machine default 0.001 mm).
    chunk_samples : int
        Maximum samples per yielded chunk.
    """

    mode = "cartesian"

    def __init__(self, machine, limits: InterpLimits | None = None,
                 path_tolerance_mm: float | None = None, chunk_samples: int = CHUNK_SAMPLES,
                 window_mm: float = WINDOW_MM):
        self.machine = machine
        self.limits = limits or InterpLimits.from_machine(machine.config)
        tol = machine.program.path_tolerance_mm if path_tolerance_mm is None else path_tolerance_mm
        if not (np.isfinite(tol) and tol > 0):
            raise NumericalError(f"path tolerance must be positive, got {tol!r}")
        self.path_tolerance_mm = float(tol)
        self.chunk_samples = int(chunk_samples)
        self.window_mm = float(window_mm)
        self.summary: InterpSummary | None = None
        self.report: CartesianReport | None = None

    # ------------------------------------------------------------------ public
    def generate(self, blocks: Iterable[Block]) -> Iterator[SampleChunk]:
        """Yield the program's samples in chunks; sets :attr:`summary` and :attr:`report`."""
        self.summary = self.report = None
        rec = _Recorder()
        pieces = build_pieces(rec.watch(blocks), self.path_tolerance_mm)
        budget0 = Budget.from_limits(self.limits)
        T = self.limits.sample_period_s
        buf: list[Piece] = []
        exhausted = False
        st = _State(budget0.filter_samples)
        window = self.window_mm
        retries = inconsistent = 0
        planned = 0.0
        while True:
            while not exhausted and (not buf or buf[-1].sigma0 + buf[-1].length
                                     < st.sigma + window):
                p = next(pieces, None)
                if p is None:
                    exhausted = True
                else:
                    buf.append(p)
            if not buf:
                break
            pa = _arrays(buf)
            if st.q_tail is None:
                st.start(self.machine, pa)
            for attempt in range(MAX_RETRIES + 1):
                budget = Budget.from_limits(self.limits, RETRY_SCALE ** attempt)
                plan = plan_window(self.machine, pa, budget, st.sigma, st.v, exhausted)
                if plan is None:
                    break
                out, ratio, trial = self._samples(pa, plan, st, budget)
                if ratio <= 1.0 + LIMIT_CHECK_REL or attempt == MAX_RETRIES:
                    break
                retries += 1
            if plan is None:
                window *= 2.0
                continue
            window = self.window_mm
            inconsistent += int(plan.inconsistent)
            planned += trial.planned
            st = trial
            for chunk in out:
                rec.mark(chunk)
                yield chunk
            if plan.final:
                break
            keep = min(st.sigma_f_last, st.sigma) - 2.0 * budget0.filter_s * float(pa.feed.max()) \
                - 2.0
            while len(buf) > 1 and buf[0].sigma0 + buf[0].length < keep:
                buf.pop(0)
        q_end = st.q_tail[-1] if st.q_tail is not None else np.zeros(6)
        end_err = 0.0
        if buf:
            last = buf[-1]
            G_end, n_end = last.ctrl[-1, :3], last.ctrl[-1, 3:]
            lam = inverse(self.machine, G_end, n_end / np.linalg.norm(n_end)).slides[0]
            end_err = float(np.max(np.abs(q_end - lam)))
        self.summary = rec.summary(st.k_next_emit, st.t, st.peaks, end_err, self.limits, T)
        self.report = CartesianReport(planned, budget0.filter_s, st.max_ratio, retries,
                                      inconsistent, float(buf[-1].sigma0 + buf[-1].length)
                                      if buf else 0.0)

    # ----------------------------------------------------------------- helpers
    def _samples(self, pa: PieceArrays, plan: WindowPlan, st0: "_State", budget: Budget):
        """Samples of one committed window, from a copy of the state (so a retry can discard)."""
        lim = self.limits
        T = lim.sample_period_s
        st = st0.copy()
        sig, v = plan.sigma, plan.v
        h = np.diff(sig)
        M = len(h)
        if np.any(v[:-1] + v[1:] <= 0.0):
            raise NumericalError("cartesian planner: a path cell has zero speed at both ends")
        dur_m = 2.0 * h / (v[:-1] + v[1:])
        acc_m = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * np.maximum(h, 1e-300))
        rest = plan.rest_s.copy()
        rest[0] = 0.0
        rsel = np.flatnonzero(rest > 0.0)
        keys = np.r_[2 * np.arange(M) + 1, 2 * rsel]
        order = np.argsort(keys, kind="stable")
        dur = np.r_[dur_m, rest[rsel]][order]
        s0 = np.r_[sig[:-1], sig[rsel]][order]
        v0 = np.r_[v[:-1], np.zeros(len(rsel))][order]
        a0 = np.r_[acc_m, np.zeros(len(rsel))][order]
        lb = np.r_[np.full(M, -1), plan.rest_block[rsel]][order]
        ll = np.r_[np.full(M, -1), plan.rest_line[rsel]][order]
        t0 = st.t + np.r_[0.0, np.cumsum(dur)[:-1]]
        t_end = st.t + float(np.sum(dur))
        st.planned = float(np.sum(dur))
        k_stop = int(np.ceil(t_end / T - 1e-9))
        if plan.final:
            k_stop = max(k_stop, int(np.ceil(t_end / T)) + budget.filter_samples + 1)
        chunks: list[SampleChunk] = []
        nf = budget.filter_samples
        for k_a in range(st.k_next, k_stop, self.chunk_samples):
            k_b = min(k_stop, k_a + self.chunk_samples)
            tk = np.arange(k_a, k_b) * T
            i = np.clip(np.searchsorted(t0, tk, side="right") - 1, 0, len(t0) - 1)
            tau = np.clip(tk - t0[i], 0.0, dur[i])
            s = np.minimum(s0[i] + v0[i] * tau + 0.5 * a0[i] * tau * tau, sig[-1])
            s = np.where(tk >= t_end, sig[-1], s)
            x = np.concatenate([st.hist, s])
            ref = x[0]
            sf = np.convolve(x - ref, np.full(nf, 1.0 / nf), mode="valid") + ref
            st.hist = x[len(x) - (nf - 1):] if nf > 1 else x[:0]
            G, n, pidx = pa.pose(sf)
            q = inverse(self.machine, G, n).slides
            u = (sf - pa.sigma0[pidx]) / pa.length[pidx]
            second = pa.is_blend[pidx] & (u >= 0.5)
            block = np.where(second, pa.block2[pidx], pa.block[pidx])
            line = np.where(second, pa.line2[pidx], pa.line[pidx])
            i_d = np.clip(np.searchsorted(t0, tk - 0.5 * nf * T, side="right") - 1, 0,
                          len(t0) - 1)
            dwell = lb[i_d] >= 0
            block = np.where(dwell, lb[i_d], block)
            line = np.where(dwell, ll[i_d], line)
            final_part = plan.final and k_b == k_stop
            chunks.extend(st.push(q, G, n, block, line, T, lim, final_part))
            st.sigma_f_last = float(sf[-1])
        st.k_next = max(k_stop, st.k_next)
        st.t = t_end
        st.sigma, st.v = float(sig[-1]), float(v[-1])
        return chunks, st.max_ratio, st


class _State:
    """Carried between windows: clock, path state, filter history, the last samples."""

    def __init__(self, nf: int):
        self.t = 0.0
        self.k_next = 0
        self.sigma = 0.0
        self.v = 0.0
        self.sigma_f_last = 0.0
        self.hist = np.zeros(max(nf - 1, 0))
        self.q_tail = None
        self.meta_tail = None
        self.peaks = np.zeros((3, 6))
        self.max_ratio = 0.0
        self.planned = 0.0
        self.k_next_emit = 0

    def start(self, machine, pa: PieceArrays) -> None:
        G, n, _ = pa.pose(np.array([pa.sigma0[0]]))
        q0 = inverse(machine, G, n).slides
        self.sigma = self.sigma_f_last = float(pa.sigma0[0])
        self.hist[:] = self.sigma
        self.q_tail = np.repeat(q0, 2, axis=0)
        self.meta_tail = (np.repeat(G, 2, axis=0), np.repeat(n, 2, axis=0),
                          np.full(2, pa.block[0], np.int32), np.full(2, pa.line[0], np.int32))

    def copy(self) -> "_State":
        c = _State.__new__(_State)
        c.__dict__ = {k: (v.copy() if isinstance(v, np.ndarray) else v)
                      for k, v in self.__dict__.items()}
        return c

    def push(self, q, G, n, block, line, T, lim: InterpLimits, final: bool) -> list[SampleChunk]:
        """Append samples; emit those with two neighbours on each side (central differences)."""
        Q = np.concatenate([self.q_tail, q])
        GG = np.concatenate([self.meta_tail[0], G])
        NN = np.concatenate([self.meta_tail[1], n])
        BB = np.concatenate([self.meta_tail[2], block.astype(np.int32)])
        LL = np.concatenate([self.meta_tail[3], line.astype(np.int32)])
        if final:  # the motion has settled: hold the last position for the stencils
            Q = np.concatenate([Q, Q[-1:], Q[-1:]])
        L = len(Q)
        e = slice(2, L - 2)
        vel = (Q[3:L - 1] - Q[1:L - 3]) / (2.0 * T)
        acc = (Q[3:L - 1] - 2.0 * Q[2:L - 2] + Q[1:L - 3]) / (T * T)
        jerk = (Q[4:] - 2.0 * Q[3:L - 1] + 2.0 * Q[1:L - 3] - Q[:L - 4]) / (2.0 * T**3)
        m = L - 4
        out = []
        if m > 0:
            k0 = self.k_next_emit
            chunk = SampleChunk(k0=k0, position=Q[e].copy(), velocity=vel, acceleration=acc,
                                jerk=jerk, block=BB[e].copy(), line=LL[e].copy(),
                                G=GG[e].copy(), n=NN[e].copy())
            self.k_next_emit = k0 + m
            pk = np.array([np.max(np.abs(jerk), axis=0), np.max(np.abs(acc), axis=0),
                           np.max(np.abs(vel), axis=0)])
            np.maximum(self.peaks, pk, out=self.peaks)
            lim_arr = np.array([lim.jerk_mm_s3, lim.accel_mm_s2, lim.vel_mm_s])[:, None]
            self.max_ratio = max(self.max_ratio, float(np.max(pk / lim_arr)))
            out.append(chunk)
        self.q_tail = Q[L - 4:]             # (after the final push: the settled end position)
        self.meta_tail = (GG[len(GG) - 4:], NN[len(GG) - 4:], BB[len(GG) - 4:], LL[len(GG) - 4:])
        return out


def _arrays(buf: list[Piece]) -> PieceArrays:
    nxt = buf[1:] + buf[-1:]
    return PieceArrays(
        sigma0=np.array([p.sigma0 for p in buf]), length=np.array([p.length for p in buf]),
        ctrl=np.array([p.ctrl for p in buf]), block=np.array([p.block for p in buf], np.int64),
        block2=np.array([q.block for q in nxt], np.int64),
        line=np.array([p.line for p in buf], np.int64),
        line2=np.array([q.line for q in nxt], np.int64),
        feed=np.array([p.feed_mm_s for p in buf]),
        stop_after=np.array([p.stop_after for p in buf]),
        rest_s=np.array([p.rest_s for p in buf]),
        dwell_block=np.array([p.dwell_block for p in buf], np.int64),
        dwell_line=np.array([p.dwell_line for p in buf], np.int64),
        is_blend=np.array([p.blend for p in buf]))


class _Recorder:
    """Per-block bookkeeping: programmed length/feed and the sample span of each block."""

    def __init__(self) -> None:
        self.rows: list[tuple[int, int, float, float]] = []
        self.first: dict[int, int] = {}
        self.last: dict[int, int] = {}

    def watch(self, blocks: Iterable[Block]) -> Iterator[Block]:
        for b in blocks:
            self.rows.append((b.index, b.line, b.length_mm, float(b.feed_mm_s)))
            yield b

    def mark(self, chunk: SampleChunk) -> None:
        b = chunk.block
        if not len(b):
            return
        change = np.flatnonzero(np.r_[True, b[1:] != b[:-1], True])
        for i0, i1 in zip(change[:-1], change[1:]):
            blk = int(b[i0])
            self.first.setdefault(blk, chunk.k0 + int(i0))
            self.last[blk] = chunk.k0 + int(i1) - 1

    def summary(self, samples, duration, peaks, end_err, limits, T) -> InterpSummary:
        rows = np.array(self.rows, dtype=float).reshape(-1, 4)
        idx = rows[:, 0].astype(np.int64)
        first = np.array([self.first.get(int(i), -1) for i in idx], dtype=float)
        last = np.array([self.last.get(int(i), -1) for i in idx], dtype=float)
        has = first >= 0
        t_start = np.where(has, first * T, np.nan)
        t_m = np.where(has, (last - first + 1) * T, 0.0)
        ach = np.where(t_m > 0, rows[:, 2] / np.where(t_m > 0, t_m, 1.0), 0.0)
        z = np.zeros(len(idx))
        bt = BlockTimings(index=idx, line=rows[:, 1].astype(np.int64), t_start_s=t_start,
                          t_m_s=t_m, t_s_s=z, t_l_s=z, t_c_s=z, feed_mm_s=rows[:, 3],
                          feed_achieved_mm_s=ach, iterations=z.astype(np.int64))
        return InterpSummary(mode="cartesian", samples=int(samples), duration_s=float(duration),
                             peak_jerk_mm_s3=peaks[0].copy(), peak_accel_mm_s2=peaks[1].copy(),
                             peak_vel_mm_s=peaks[2].copy(), end_error_mm=end_err, blocks=bt,
                             limits=limits)
