"""Joint-mode planning of many blocks at once: §5.2.4–§5.4 on arrays, exactly as block by block.

Each block's plan depends on the slide state (position ``p``, velocity ``v``) the previous block
leaves, so the blocks form a chain. A batch of blocks is cut into *lanes* of
:data:`LANE_BLOCKS` consecutive blocks, and the lanes are planned in lockstep: step ``j`` plans
the ``j``-th block of every lane with one numpy call per operation (the §5.4 loop iterating only
the blocks that have not converged, :func:`~.scurve.blend_loop`). Lane 0 starts from the true
state; the others from a guess (the block's start target, the previous block's programmed
velocity). A wrong start state fades along a lane — a position error is carried on scaled by
about ``t_a / 2 t_m`` ≤ ½ per block — so a lane's end state is right. Then every lane whose start
differs (bit for bit) from its predecessor's end is planned again from that end, and stops as
soon as its state equals, bit for bit, the state stored at the same block (everything after it is
then unchanged). When no start differs, every block was planned from exactly the state the
previous block leaves: the result is the block-by-block plan, bit for bit (tested against it).
Each pass makes at least one more lane exact, so the passes end; usually after two.

A batch of at most :data:`SCALAR_MAX_BLOCKS` blocks (a single move, a program's last block,
short programs) skips the lanes: :func:`_plan_scalar` plans it block by block on Python
floats with the same operations in the same order — the same bits, without the lanes' fixed
cost of ≈ 250 numpy calls a step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError
from .base import InterpLimits
from .scurve import (LIMIT_REL_TOL, accel_times_scalar, acceleration_times, blend_loop,
                     blend_loop_scalar, min_move_time, min_move_time_scalar)

#: consecutive blocks per lane (at least), and lanes planned together (at most): a step costs
#: about the same for 1 or 512 lanes (numpy's per-call cost dominates)
LANE_BLOCKS = 16
LANES = 512
#: blocks a lane's first pass starts early from a guessed state: the guess has mostly faded
#: when the lane's own blocks begin, and the re-planning pass takes the rest to the last bit
#: (16, 512, 16 against 32, 256, 32: 258 steps instead of 346 on a 40k-block raster, 125
#: instead of 147 at 10k, plan CPU 0.26 against 0.27-0.37 s at 40k)
WARMUP_BLOCKS = 16
#: t_m grows by this factor (≥) each time a blended block breaks t_a ≤ t_m (short move)
STRETCH_FACTOR = 1.001
#: t_m grows by this factor when the §5.4 loop diverges (t_m far below t_a)
DIVERGED_STRETCH = 1.5
#: give up stretching a block after this many rounds
MAX_STRETCH_ROUNDS = 200
#: batches of at most this many blocks are planned block by block on Python floats (the same
#: operations, the same bits): a lane step costs ≈ 250 numpy calls (≈ 0.3 ms) whatever the
#: lanes, a block on floats ≈ 30 µs, and a batch of n ≤ 8192 blocks takes ≈ 80 steps (measured:
#: even at 1024 blocks, floats cost no more than lanes on a raster, 4x less on random chains)
SCALAR_MAX_BLOCKS = 1024
#: why a block could not be planned (``Plan`` keeps the code per block; 0: planned)
FAIL_LOOP, FAIL_STRETCH, FAIL_STATE = 1, 2, 3
FAILURES = {FAIL_LOOP: "blended-move loop (§5.4) did not converge below 1 BLU",
            FAIL_STRETCH: "no move time found that keeps the slides within their limits",
            FAIL_STATE: "the slide state at its start is not finite"}


@dataclass(frozen=True)
class BlockArrays:
    """The blocks of one batch (no null blocks), arrays over the B blocks.

    Slide vectors are stored axes first, ``(6, B)``, as the planner uses them (reductions over
    the six axes of many blocks are fast that way). ``t_m0_s`` is the programmed move time
    (eq 5.7, or the reorientation rule; 0 for dwells), ``blend_out`` whether the block blends
    into the next one (§5.4), ``index``/``line`` label it.
    """

    lam_start: np.ndarray   # (6, B) IK of the start pose, mm from home
    lam_end: np.ndarray     # (6, B) IK of the end pose
    t_m0_s: np.ndarray      # (B,)
    motion: np.ndarray      # (B,) bool: False for dwells
    blend_out: np.ndarray   # (B,) bool
    index: np.ndarray       # (B,) int
    line: np.ndarray        # (B,) int

    @property
    def p_move(self) -> np.ndarray:
        """(6, B) each block's own slide displacement (eq 5.8)."""
        if "_p_move" not in self.__dict__:
            object.__setattr__(self, "_p_move", self.lam_end - self.lam_start)
        return self.__dict__["_p_move"]


@dataclass(frozen=True)
class Plan:
    """Per block: slide state at its start, target velocity and time parameters (0 for dwells)."""

    p0: np.ndarray          # (B, 6) mm
    v0: np.ndarray          # (B, 6) mm/s
    v_c: np.ndarray         # (B, 6) mm/s
    t_s: np.ndarray         # (B,) s
    t_l: np.ndarray
    t_c: np.ndarray
    t_m: np.ndarray         # move time after any stretching
    iterations: np.ndarray  # (B,) passes through the §5.4 loop
    p_end: np.ndarray       # (6,) state after the last block
    v_end: np.ndarray


def plan_blocks(blk: BlockArrays, p_start: np.ndarray, v_start: np.ndarray, limits: InterpLimits,
                thesis_short_moves: bool) -> Plan:
    """Plan every block of ``blk`` from the slide state ``(p_start, v_start)`` (see module doc)."""
    n_blk = len(blk.t_m0_s)
    if n_blk <= SCALAR_MAX_BLOCKS:
        return _plan_scalar(blk, p_start, v_start, limits, thesis_short_moves)
    # lanes of at least LANE_BLOCKS blocks, at most LANES of them
    lane_len = max(LANE_BLOCKS, -(-n_blk // LANES))
    n_lane = -(-n_blk // lane_len)
    first = np.arange(n_lane) * lane_len                   # first block of each lane
    last = np.minimum(first + lane_len, n_blk) - 1
    out = _Out(n_blk)
    lane_p = np.empty((6, n_lane))                         # state after each lane's last block
    lane_v = np.empty((6, n_lane))
    # pass 1: lanes after the first start WARMUP_BLOCKS early (those blocks are the previous
    # lane's, planned again but not kept) from a guess: where the block starts (its target) and
    # the previous block's programmed velocity
    if n_lane == 1:                                        # one lane: no guess, one pass
        begin = first
        p0, v0 = np.asarray(p_start, float)[:, None], np.asarray(v_start, float)[:, None]
    else:
        begin = np.maximum(first - WARMUP_BLOCKS, 0)
        begin[0] = 0
        p0 = blk.lam_start[:, begin].copy()
        prev = np.maximum(begin - 1, 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            v_guess = (blk.lam_end[:, prev] - blk.lam_start[:, prev]) / blk.t_m0_s[prev]
        v0 = np.where(blk.blend_out[prev] & (begin > 0), v_guess, 0.0)
        p0[:, 0], v0[:, 0] = p_start, v_start
    lanes = np.arange(n_lane)
    resume = False
    for passes in range(n_lane + 2):
        if not len(lanes):
            break
        if passes > n_lane:     # each pass makes one more lane exact, unless a state is NaN
            raise NumericalError("joint planning: the slide states are not finite")
        _run_lanes(blk, out, lanes, begin, first, last, p0, v0, lane_p, lane_v, resume,
                   limits, thesis_short_moves)
        # lanes whose start is not where the lane before them ended: plan again from there
        if n_lane == 1:
            lanes = lanes[:0]
        else:
            p_in, v_in = out.p0[:, first[1:]], out.v0[:, first[1:]]
            bad = ((p_in != lane_p[:, :-1]) | (v_in != lane_v[:, :-1])).any(axis=0)
            lanes = np.flatnonzero(bad) + 1
        # the lanes before the first bad one are exact: a block there that failed fails
        exact = first[lanes[0]] if len(lanes) else n_blk
        if out.fail[:exact].any():
            b = int(np.flatnonzero(out.fail[:exact])[0])
            raise NumericalError(f"block {blk.index[b]} (line {blk.line[b]}): "
                                 f"{FAILURES[int(out.fail[b])]} ({out.iters[b]} iterations)")
        if not len(lanes):
            break
        p0, v0 = np.empty((6, n_lane)), np.empty((6, n_lane))
        p0[:, lanes], v0[:, lanes] = lane_p[:, lanes - 1], lane_v[:, lanes - 1]
        begin = first
        resume = True
    return Plan(out.p0.T.copy(), out.v0.T.copy(), out.v_c.T.copy(), out.t[0], out.t[1],
                out.t[2], out.t[3], out.iters, lane_p[:, -1].copy(), lane_v[:, -1].copy())


class _Out:
    """The plan being filled, arrays over the blocks of a batch (slide vectors axes first).

    A pass records its blocks' plans as it goes and stores them all at its end (one scatter per
    array instead of one per step).
    """

    def __init__(self, n: int):
        self.p0, self.v0, self.v_c = np.empty((6, n)), np.empty((6, n)), np.zeros((6, n))
        self.t = np.zeros((4, n))                          # t_s, t_l, t_c, t_m
        self.iters = np.zeros(n, np.int64)
        self.fail = np.zeros(n, np.int8)
        self._rec: list[tuple] = []

    def record(self, rows, p0, v0, v_c, t, iters, fail) -> None:
        self._rec.append((rows, p0, v0, v_c, t, iters, fail))

    def flush(self) -> None:
        if not self._rec:
            return
        if len(self._rec) == 1:
            rows, p0, v0, v_c, t, iters, fail = self._rec[0]
        else:
            rows, p0, v0, v_c, t, iters, fail = (np.concatenate(x, axis=-1)
                                                  for x in zip(*self._rec))
        self._rec = []
        self.p0[:, rows], self.v0[:, rows], self.v_c[:, rows] = p0, v0, v_c
        self.t[:, rows], self.iters[rows], self.fail[rows] = t, iters, fail


def _run_lanes(blk, out, lanes, begin, first, last, p, v, lane_p, lane_v, resume, limits,
               thesis):
    """Plan ``lanes`` in lockstep from block ``begin[lane]`` and states ``p[:, lanes]``,
    ``v[:, lanes]``, keeping the plans of the lane's own blocks (from ``first[lane]`` on).

    With ``resume``, a lane stops where its state equals the stored state of that block.
    """
    try:
        _lockstep(blk, out, lanes, begin, first, last, p, v, lane_p, lane_v, resume, limits,
                  thesis)
    finally:
        out.flush()


def _lockstep(blk, out, lanes, begin, first, last, p, v, lane_p, lane_v, resume, limits,
              thesis):
    p, v = p[:, lanes], v[:, lanes]
    rows = begin[lanes]
    while len(lanes):
        live = rows <= last[lanes]
        if not live.all():
            lanes, rows, p, v = lanes[live], rows[live], p[:, live], v[:, live]
            if not len(lanes):
                return
        own = rows >= first[lanes]
        if resume and (rows > first[lanes]).any():
            live = ((out.p0[:, rows] != p) | (out.v0[:, rows] != v)).any(axis=0) \
                | (rows == first[lanes])
            if not live.all():
                lanes, rows, p, v, own = lanes[live], rows[live], p[:, live], v[:, live], \
                    own[live]
                if not len(lanes):
                    return
        p, v = _step(blk, out, rows, own, p, v, limits, thesis)
        end = rows == last[lanes]
        if end.any():
            lane_p[:, lanes[end]], lane_v[:, lanes[end]] = p[:, end], v[:, end]
        rows = rows + 1


def _step(blk, out, rows, own, p, v, limits, thesis):
    """Plan blocks ``rows`` from states ``p``, ``v`` (6, n); keep the plans of the ``own`` rows;
    return the end states (NaN after a block that could not be planned)."""
    m = blk.motion[rows]
    if not m.all():                     # dwells hold the state (at rest)
        p1, v1 = p.copy(), v.copy()
        d = ~m & own
        nd = np.count_nonzero(d)
        out.record(rows[d], p[:, d], v[:, d], np.zeros((6, nd)), np.zeros((4, nd)),
                   np.zeros(nd, np.int64), np.zeros(nd, np.int8))
        if m.any():
            p1[:, m], v1[:, m] = _step(blk, out, rows[m], own[m], p[:, m], v[:, m], limits,
                                       thesis)
        return p1, v1
    p_move = blk.p_move[:, rows]                                         # eq 5.8
    p_rem = blk.lam_end[:, rows] - p                                     # P_disp − P_ini
    t_m = _move_time(blk.t_m0_s[rows], p_rem, v, limits, thesis)
    v_c, t_s, t_l, t_c, t_m, iters, fail = _stretch(p_rem, v, p_move, t_m, limits, thesis)
    t = np.stack([t_s, t_l, t_c, t_m])
    if own.all():
        out.record(rows, p, v, v_c, t, iters, fail)
    else:
        out.record(rows[own], p[:, own], v[:, own], v_c[:, own], t[:, own], iters[own],
                   fail[own])
    # end state in closed form: eqs 5.12, 5.13 (blended) and 5.16 (return to stop)
    t_a = 2.0 * t_s + t_l
    p1 = p + 0.5 * (v + v_c) * t_a + v_c * t_c
    stop = ~blk.blend_out[rows]
    if stop.any():
        p1[:, stop] = p1[:, stop] + 0.5 * v_c[:, stop] * t_a[stop]
        v_c = np.where(stop, 0.0, v_c)                                   # a = 0 at block ends
    return p1, v_c


def _move_time(t_m0, p_rem, v_prev, limits, thesis):
    """Eq 5.7 and (limit mode) the lower bound: the exact one of a single move (start at rest),
    ``t_a(max|v_prev|/2)`` for a blended start (eq 5.17 makes ``Δv_max ≥ max|v_prev|/2``)."""
    if thesis:
        return t_m0
    rest = ~v_prev.any(axis=0)
    if rest.all():
        return np.maximum(t_m0, min_move_time(np.abs(p_rem).max(axis=0), limits.jerk_mm_s3,
                                              limits.accel_mm_s2, limits.vel_mm_s))
    t_m = t_m0.copy()
    if rest.any():
        t_m[rest] = np.maximum(t_m0[rest], min_move_time(
            np.abs(p_rem[:, rest]).max(axis=0), limits.jerk_mm_s3, limits.accel_mm_s2,
            limits.vel_mm_s))
    if not rest.all():
        t_s, t_l = acceleration_times(0.5 * np.abs(v_prev[:, ~rest]).max(axis=0),
                                      limits.jerk_mm_s3, limits.accel_mm_s2)
        t_m[~rest] = np.maximum(t_m0[~rest], 2.0 * t_s + t_l)
    return t_m


def _stretch(p_rem, v_prev, p_move, t_m, limits, thesis):
    """Target velocity and times (§5.4 loop), stretching ``t_m`` until the limits hold.

    Limit mode: ``t_m`` grows while the loop diverges (×1.5), while ``max|v_c| > v_peak`` (by
    ``max|v_c|/v_peak``) and while ``t_a > t_m`` (to ``max(t_a, t_m)·1.001``); each block is
    re-planned only while it needs it. Thesis mode: one round, short-move rules 5.22–5.24.
    Blocks that cannot be planned get NaN and a :data:`FAILURES` code.
    """
    lim = limits
    n = len(t_m)
    v_c, times = np.full((6, n), np.nan), np.full((3, n), np.nan)
    total = np.zeros(n, np.int64)
    fail = np.zeros(n, np.int8)
    t_m = t_m.astype(float, copy=True)
    if np.isfinite(p_rem.sum() + v_prev.sum() + t_m.sum()):
        idx = np.arange(n)
    else:
        finite = np.isfinite(p_rem).all(axis=0) & np.isfinite(v_prev).all(axis=0) \
            & np.isfinite(t_m)
        idx = np.flatnonzero(finite)
        fail[~finite] = FAIL_STATE
    for _ in range(MAX_STRETCH_ROUNDS):
        if not len(idx):
            break
        whole = len(idx) == n
        tm = t_m if whole else t_m[idx]
        r = blend_loop(p_rem if whole else p_rem[:, idx], v_prev if whole else v_prev[:, idx],
                       p_move if whole else p_move[:, idx], tm, lim.jerk_mm_s3,
                       lim.accel_mm_s2, lim.blu_mm, short_moves=thesis)
        ok = r.converged
        all_ok = bool(ok.all())
        if all_ok:
            total[idx] += r.iterations
        else:
            total[idx[ok]] += r.iterations[ok]
        fin = ok
        if thesis:
            if not all_ok:
                fail[idx[~ok]] = FAIL_LOOP
                total[idx[~ok]] = r.iterations[~ok]
            fin = np.ones(len(idx), bool)
        else:
            if not all_ok:                                               # loop diverged: t_m ≪ t_a
                t_m[idx[~ok]] = tm[~ok] * DIVERGED_STRETCH
            v_max = np.abs(r.v_c).max(axis=0)
            fast = ok & (v_max > lim.vel_mm_s * (1.0 + LIMIT_REL_TOL))
            short = ok & ~fast & (r.t_c < -LIMIT_REL_TOL * tm)             # short move
            if fast.any() or short.any():
                t_m[idx[fast]] = tm[fast] * (v_max[fast] / lim.vel_mm_s * (1.0 + LIMIT_REL_TOL))
                t_m[idx[short]] = np.maximum(2.0 * r.t_s[short] + r.t_l[short],
                                             tm[short]) * STRETCH_FACTOR
                fin = ok & ~fast & ~short
        t_c = np.where(r.t_c < 0.0, 0.0, r.t_c)                         # t_a within tol of t_m
        if fin.all():
            v_c[:, idx], times[:, idx] = r.v_c, (r.t_s, r.t_l, t_c)
            if not all_ok:                                               # thesis mode
                v_c[:, idx[~ok]] = np.nan
            break
        k = idx[fin]
        v_c[:, k] = r.v_c[:, fin]
        times[:, k] = r.t_s[fin], r.t_l[fin], t_c[fin]
        idx = idx[~fin]
    else:
        fail[idx] = FAIL_STRETCH
    return v_c, times[0], times[1], times[2], t_m, total, fail


def _plan_scalar(blk: BlockArrays, p_start, v_start, limits: InterpLimits, thesis: bool) -> Plan:
    """:func:`plan_blocks` block by block on Python floats: :func:`_step`, :func:`_move_time`
    and :func:`_stretch` of one block with the same operations in the same order (the same
    bits; tested against the lanes)."""
    j, a, vel, blu = limits.jerk_mm_s3, limits.accel_mm_s2, limits.vel_mm_s, limits.blu_mm
    n = len(blk.t_m0_s)
    lam_start, lam_end = blk.lam_start.T.tolist(), blk.lam_end.T.tolist()
    t_m0, motion, blend = blk.t_m0_s.tolist(), blk.motion.tolist(), blk.blend_out.tolist()
    p, v = np.asarray(p_start, float).tolist(), np.asarray(v_start, float).tolist()
    p0, v0, v_c = np.empty((n, 6)), np.empty((n, 6)), np.zeros((n, 6))
    times, iters = np.zeros((4, n)), np.zeros(n, np.int64)
    for k in range(n):
        p0[k], v0[k] = p, v
        if not motion[k]:                       # a dwell holds the state (at rest)
            continue
        p_move = [x - y for x, y in zip(lam_end[k], lam_start[k])]              # eq 5.8
        p_rem = [x - y for x, y in zip(lam_end[k], p)]
        t_m = t_m0[k]
        if not thesis and not any(v):
            t_m = max(t_m, min_move_time_scalar(max(abs(x) for x in p_rem), j, a, vel))
        elif not thesis:
            t_s, t_l = accel_times_scalar(0.5 * max(abs(x) for x in v), j, a)
            t_m = max(t_m, 2.0 * t_s + t_l)
        total, code = 0, 0
        if not all(map(math.isfinite, p_rem + v + [t_m])):
            code = FAIL_STATE
        for _ in range(MAX_STRETCH_ROUNDS if not code else 0):
            vc, t_s, t_l, t_c, it, _err, ok = blend_loop_scalar(p_rem, v, p_move, t_m, j, a, blu,
                                                                thesis)
            if thesis:
                total, code = (total + it, 0) if ok else (it, FAIL_LOOP)
                break
            if not ok:                                                   # loop diverged
                t_m = t_m * DIVERGED_STRETCH
                continue
            total += it
            v_max = max(abs(x) for x in vc)
            if v_max > vel * (1.0 + LIMIT_REL_TOL):
                t_m = t_m * (v_max / vel * (1.0 + LIMIT_REL_TOL))
            elif t_c < -LIMIT_REL_TOL * t_m:                             # short move
                t_m = max(2.0 * t_s + t_l, t_m) * STRETCH_FACTOR
            else:
                break
        else:
            code = code or FAIL_STRETCH
        if code:
            raise NumericalError(f"block {blk.index[k]} (line {blk.line[k]}): "
                                 f"{FAILURES[code]} ({total} iterations)")
        t_c = 0.0 if t_c < 0.0 else t_c
        v_c[k], times[:, k], iters[k] = vc, (t_s, t_l, t_c, t_m), total
        # end state in closed form: eqs 5.12, 5.13 (blended) and 5.16 (return to stop)
        t_a = 2.0 * t_s + t_l
        p = [x + 0.5 * (y + z) * t_a + z * t_c for x, y, z in zip(p, v, vc)]
        if blend[k]:
            v = vc
        else:
            p = [x + 0.5 * z * t_a for x, z in zip(p, vc)]
            v = [0.0] * 6
    return Plan(p0, v0, v_c, times[0], times[1], times[2], times[3], iters, np.array(p),
                np.array(v))
