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

from dataclasses import dataclass, replace
from itertools import chain
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import NumericalError, UsageError
from ..kinematics import inverse, inverse_slides
from ..samples import SampleChunk
from ._emit import SIGMA_REF_SPAN_MM, SIGMA_REF_STEP_MM, BlockRecorder, WindowState
from .base import InterpLimits, InterpSummary
from .caps import Budget
from .lookahead import WindowPlan, plan_window
from ._blockcols import column_batches
from .path import BATCH_BLOCKS, PathBuilder
from .pieces import PieceArrays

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
        self._rel = None

    # ------------------------------------------------------------------ public
    def generate(self, blocks: Iterable[Block]) -> Iterator[SampleChunk]:
        """Yield the program's samples in chunks; sets :attr:`summary` and :attr:`report`."""
        self.summary = self.report = None
        rec = BlockRecorder()
        batches = column_batches(blocks, BATCH_BLOCKS)
        builder = PathBuilder(self.path_tolerance_mm,
                              FEED_CAP_PER_SLIDE_VEL * self.limits.vel_mm_s, self.limits)
        budget = Budget.from_limits(self.limits)
        buf = PieceArrays.empty()
        exhausted = False
        st = WindowState(budget.filter_samples)
        window = self.window_mm
        zones: list[tuple[float, float, float]] = []
        retries = inconsistent = tries = 0
        while True:
            parts = [buf]
            end = buf.end if len(buf) else -np.inf
            while not exhausted and end < st.sigma + window:
                cols = next(batches, None)
                if cols is not None:
                    new = builder.add(cols)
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
                st.start(self.machine, pa, self.limits.sample_period_s)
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
            rec.note(*plan.limits)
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
    def _window(self, pa: PieceArrays, plan: WindowPlan, st0: "WindowState", budget: Budget):
        """Samples of a committed window, checked against the limits, as a generator.

        Yields ``(chunk, live state)`` for the chunks before ``plan.split``, then
        ``(None, (state at the split, slow-down zones))``: the slow-down zones
        ``(σ_lo, σ_hi, scale)`` needed where a sample (anywhere up to the committed end) broke a
        limit — empty when every sample is within.
        """
        lim = self.limits
        T = lim.sample_period_s
        st = st0.copy()
        # σ relative to st.sigma_ref, times relative to sample st.t_k (small numbers: the
        # samples' round-off, and so the derivatives' noise, does not grow along the program)
        sref = st.sigma_ref
        if not abs(st.sigma - sref) < SIGMA_REF_SPAN_MM:
            sref = float(np.floor(st.sigma / SIGMA_REF_STEP_MM) * SIGMA_REF_STEP_MM)
            st.hist = st.hist + (st.sigma_ref - sref)       # the shift is exact (2^k multiples)
            st.sigma_ref = sref
        pa_rel = self._relative(pa, sref)
        sig_abs, v = plan.sigma, plan.v
        sig = sig_abs - sref
        h = np.diff(sig_abs)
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
                 np.zeros(len(rsel)), (rsel > 0) & ~np.concatenate([[True], filt])[rsel])]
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
        has_dwell = bool(np.any(lb >= 0))          # a dwell's rest: its samples are its block's
        # times from here on are relative to sample tk0 (t = tk0 · T + time)
        tk0 = st.t_k
        t0 = st.t_off + np.concatenate([[0.0], np.cumsum(dur)[:-1]])
        t_end = st.t_off + float(np.sum(dur))
        # per motion phase, for one gather a chunk: start time, duration, and the cubic's
        # coefficients s0 + τ (v0 + τ (a0/2 + τ j0/6))
        coef = np.stack([t0, dur, s0, v0, 0.5 * a0, j0 / 6.0])
        # the split: the start of motion cell `split` (after the rest at that node)
        t_split = t_end if plan.split >= M else float(t0[np.searchsorted(key_sorted,
                                                                         2 * plan.split + 1)])
        k_stop = tk0 + int(np.ceil(t_end / T - 1e-9))
        if plan.final and not (M and sc_cell[-1] >= 0):   # a filtered end: let the filter settle
            k_stop = max(k_stop, tk0 + int(np.ceil(t_end / T)) + budget.filter_samples + 1)
        k_split = k_stop if plan.final else min(tk0 + int(np.ceil(t_split / T - 1e-9)), k_stop)
        nf = budget.filter_samples
        bad: list[tuple[float, float, float]] = []
        st_split = st.copy() if k_split <= st.k_next else None
        for k_a, k_b in _spans(st.k_next, k_split, k_stop, self.chunk_samples):
            tk = np.arange(k_a - tk0, k_b - tk0) * T
            i = np.clip(np.searchsorted(t0, tk, side="right") - 1, 0, len(t0) - 1)
            c = np.take(coef, i, axis=1)
            tau = np.clip(tk - c[0], 0.0, c[1])
            sg = np.minimum(c[2] + tau * (c[3] + tau * (c[4] + tau * c[5])), sig[-1])
            sg[tk >= t_end] = sig[-1]
            x = np.concatenate([st.hist, sg])
            ref = x[0]
            sf = np.convolve(x - ref, np.full(nf, 1.0 / nf), mode="valid") + ref
            # S-curve spans and the rests after them are not filtered (already jerk-limited;
            # the filter history is constant where the kind changes, so σ_f is continuous)
            idn = ident[i] & (tk < t_end)
            if idn.any():
                sf = np.where(idn, sg, sf)
            st.hist = x[len(x) - (nf - 1):] if nf > 1 else x[:0]
            G, n, pidx, u = pa_rel.pose(sf, with_u=True)
            q = inverse_slides(self.machine, G, n)
            second = pa.is_blend[pidx] & (u >= 0.5)
            block = np.where(second, pa.block2[pidx], pa.block[pidx])
            line = np.where(second, pa.line2[pidx], pa.line[pidx])
            if has_dwell:
                i_d = np.clip(np.searchsorted(t0, tk - 0.5 * nf * T, side="right") - 1, 0,
                              len(t0) - 1)
                dwell = lb[i_d] >= 0
                block = np.where(dwell, lb[i_d], block)
                line = np.where(dwell, ll[i_d], line)
            sf += sref                                  # absolute σ for the zones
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
                t_new = t_split if not plan.final else t_end
                st_split.t_k = k_split
                st_split.t_off = t_new - (k_split - tk0) * T
                st_split.t = k_split * T + st_split.t_off
                st_split.sigma = float(sig_abs[min(plan.split, M)])
                st_split.v = float(v[min(plan.split, M)])
        yield None, (st_split, bad)

    def _relative(self, pa: PieceArrays, sref: float) -> PieceArrays:
        """``pa`` with σ counted from ``sref`` (cached: retries and replays reuse it)."""
        c = self._rel
        if c is None or c[0] is not pa or c[1] != sref:
            rel = pa if sref == 0.0 else replace(pa, sigma0=pa.sigma0 - sref, _tab=None)
            self._rel = c = (pa, sref, rel)
        return c[2]

    def _samples(self, pa: PieceArrays, plan: WindowPlan, st0: "WindowState", budget: Budget):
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

    def _replay(self, pa: PieceArrays, plan: WindowPlan, resume: "WindowState", budget: Budget):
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
