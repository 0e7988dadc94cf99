"""Cartesian interpolation mode (the default): the tool tip follows the programmed path exactly.

Pipeline per look-ahead window (:mod:`.path` → :mod:`.lookahead` → here):

1. blocks → path pieces (straight parts, G2-continuous corner blends; :func:`.path.build_pieces`);
2. an acceleration-limited path-speed profile ``v(σ)`` under per-slide caps
   (:func:`.lookahead.plan_window`), committed up to a stopping distance before the window end;
3. ``σ(t)`` sampled at ``k T_s`` in closed form (constant ``σ̈`` per node cell, rests at exact
   stops), smoothed by a moving average of ``n_f`` samples — the jerk limit — which re-times but
   never leaves the path;
4. inverse kinematics (eq 3.33) of ``pose(σ_f(k T_s))`` at every sample; slide velocity,
   acceleration and jerk are the central differences of the emitted positions, so the stream is
   self-consistent, and every sample is checked against J, a, v.

If a window's samples break a limit (beyond ``LIMIT_CHECK_REL``) it is re-planned with a slow-down
zone around them (caps × ``RETRY_SCALE`` / √ratio: the feed gives way), up to ``MAX_RETRIES``
times, then :class:`~tiarapost.errors.NumericalError`. Samples are emitted only up to a stopping
distance before the committed end, so the next window can still honour a zone found after it.
Method, budget and measurements: docs/interpolation_cartesian.md.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import chain, islice
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import NumericalError, UsageError
from ..kinematics import inverse
from ..samples import SampleChunk
from .base import BlockTimings, InterpLimits, InterpSummary
from ..kinematics import inverse_slides
from .lookahead import Budget, WindowPlan, plan_window
from .path import BATCH_BLOCKS, PathBuilder, PieceArrays

#: default samples per emitted chunk (1.2 s at 0.3 ms; cache-resident arrays are faster)
CHUNK_SAMPLES = 4096
#: samples of one look-ahead window kept for its limit check (≈ 80 s at 0.3 ms, ≈ 40 MB):
#: a longer window (a long dwell, a slow long move) is checked to its end without keeping its
#: samples, then the rest regenerated as it is emitted — memory does not grow with durations
WINDOW_KEEP_SAMPLES = 1 << 18
#: path length (σ, mm) gathered into one look-ahead window before planning
WINDOW_MM = 400.0
#: programmed feeds are clamped at this multiple of the slide speed limit: far above any
#: tool speed the slides allow (the planner's per-slide caps decide the speed), so the motion is
#: unchanged, while an absurd F word (F1e12) no longer sizes the look-ahead's arrays
FEED_CAP_PER_SLIDE_VEL = 100.0
#: a sample may exceed a limit by this fraction (finite-difference round-off) before re-planning
LIMIT_CHECK_REL = 1e-6
#: speed scale (over 1/sqrt(ratio)) of a slow-down zone around samples that broke a limit
RETRY_SCALE = 0.85
#: slow-downs tried for one window before giving up
MAX_RETRIES = 8


@dataclass(frozen=True)
class CartesianReport:
    """Cartesian-mode extras of a run.

    ``filter_s`` is the jerk filter's length (each exact stop rests that long). ``max_limit_ratio``
    is the largest of |j|/J, |a|/A, |v|/V over the emitted samples; ``retries`` the windows
    re-planned with a slow-down zone; ``inconsistent_windows`` the windows whose start speed
    exceeded what their own look-ahead allowed (expected 0).
    """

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
    window_mm : float
        Path gathered per look-ahead window (grown ×2 while nothing can be committed); the motion
        does not depend on it (tested).
    """

    mode = "cartesian"

    def __init__(self, machine, limits: InterpLimits | None = None,
                 path_tolerance_mm: float | None = None, chunk_samples: int = CHUNK_SAMPLES,
                 window_mm: float = WINDOW_MM):
        self.machine = machine
        self.limits = limits or InterpLimits.from_machine(machine.config)
        tol = machine.program.path_tolerance_mm if path_tolerance_mm is None else path_tolerance_mm
        if not (np.isfinite(tol) and tol > 0):
            raise UsageError(f"path tolerance must be a positive number of mm, got {tol!r}")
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
        it = iter(blocks)
        builder = PathBuilder(self.path_tolerance_mm,
                              FEED_CAP_PER_SLIDE_VEL * self.limits.vel_mm_s)
        budget = Budget.from_limits(self.limits)
        buf = PieceArrays.empty()
        exhausted = False
        st = _State(budget.filter_samples)
        window = self.window_mm
        zones: list[tuple[float, float, float]] = []
        retries = inconsistent = tries = 0
        while True:
            parts = [buf]
            end = buf.end if len(buf) else -np.inf
            while not exhausted and end < st.sigma + window:
                bl = list(islice(it, BATCH_BLOCKS))
                if bl:
                    new = builder.add(bl)
                    rec.add(builder.rows)
                else:
                    new, exhausted = builder.finish(), True
                if len(new):
                    parts.append(new)
                    end = new.end
            buf = pa = PieceArrays.concat(parts)
            if not len(buf):
                break
            if st.q_tail is None:
                st.start(self.machine, pa)
            plan = plan_window(self.machine, pa, budget, st.sigma, st.v, exhausted, zones)
            if plan is None:
                window *= 2.0
                continue
            out, st_split, bad, resume = self._samples(pa, plan, st, budget)
            if bad:
                tries += 1
                retries += 1
                if tries > MAX_RETRIES:
                    lo, hi, ratio = bad[0]
                    raise NumericalError(f"cartesian mode: slide limits still exceeded by "
                                         f"{ratio:.3g}× near path position {lo:.3f} mm after "
                                         f"{MAX_RETRIES} slow-downs")
                zones.extend(bad)
                continue
            tries = 0
            window = self.window_mm
            inconsistent += int(plan.inconsistent)
            st = st_split
            for chunk in out if resume is None else chain(out, self._replay(pa, plan, resume,
                                                                          budget)):
                rec.mark(chunk)
                yield chunk
            del out
            if plan.final:
                break
            keep = min(st.sigma_f_last, st.sigma) - 2.0 * budget.filter_s * float(pa.feed.max()) \
                - 4.0
            drop = int(np.searchsorted(buf.sigma0 + buf.length, keep, side="left"))
            if drop:
                buf = buf.select(slice(min(drop, len(buf) - 1), None))
            zones = [z for z in zones if z[1] >= keep]
        q_end = st.q_tail[-1] if st.q_tail is not None else np.zeros(6)
        end_err = 0.0
        if len(buf):
            G_end, n_end = buf.ctrl[-1, -1, :3], buf.ctrl[-1, -1, 3:]
            lam = inverse(self.machine, G_end, n_end / np.linalg.norm(n_end)).slides[0]
            end_err = float(np.max(np.abs(q_end - lam)))
        self.summary = rec.summary(st.k_next_emit, st.t, st.peaks, end_err, self.limits,
                                   self.limits.sample_period_s)
        self.report = CartesianReport(budget.filter_s, st.max_ratio, retries,
                                      inconsistent, buf.end)

    # ----------------------------------------------------------------- helpers
    def _window(self, pa: PieceArrays, plan: WindowPlan, st0: "_State", budget: Budget):
        """Samples of a committed window, checked against the limits, as a generator.

        Yields ``(chunk, live state)`` for the chunks before ``plan.split``, then
        ``(None, (state at the split, slow-down zones))``: the slow-down zones
        ``(σ_lo, σ_hi, scale)`` needed where a sample (anywhere up to the committed end) broke a
        limit — empty when every sample is within.
        """
        lim = self.limits
        T = lim.sample_period_s
        st = st0.copy()
        sig, v = plan.sigma, plan.v
        h = np.diff(sig)
        M = len(h)
        sc_cell = plan.sc_cell if plan.sc_cell is not None else np.full(M, -1)
        filt = sc_cell < 0
        if np.any((v[:-1] + v[1:] <= 0.0) & filt):
            raise NumericalError("cartesian planner: a path cell has zero speed at both ends")
        vs = np.where(filt, v[:-1] + v[1:], 1.0)
        dur_m = 2.0 * h / vs
        acc_m = np.where(filt, (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * h), 0.0)
        rest = plan.rest_s.copy()
        rest[0] = 0.0
        rsel = np.flatnonzero(rest > 0.0)
        # filtered motion cells (key 2m+1), rests (2r), and the 7 phases of S-curve cells
        mf = np.flatnonzero(filt)
        ms = np.flatnonzero(~filt)
        sc = plan.sc
        keys = [2.0 * mf + 1, 2.0 * rsel]
        cols = [(dur_m[mf], sig[mf], v[mf], acc_m[mf], np.zeros(len(mf)), np.zeros(len(mf), bool)),
                (rest[rsel], sig[rsel], np.zeros(len(rsel)), np.zeros(len(rsel)),
                 np.zeros(len(rsel)), (rsel > 0) & ~np.r_[True, filt][rsel])]
        if len(ms):
            span = sc_cell[ms]
            t_ph, j_ph = sc.seg_t[span], sc.seg_j[span]           # (S, 7)
            s_ph = np.zeros_like(t_ph)
            v_ph = np.zeros_like(t_ph)
            a_ph = np.zeros_like(t_ph)
            s_ph[:, 0] = sig[ms]
            for k in range(6):                                  # integrate the phases exactly
                t, jk = t_ph[:, k], j_ph[:, k]
                s_ph[:, k + 1] = s_ph[:, k] + v_ph[:, k] * t + 0.5 * a_ph[:, k] * t * t \
                    + jk * t**3 / 6.0
                v_ph[:, k + 1] = v_ph[:, k] + a_ph[:, k] * t + 0.5 * jk * t * t
                a_ph[:, k + 1] = a_ph[:, k] + jk * t
            keys.append((2.0 * ms[:, None] + 1 + np.arange(7)[None, :] / 8.0).ravel())
            cols.append((t_ph.ravel(), s_ph.ravel(), v_ph.ravel(), a_ph.ravel(), j_ph.ravel(),
                         np.ones(t_ph.size, bool)))
        keys = np.concatenate(keys)
        order = np.argsort(keys, kind="stable")
        dur, s0, v0, a0, j0, ident = (np.concatenate([c[i] for c in cols])[order]
                                      for i in range(6))
        n_mf = len(mf)
        lb = np.concatenate([np.full(n_mf, -1), plan.rest_block[rsel],
                             np.full(7 * len(ms), -1)])[order]
        ll = np.concatenate([np.full(n_mf, -1), plan.rest_line[rsel],
                             np.full(7 * len(ms), -1)])[order]
        key_sorted = keys[order]
        t0 = st.t + np.r_[0.0, np.cumsum(dur)[:-1]]
        t_end = st.t + float(np.sum(dur))
        # the split: the start of motion cell `split` (after the rest at that node)
        t_split = t_end if plan.split >= M else float(t0[np.searchsorted(key_sorted,
                                                                         2 * plan.split + 1)])
        k_stop = int(np.ceil(t_end / T - 1e-9))
        if plan.final:
            k_stop = max(k_stop, int(np.ceil(t_end / T)) + budget.filter_samples + 1)
        k_split = k_stop if plan.final else min(int(np.ceil(t_split / T - 1e-9)), k_stop)
        nf = budget.filter_samples
        bad: list[tuple[float, float, float]] = []
        st_split = st.copy() if k_split <= st.k_next else None
        for k_a, k_b in _spans(st.k_next, k_split, k_stop, self.chunk_samples):
            tk = np.arange(k_a, k_b) * T
            i = np.clip(np.searchsorted(t0, tk, side="right") - 1, 0, len(t0) - 1)
            tau = np.clip(tk - t0[i], 0.0, dur[i])
            sg = np.minimum(s0[i] + tau * (v0[i] + tau * (0.5 * a0[i] + tau * (j0[i] / 6.0))),
                            sig[-1])
            sg = np.where(tk >= t_end, sig[-1], sg)
            x = np.concatenate([st.hist, sg])
            ref = x[0]
            sf = np.convolve(x - ref, np.full(nf, 1.0 / nf), mode="valid") + ref
            # S-curve spans and the rests after them are not filtered (already jerk-limited;
            # the filter history is constant where the kind changes, so σ_f is continuous)
            idn = ident[i] & (tk < t_end)
            if idn.any():
                sf = np.where(idn, sg, sf)
            st.hist = x[len(x) - (nf - 1):] if nf > 1 else x[:0]
            G, n, pidx, u = pa.pose(sf, with_u=True)
            q = inverse_slides(self.machine, G, n)
            second = pa.is_blend[pidx] & (u >= 0.5)
            block = np.where(second, pa.block2[pidx], pa.block[pidx])
            line = np.where(second, pa.line2[pidx], pa.line[pidx])
            i_d = np.clip(np.searchsorted(t0, tk - 0.5 * nf * T, side="right") - 1, 0,
                          len(t0) - 1)
            dwell = lb[i_d] >= 0
            block = np.where(dwell, lb[i_d], block)
            line = np.where(dwell, ll[i_d], line)
            chunk, ratio, sf_e = st.push(q, G, n, block, line, sf, T, lim,
                                         plan.final and k_b == k_stop)
            st.sigma_f_last = float(sf[-1])
            st.k_next = k_b
            over = ratio > 1.0 + LIMIT_CHECK_REL
            if np.any(over):
                r = float(np.max(ratio))
                pad = budget.filter_s * float(np.max(pa.feed)) + 1.0
                bad.append((float(np.min(sf_e[over])) - pad, float(np.max(sf_e[over])) + pad,
                            RETRY_SCALE / np.sqrt(r)))
            if chunk is not None and k_b <= k_split:
                yield chunk, st
            if k_b == k_split:
                st_split = st.copy()
                st_split.t = t_split if not plan.final else t_end
                st_split.sigma = float(sig[min(plan.split, M)])
                st_split.v = float(v[min(plan.split, M)])
        yield None, (st_split, bad)

    def _samples(self, pa: PieceArrays, plan: WindowPlan, st0: "_State", budget: Budget):
        """:meth:`_window` run to its end: ``(chunks, state at the split, slow-down zones,
        resume)``. At most :data:`WINDOW_KEEP_SAMPLES` samples are kept (a long dwell or move
        must not size the memory): past them the window is only checked, and ``resume`` is
        the state to regenerate the rest from (:meth:`_replay`), else ``None``."""
        out: list[SampleChunk] = []
        kept = 0
        resume = None
        for chunk, st in self._window(pa, plan, st0, budget):
            if chunk is None:
                st_split, bad = st
                return out, st_split, bad, resume
            if resume is None:
                out.append(chunk)
                kept += len(chunk)
                if kept >= WINDOW_KEEP_SAMPLES:
                    resume = st.copy()
        raise AssertionError("unreachable: _window ends with its state")  # pragma: no cover

    def _replay(self, pa: PieceArrays, plan: WindowPlan, resume: "_State", budget: Budget):
        """The chunks of a checked window after the kept ones (the same arithmetic again)."""
        for chunk, _ in self._window(pa, plan, resume, budget):
            if chunk is None:
                return
            yield chunk


def _spans(k0: int, k_split: int, k_stop: int, step: int):
    """``(k_a, k_b)`` sample ranges from ``k0``: the grid ``k0 + i·step`` cut at ``k_split`` and
    ending at ``k_stop``, generated lazily (a dwell of years is no list of chunk bounds)."""
    k = k0
    for mark in sorted({k_split, k_stop}):
        while k < mark:
            nxt = min(k0 + ((k - k0) // step + 1) * step, mark)
            yield k, nxt
            k = nxt


class _State:
    """Carried between windows: clock, path state, filter history, the last samples."""

    def __init__(self, nf: int):
        self.t = 0.0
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

    def start(self, machine, pa: PieceArrays) -> None:
        G, n, _ = pa.pose(np.array([pa.sigma0[0]]))
        q0 = inverse(machine, G, n).slides
        self.sigma = self.sigma_f_last = float(pa.sigma0[0])
        self.hist[:] = self.sigma
        self.q_tail = np.repeat(q0, 2, axis=0)
        self.meta_tail = (np.repeat(G, 2, axis=0), np.repeat(n, 2, axis=0),
                          np.full(2, pa.block[0], np.int32), np.full(2, pa.line[0], np.int32),
                          np.full(2, self.sigma))

    def copy(self) -> "_State":
        c = _State.__new__(_State)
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
            chunk = SampleChunk(k0=self.k_next_emit, position=Q[e].copy(), velocity=vel,
                                acceleration=acc, jerk=jerk, block=meta[2][e].copy(),
                                line=meta[3][e].copy(), G=meta[0][e].copy(), n=meta[1][e].copy())
            self.k_next_emit += m
            lim3 = np.array([lim.jerk_mm_s3, lim.accel_mm_s2, lim.vel_mm_s])
            pk = np.abs(D).max(axis=1)
            np.maximum(self.peaks, pk, out=self.peaks)
            peak = float(np.max(pk / lim3[:, None]))
            self.max_ratio = max(self.max_ratio, peak)
            if peak > 1.0:   # per-sample ratios only when something is over a limit
                ratio = np.maximum.reduce([np.abs(jerk).max(axis=1) / lim3[0],
                                           np.abs(acc).max(axis=1) / lim3[1],
                                           np.abs(vel).max(axis=1) / lim3[2]])
            else:
                ratio = np.zeros(m)
            sf_e = meta[4][e]
        self.q_tail = Q[L - 4:]             # (after the final push: the settled end position)
        k = len(meta[0]) - 4
        self.meta_tail = tuple(x[k:] for x in meta)
        return chunk, ratio, sf_e


class _Recorder:
    """Per-block bookkeeping, one row of 6 float64 per block (48 bytes): index, line, programmed
    length and feed, first and last sample attributed to the block."""

    def __init__(self) -> None:
        self.rows = np.empty((1024, 6))
        self.n = 0

    def add(self, rows: np.ndarray) -> None:
        """Record blocks: rows (B, 4) of index, line, programmed length (mm), feed (mm/s)."""
        need = self.n + len(rows)
        if need > len(self.rows):
            grown = np.empty((max(need, 2 * len(self.rows)), 6))
            grown[:self.n] = self.rows[:self.n]
            self.rows = grown
        self.rows[self.n:need, :4] = rows
        self.rows[self.n:need, 4:] = -1.0
        self.n = need

    def mark(self, chunk: SampleChunk) -> None:
        b = chunk.block
        if not len(b):
            return
        change = np.flatnonzero(np.r_[True, b[1:] != b[:-1]])
        ends = np.r_[change[1:], len(b)] - 1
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
        bt = BlockTimings(index=idx, line=rows[:, 1].astype(np.int64), t_start_s=t_start,
                          t_m_s=t_m, t_s_s=z, t_l_s=z, t_c_s=z, feed_mm_s=rows[:, 3].copy(),
                          feed_achieved_mm_s=ach, iterations=z.astype(np.int64))
        return InterpSummary(mode="cartesian", samples=int(samples), duration_s=float(duration),
                             peak_jerk_mm_s3=peaks[0].copy(), peak_accel_mm_s2=peaks[1].copy(),
                             peak_vel_mm_s=peaks[2].copy(), end_error_mm=end_err, blocks=bt,
                             limits=limits)
