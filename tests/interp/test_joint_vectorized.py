"""Joint mode's planner (the C kernel ``_cplan``, issue 14) against two block-by-block oracles.

Oracle 1 is the per-block planner as it was before vectorising (the chain of §5.2.4–§5.4, one
block at a time, with the numpy §5.4 loop of :func:`blend_target_velocity`); oracle 2 the
planner on Python floats that the kernel was ported from (:func:`float_plan`, with its scalar
S-curve laws). :func:`plan_blocks` must give their plans bit for bit, and oracle 2's error where
a block cannot be planned. The stream of ``generate()`` is checked against an independent
evaluation of the plan: each block's slides integrated on their own (:class:`PiecewiseJerk`)
and the commanded pose from its definition ``G(t) = G_0 + Σ_k s_k(t) ΔG_k`` (each block's unit
single move).
"""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest

import tiarapost.interp.joint_plan as jp
from interp_helpers import THESIS, dwell, fake_ik, line, nonlinear_ik
from tiarapost.errors import NumericalError
from tiarapost.interp import InterpLimits, JointInterpolator, _cplan
from tiarapost.interp.joint_plan import (DIVERGED_STRETCH, FAILURES, MAX_STRETCH_ROUNDS,
                                         STRETCH_FACTOR, BlockArrays, Plan, plan_blocks)
from scurve_laws import (PiecewiseJerk, SCurveTimes, acceleration_times, blend_target_velocity,
                         min_move_time, move_phases)
from tiarapost.interp.scurve import LIMIT_REL_TOL

TS = THESIS.sample_period_s
PLAN_FIELDS = ("p0", "v0", "v_c", "t_s", "t_l", "t_c", "t_m", "iterations", "p_end", "v_end")


# ------------------------------------------------- oracle 1: the block-by-block plan on numpy
def _oracle_move_time(t_m0, p_rem, v_prev, lim, thesis):
    if thesis:
        return t_m0
    if not v_prev.any():
        return max(t_m0, min_move_time(float(abs(p_rem).max()), lim.jerk_mm_s3,
                                       lim.accel_mm_s2, lim.vel_mm_s))
    t_s, t_l = acceleration_times(0.5 * float(abs(v_prev).max()), lim.jerk_mm_s3,
                                  lim.accel_mm_s2)
    return max(t_m0, 2.0 * t_s + t_l)


def _oracle_stretch(p_rem, v_prev, p_move, t_m, lim, thesis):
    total = 0
    for _ in range(MAX_STRETCH_ROUNDS):
        try:
            v_c, times, iters, _ = blend_target_velocity(
                p_rem, v_prev, p_move, t_m, lim.jerk_mm_s3, lim.accel_mm_s2, lim.blu_mm,
                short_moves=thesis)
        except NumericalError:
            if thesis:
                raise
            t_m *= DIVERGED_STRETCH
            continue
        total += iters
        if thesis:
            return v_c, times, total
        v_max = float(abs(v_c).max())
        if v_max > lim.vel_mm_s * (1.0 + LIMIT_REL_TOL):
            t_m *= v_max / lim.vel_mm_s * (1.0 + LIMIT_REL_TOL)
            continue
        if times.t_c < -LIMIT_REL_TOL * t_m:
            t_m = max(times.t_a, t_m) * STRETCH_FACTOR
            continue
        if times.t_c < 0.0:
            times = SCurveTimes(times.t_s, times.t_l, 0.0, times.t_m)
        return v_c, times, total
    raise NumericalError("no move time found")


def oracle_plan(blk: BlockArrays, p, v, lim, thesis=False):
    """Per block, in order: (p0, v0, v_c, (t_s, t_l, t_c, t_m), iterations)."""
    p, v = np.array(p, float), np.array(v, float)
    out = []
    for k in range(len(blk.t_m0_s)):
        p0, v0 = p.copy(), v.copy()
        if not blk.motion[k]:
            out.append((p0, v0, np.zeros(6), (0.0, 0.0, 0.0, 0.0), 0))
            continue
        lam_end, lam_start = blk.lam_end[:, k], blk.lam_start[:, k]
        p_move, p_rem = lam_end - lam_start, lam_end - p
        t_m = _oracle_move_time(float(blk.t_m0_s[k]), p_rem, v, lim, thesis)
        v_c, times, iters = _oracle_stretch(p_rem, v, p_move, t_m, lim, thesis)
        out.append((p0, v0, v_c, (times.t_s, times.t_l, times.t_c, times.t_m), iters))
        p = p + 0.5 * (v + v_c) * times.t_a + v_c * times.t_c
        if blk.blend_out[k]:
            v = v_c
        else:
            p = p + 0.5 * v_c * times.t_a
            v = np.zeros(6)
    return out


def random_chain(rng, n_blk, thesis=False):
    """Random consecutive blocks (slide targets, move times, dwells, blends) as BlockArrays."""
    scale = rng.choice([0.05, 1.0, 5.0, 60.0], size=n_blk)
    step = rng.normal(size=(n_blk, 6)) * scale[:, None]
    step[rng.random(n_blk) < 0.1] *= 0.01                       # some very short moves
    lam = np.cumsum(np.vstack([rng.normal(size=6) * 50, step]), axis=0)
    motion = rng.random(n_blk) > 0.06
    blendable = rng.random(n_blk) < 0.8
    blend_out = blendable & np.r_[motion[1:], False] & motion
    feed = rng.uniform(2.0, 400.0 if thesis else 1500.0, n_blk)   # up to past what limits allow
    dist = np.abs(step).max(axis=1) * rng.uniform(1.0, 2.0, n_blk)
    t_m0 = np.where(motion, dist / feed, 0.0)
    lam_start, lam_end = lam[:-1].copy(), lam[1:].copy()
    lam_end[~motion] = lam_start[~motion]
    lam = np.cumsum(np.vstack([lam_start[:1], lam_end - lam_start]), axis=0)
    return BlockArrays(np.ascontiguousarray(lam[:-1].T), np.ascontiguousarray(lam[1:].T),
                       t_m0, motion, blend_out, np.arange(n_blk), np.arange(n_blk) + 1)


# ------------------------------------------- oracle 2: the block-by-block plan on Python floats
# The planner the kernel was ported from (joint_plan._plan_scalar and scurve's *_scalar laws,
# before the kernel): the same operations in the same order as the kernel. The constants are
# read from joint_plan at each call, as plan_blocks reads them (tests change them).
def _accel_times(dv, j, a):
    """acceleration_times of one float (eqs 5.17–5.20)."""
    dv = abs(dv)
    t_s = math.sqrt(dv / j)
    t_s_peak = a / j
    if t_s > t_s_peak:
        return t_s_peak, dv / (j * t_s_peak) - t_s_peak
    return t_s, 0.0


def _scurve_times(dv, t_m, j, a, short_moves):
    """scurve_times of one block (eqs 5.17–5.21 [5.22–5.24])."""
    t_s, t_l = _accel_times(dv, j, a)
    if not short_moves:
        return t_s, t_l, t_m - 2.0 * t_s - t_l
    t_a = 2.0 * t_s + t_l
    if t_a <= t_m:
        return t_s, t_l, t_m - t_a
    t_s_peak = a / j
    half = 0.5 * t_m
    return (half, 0.0, 0.0) if half < t_s_peak else (t_s_peak, t_m - 2.0 * t_s_peak, 0.0)


def _min_move_time(d, j, a, vel):
    """min_move_time of one float."""
    d = abs(d)
    if d == 0.0:
        return 0.0
    t = (4.0 * d / j) ** (1.0 / 3.0)
    if (d / t if t > 0.0 else 0.0) > a * a / j:
        r = a / j
        t = 0.5 * (r + math.sqrt(r * r + 4.0 * d / a))
    return max(t, d / vel)


def _blend_loop(p_rem, v_prev, p_move, t_m, j, a, blu, short_moves):
    """The §5.4 loop of one block on lists of floats: (v_c, t_s, t_l, t_c, iterations, error,
    converged)."""
    c1 = [x / t_m for x in p_rem]
    c2 = [0.5 * x / t_m for x in v_prev]
    gain = t_m * max(abs(x) for x in c2)

    def times_for(v):
        dv = max(max(abs(x - y), abs(x)) for x, y in zip(v, v_prev))
        return _scurve_times(dv, t_m, j, a, short_moves)

    ts, tl, _ = times_for([x / t_m for x in p_move])
    for it in range(1, jp.BLEND_MAX_ITER + 1):
        t_a = 2.0 * ts + tl
        v = [x - y * t_a for x, y in zip(c1, c2)]
        ts, tl, tc = times_for(v)
        err = gain * abs(t_a - (2.0 * ts + tl))
        done = err < blu
        if done or not err <= jp.BLEND_DIVERGED_MM or it == jp.BLEND_MAX_ITER:
            return v, ts, tl, tc, it, err, done
    raise AssertionError("unreachable")


def float_plan(blk: BlockArrays, p_start, v_start, limits, thesis: bool) -> Plan:
    """plan_blocks block by block on Python floats (raises NumericalError as plan_blocks)."""
    j, a, vel, blu = limits.jerk_mm_s3, limits.accel_mm_s2, limits.vel_mm_s, limits.blu_mm
    tol = jp.LIMIT_REL_TOL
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
            t_m = max(t_m, _min_move_time(max(abs(x) for x in p_rem), j, a, vel))
        elif not thesis:
            t_s, t_l = _accel_times(0.5 * max(abs(x) for x in v), j, a)
            t_m = max(t_m, 2.0 * t_s + t_l)
        total, code = 0, 0
        if not all(map(math.isfinite, p_rem + v + [t_m])):
            code = jp.FAIL_STATE
        for _ in range(jp.MAX_STRETCH_ROUNDS if not code else 0):
            vc, t_s, t_l, t_c, it, _err, ok = _blend_loop(p_rem, v, p_move, t_m, j, a, blu, thesis)
            if thesis:
                total, code = (total + it, 0) if ok else (it, jp.FAIL_LOOP)
                break
            if not ok:                                                   # loop diverged
                t_m = t_m * jp.DIVERGED_STRETCH
                continue
            total += it
            v_max = max(abs(x) for x in vc)
            if v_max > vel * (1.0 + tol):
                t_m = t_m * (v_max / vel * (1.0 + tol))
            elif t_c < -tol * t_m:                                       # short move
                t_m = max(2.0 * t_s + t_l, t_m) * jp.STRETCH_FACTOR
            else:
                break
        else:
            code = code or jp.FAIL_STRETCH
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


def plan_or_error(f, *args):
    try:
        return f(*args)
    except NumericalError as e:
        return str(e)


def assert_same_plan(got, ref):
    """Plans equal bit for bit (dtype, shape, values; NaN where NaN), or the same error text."""
    if isinstance(got, str) or isinstance(ref, str):
        assert got == ref
        return
    for f in PLAN_FIELDS:
        a, b = getattr(got, f), getattr(ref, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        assert np.array_equal(a.view(np.int64) if a.dtype == float else a,
                              b.view(np.int64) if b.dtype == float else b), f      # the bits


def rich_chain(rng, n_blk, thesis=False):
    """Random blocks for the kernel against the float oracle: dwells, stops and blends, tiny
    (down to 1e-9 mm), long (to 800 mm) and null slide moves, reorientations (slides only: the
    move time from the slide displacement), feeds from crawling to well past the limits."""
    kind = rng.choice(4, size=n_blk, p=[0.6, 0.12, 0.18, 0.1])  # line, tiny, long, reorientation
    scale = np.select([kind == 1, kind == 2], [10.0 ** rng.uniform(-9, -3, n_blk),
                                                rng.uniform(50.0, 800.0, n_blk)],
                      10.0 ** rng.uniform(-2, 1.5, n_blk))
    step = rng.normal(size=(n_blk, 6)) * scale[:, None]
    step[rng.random(n_blk) < 0.03] = 0.0                        # no slide motion at all
    motion = rng.random(n_blk) > 0.08
    step[~motion] = 0.0
    lam = np.cumsum(np.vstack([rng.normal(size=6) * 100, step]), axis=0)
    blend_out = (rng.random(n_blk) < 0.75) & np.r_[motion[1:], False] & motion
    feed = 10.0 ** rng.uniform(0.0, 2.8 if thesis else 3.6, n_blk)
    tool = np.abs(step).max(axis=1) * rng.uniform(1.0, 2.5, n_blk)  # tool path >= slide move
    tool[kind == 3] = 0.0                                       # reorientation: from the slides
    length = np.where(tool > 0.0, tool, np.abs(step).max(axis=1))
    length = np.where(length > 0.0, length, 10.0 ** rng.uniform(-3, 0, n_blk))  # pure pose change
    t_m0 = np.where(motion, length / feed, 0.0)
    return BlockArrays(np.ascontiguousarray(lam[:-1].T), np.ascontiguousarray(lam[1:].T), t_m0,
                       motion, blend_out, np.arange(n_blk) * 3 + 7, np.arange(n_blk) * 2 + 1)


def start_state(rng, blk):
    """At rest on the first block's start, off it, or moving (a blended start)."""
    r = rng.random()
    p = blk.lam_start[:, 0] + (rng.normal(size=6) * 10.0 ** rng.uniform(-6, 0) if r > 0.3 else 0.0)
    v = rng.normal(size=6) * 10.0 ** rng.uniform(-1, 2.7) if r > 0.6 else np.zeros(6)
    return p, v


@pytest.mark.parametrize("n_blk,seed", [(1, 0), (2, 1), (31, 2), (33, 3), (64, 4), (97, 5),
                                        (400, 6), (1500, 7)])
def test_planned_chain_is_the_block_by_block_plan_bit_for_bit(n_blk, seed):
    rng = np.random.default_rng(seed)
    blk = random_chain(rng, n_blk)
    p_start = blk.lam_start[:, 0] + rng.normal(size=6) * 1e-3
    v_start = np.zeros(6) if seed % 2 else rng.normal(size=6) * 20.0
    pl = plan_blocks(blk, p_start, v_start, THESIS, False)
    ref = oracle_plan(blk, p_start, v_start, THESIS)
    np.testing.assert_array_equal(pl.p0, np.array([r[0] for r in ref]))
    np.testing.assert_array_equal(pl.v0, np.array([r[1] for r in ref]))
    np.testing.assert_array_equal(pl.v_c, np.array([r[2] for r in ref]))
    np.testing.assert_array_equal(np.stack([pl.t_s, pl.t_l, pl.t_c, pl.t_m], axis=1),
                                  np.array([r[3] for r in ref]))
    np.testing.assert_array_equal(pl.iterations, [r[4] for r in ref])
    assert_same_plan(pl, float_plan(blk, p_start, v_start, THESIS, False))


@pytest.mark.parametrize("seed", range(4))
def test_planned_chain_thesis_short_moves(seed):
    rng = np.random.default_rng(100 + seed)
    blk = random_chain(rng, 150, thesis=True)
    p_start, v_start = blk.lam_start[:, 0], np.zeros(6)
    try:
        ref = oracle_plan(blk, p_start, v_start, THESIS, thesis=True)
    except NumericalError:
        with pytest.raises(NumericalError):
            plan_blocks(blk, p_start, v_start, THESIS, True)
        return
    pl = plan_blocks(blk, p_start, v_start, THESIS, True)
    np.testing.assert_array_equal(pl.v_c, np.array([r[2] for r in ref]))
    np.testing.assert_array_equal(np.stack([pl.t_s, pl.t_l, pl.t_c, pl.t_m], axis=1),
                                  np.array([r[3] for r in ref]))
    assert_same_plan(pl, float_plan(blk, p_start, v_start, THESIS, True))


@pytest.mark.parametrize("n_blk,seed,thesis", [(1, 0, False), (5, 1, False), (40, 2, False),
                                               (300, 3, False), (150, 4, True), (150, 5, True)])
def test_kernel_is_the_float_plan_bit_for_bit(n_blk, seed, thesis):
    rng = np.random.default_rng(200 + seed)
    blk = random_chain(rng, n_blk, thesis=thesis)
    p_start = blk.lam_start[:, 0] + rng.normal(size=6) * 1e-3
    v_start = np.zeros(6) if seed % 2 else rng.normal(size=6) * 20.0
    assert_same_plan(plan_or_error(plan_blocks, blk, p_start, v_start, THESIS, thesis),
                     plan_or_error(float_plan, blk, p_start, v_start, THESIS, thesis))


LIMITS = [THESIS, InterpLimits(jerk_mm_s3=2.0e5, accel_mm_s2=3000.0, vel_mm_s=250.0,
                               sample_period_s=0.0003, blu_mm=1e-3),
          InterpLimits(jerk_mm_s3=5e7, accel_mm_s2=5e4, vel_mm_s=2000.0, sample_period_s=0.0001,
                       blu_mm=1e-5)]


@pytest.mark.parametrize("seed", range(96))
def test_kernel_is_the_float_plan_on_random_chains(seed):
    """Seeded random chains (rich_chain), both modes, three sets of limits: the same bits, or
    the same error."""
    rng = np.random.default_rng(1000 + seed)
    thesis = seed % 3 == 2
    lim = LIMITS[seed % len(LIMITS)]
    blk = rich_chain(rng, int(rng.choice([1, 2, 7, 60, 250, 1000])), thesis)
    p, v = start_state(rng, blk)
    assert_same_plan(plan_or_error(plan_blocks, blk, p, v, lim, thesis),
                     plan_or_error(float_plan, blk, p, v, lim, thesis))


def _poison(blk, rng, what):
    """blk with one non-finite or huge entry at a random block."""
    lam_end, t_m0 = blk.lam_end.copy(), blk.t_m0_s.copy()
    k = int(rng.integers(len(t_m0)))
    bad = rng.choice([np.nan, np.inf, -np.inf])
    if what == "lam_end":
        lam_end[int(rng.integers(6)), k] = bad
    elif what == "t_m0":
        t_m0[k] = bad if blk.motion[k] else t_m0[k]
    elif what == "huge":              # finite, but the loop overflows to inf/NaN
        lam_end[:, k:] += 1.5e308 * np.sign(rng.normal(size=(6, 1)))
    return BlockArrays(blk.lam_start, lam_end, t_m0, blk.motion, blk.blend_out, blk.index,
                       blk.line)


@pytest.mark.parametrize("seed", range(24))
@pytest.mark.parametrize("what", ["p_start", "v_start", "huge_v", "lam_end", "t_m0", "huge"])
def test_kernel_is_the_float_plan_on_non_finite_states(seed, what):
    """A NaN/inf (or overflowing) start state, target or move time: the float planner's error,
    naming the same block, or its plan (NaN/inf included) where the bad value is not caught."""
    rng = np.random.default_rng(5000 + seed)
    thesis = seed % 2 == 1
    blk = rich_chain(rng, int(rng.choice([1, 5, 40])), thesis)
    p, v = start_state(rng, blk)
    if what in ("p_start", "v_start"):
        (p if what == "p_start" else v)[int(rng.integers(6))] = rng.choice([np.nan, np.inf])
    elif what == "huge_v":                      # finite, but its terms overflow
        v[int(rng.integers(6))] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(300, 308)
    else:
        blk = _poison(blk, rng, what)
    got = plan_or_error(plan_blocks, blk, p, v, THESIS, thesis)
    assert_same_plan(got, plan_or_error(float_plan, blk, p, v, THESIS, thesis))


def test_non_finite_state_and_overflow_name_the_block():
    blk = rich_chain(np.random.default_rng(3), 5)
    blk = BlockArrays(blk.lam_start, blk.lam_end, blk.t_m0_s, np.ones(5, bool),
                      np.zeros(5, bool), blk.index, blk.line)
    p = blk.lam_start[:, 0].copy()
    p[2] = np.nan
    with pytest.raises(NumericalError, match=r"^block 7 \(line 1\): the slide state at its start "
                       r"is not finite \(0 iterations\)$"):
        plan_blocks(blk, p, np.zeros(6), THESIS, False)
    # thesis mode: a finite start velocity so large that eq 5.27's terms overflow (inf − inf):
    # the §5.4 loop cannot converge
    v = np.zeros(6)
    v[4] = 1e308
    with pytest.raises(NumericalError, match=r"^block 7 \(line 1\): blended-move loop \(§5.4\) "
                       r"did not converge below 1 BLU \(1 iterations\)$"):
        plan_blocks(blk, blk.lam_start[:, 0], v, THESIS, True)
    assert plan_or_error(float_plan, blk, blk.lam_start[:, 0], v, THESIS, True) == \
        plan_or_error(plan_blocks, blk, blk.lam_start[:, 0], v, THESIS, True)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("limits", [{"BLEND_MAX_ITER": 1}, {"BLEND_MAX_ITER": 2},
                                    {"MAX_STRETCH_ROUNDS": 0}, {"MAX_STRETCH_ROUNDS": 1},
                                    {"MAX_STRETCH_ROUNDS": 3, "BLEND_DIVERGED_MM": 1e-3},
                                    {"STRETCH_FACTOR": 1.5, "DIVERGED_STRETCH": 3.0,
                                     "LIMIT_REL_TOL": 1e-3}])
def test_kernel_is_the_float_plan_with_other_constants(seed, limits, monkeypatch):
    """The constants are passed to the kernel at each call: tighter ones make loops that do not
    converge (thesis mode: FAIL_LOOP) and blocks that run out of stretching rounds."""
    for name, value in limits.items():
        monkeypatch.setattr(jp, name, value)
    rng = np.random.default_rng(7000 + seed)
    thesis = seed % 2 == 1
    blk = rich_chain(rng, int(rng.choice([3, 30, 120])), thesis)
    p, v = start_state(rng, blk)
    assert_same_plan(plan_or_error(plan_blocks, blk, p, v, THESIS, thesis),
                     plan_or_error(float_plan, blk, p, v, THESIS, thesis))


def test_failure_codes(monkeypatch):
    """Each failure code's message, the block and line named, with its iteration count."""
    blk = BlockArrays(np.zeros((6, 2)), np.full((6, 2), 30.0), np.array([0.2, 0.2]),
                      np.ones(2, bool), np.array([True, False]), np.array([4, 5]),
                      np.array([10, 12]))
    v = np.array([300.0, -300.0, 300.0, 300.0, 300.0, 300.0])
    monkeypatch.setattr(jp, "BLEND_MAX_ITER", 1)
    with pytest.raises(NumericalError, match=r"^block 4 \(line 10\): blended-move loop \(§5.4\) "
                       r"did not converge below 1 BLU \(1 iterations\)$"):
        plan_blocks(blk, np.zeros(6), v, THESIS, True)
    monkeypatch.setattr(jp, "BLEND_MAX_ITER", 200)
    monkeypatch.setattr(jp, "MAX_STRETCH_ROUNDS", 0)
    with pytest.raises(NumericalError, match=r"^block 4 \(line 10\): no move time found that "
                       r"keeps the slides within their limits \(0 iterations\)$"):
        plan_blocks(blk, np.zeros(6), v, THESIS, False)


def test_zero_move_time_fails_without_a_crash():
    """A motion block with t_m0 = 0 (joint.py never makes one) divides by zero in the loop: a
    NumericalError in both modes (the float planner would raise ZeroDivisionError)."""
    blk = BlockArrays(np.zeros((6, 1)), np.ones((6, 1)), np.zeros(1), np.ones(1, bool),
                      np.zeros(1, bool), np.array([0]), np.array([1]))
    with pytest.raises(NumericalError, match="blended-move loop"):
        plan_blocks(blk, np.zeros(6), np.zeros(6), THESIS, True)
    still = BlockArrays(np.zeros((6, 1)), np.zeros((6, 1)), np.zeros(1), np.ones(1, bool),
                        np.zeros(1, bool), np.array([0]), np.array([1]))
    with pytest.raises(NumericalError, match="no move time found"):
        plan_blocks(still, np.zeros(6), np.zeros(6), THESIS, False)


def test_empty_batch_and_dwells_only():
    e = BlockArrays(np.zeros((6, 0)), np.zeros((6, 0)), np.zeros(0), np.zeros(0, bool),
                    np.zeros(0, bool), np.zeros(0, int), np.zeros(0, int))
    p, v = np.arange(6.0), -np.arange(6.0)
    pl = plan_blocks(e, p, v, THESIS, False)
    assert pl.p0.shape == (0, 6) and pl.iterations.shape == (0,)
    np.testing.assert_array_equal(pl.p_end, p)
    np.testing.assert_array_equal(pl.v_end, v)
    d = BlockArrays(np.zeros((6, 3)), np.zeros((6, 3)), np.zeros(3), np.zeros(3, bool),
                    np.zeros(3, bool), np.arange(3), np.arange(3))
    assert_same_plan(plan_blocks(d, p, np.zeros(6), THESIS, True),
                     float_plan(d, p, np.zeros(6), THESIS, True))


def test_kernel_runs_in_threads():
    """The kernel releases the GIL: plans made in threads at once are the plans made alone."""
    rng = np.random.default_rng(9)
    jobs = [(rich_chain(rng, 400), np.zeros(6)) for _ in range(4)]
    alone = [plan_blocks(b, b.lam_start[:, 0], v, THESIS, False) for b, v in jobs]
    got = [None] * len(jobs)

    def run(i):
        b, v = jobs[i]
        got[i] = plan_blocks(b, b.lam_start[:, 0], v, THESIS, False)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(len(jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for a, b in zip(got, alone):
        assert_same_plan(a, b)


# ------------------------------------------------------------- the kernel's argument checks
def _kernel_args(n=3):
    rng = np.random.default_rng(0)
    lam0 = rng.normal(size=(6, n))
    args = [lam0, lam0 + 1.0, np.full(n, 0.1), np.ones(n, bool), np.zeros(n, bool), np.zeros(6),
            np.zeros(6), (THESIS.jerk_mm_s3, THESIS.accel_mm_s2, THESIS.vel_mm_s, THESIS.blu_mm),
            False,
            (jp.LIMIT_REL_TOL, jp.BLEND_MAX_ITER, jp.BLEND_DIVERGED_MM, DIVERGED_STRETCH,
             STRETCH_FACTOR, MAX_STRETCH_ROUNDS),
            np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6)), np.empty((4, n)),
            np.empty(n, np.int64), np.empty(6), np.empty(6)]
    return args


def test_kernel_accepts_the_documented_layout():
    """(6, B) targets, bool or uint8 flags, (B, 6) and (4, B) outputs: the float plan."""
    args = _kernel_args()
    blk = BlockArrays(args[0], args[1], args[2], args[3], args[4], np.arange(3), np.arange(3))
    ref = float_plan(blk, args[5], args[6], THESIS, False)
    for flags in (bool, np.uint8):
        args[3], args[4] = args[3].astype(flags), args[4].astype(flags)
        assert _cplan.plan(*args) == (-1, 0, 0)
        p0, v0, v_c, times, iters, p_end, v_end = args[10:]
        assert_same_plan(Plan(p0, v0, v_c, *times, iters, p_end, v_end), ref)


def _bad_arguments():
    n = 3
    yield 0, np.zeros((n, 6)), ValueError                    # blocks first: transposed
    yield 0, np.zeros((6, n), np.float32), TypeError
    yield 1, np.zeros((6, n + 1)), ValueError
    yield 1, np.zeros((6, 2 * n))[:, ::2], TypeError         # not contiguous
    yield 2, np.zeros(n, np.int64), TypeError
    yield 2, np.zeros((n, 1)), ValueError
    yield 2, [0.1, 0.1, 0.1], TypeError                      # not a buffer
    yield 3, np.ones(n, np.int64), TypeError
    yield 3, np.ones(n + 1, bool), ValueError
    yield 4, None, TypeError
    yield 5, np.zeros(5), ValueError
    yield 6, np.zeros((1, 6)), ValueError
    yield 7, (4e5, 1e4, 600.0), TypeError
    yield 7, (4e5, 1e4, 600.0, "x"), TypeError
    yield 9, (1e-9, 200, 1e9, 1.5, 1.001), TypeError
    yield 9, (1e-9, 0, 1e9, 1.5, 1.001, 200), ValueError     # BLEND_MAX_ITER < 1
    yield 9, (1e-9, 200, 1e9, 1.5, 1.001, -1), ValueError
    yield 10, np.empty((n, 5)), ValueError
    yield 10, np.empty((n, 6)).T.copy(), ValueError
    yield 11, np.empty((n, 6))[::-1], TypeError
    ro = np.empty((n, 6))
    ro.flags.writeable = False
    yield 12, ro, TypeError                                 # read-only output
    yield 12, b"\0" * (8 * 6 * n), TypeError
    yield 13, np.empty((n, 4)), ValueError
    yield 14, np.empty(n, np.int32), TypeError
    yield 14, np.empty(n, np.float64), TypeError
    yield 15, np.empty(7), ValueError
    yield 16, np.empty(6, np.float32), TypeError


@pytest.mark.parametrize("pos,bad,exc", list(_bad_arguments()))
def test_kernel_rejects_bad_arguments(pos, bad, exc):
    args = _kernel_args()
    args[pos] = bad
    for a in args[10:]:
        if isinstance(a, np.ndarray) and a.flags.writeable:
            a[...] = 0
    with pytest.raises(exc):
        _cplan.plan(*args)
    for a in args[10:]:                                      # nothing written
        if isinstance(a, np.ndarray) and a.flags.writeable and a.dtype in (float, np.int64):
            assert not a.any()
    with pytest.raises(TypeError):
        _cplan.plan(*_kernel_args()[:-1])                    # too few arguments


# ------------------------------------------------------------- the stream against the plan
def random_program(rng, n_blk):
    p, n = np.array([0.0, 0.0, 2000.0]), np.array([0.0, 0.0, 1.0])
    blocks = []
    for i in range(n_blk):
        r = rng.random()
        if r < 0.05:
            blocks.append(dwell(i, p, float(rng.choice([0.0, 0.004, 0.02]))))
            continue
        q = p + rng.normal(size=3) * rng.choice([0.3, 2.0, 15.0])
        n1 = n
        if rng.random() < 0.3:
            n1 = np.array([0.2 * rng.normal(), 0.2 * rng.normal(), 1.0])
            n1 /= np.linalg.norm(n1)
        blocks.append(line(i, p, q, float(rng.uniform(5, 600)),
                           "blended" if rng.random() < 0.75 else "exact", n0=n, n1=n1))
        p, n = q, n1
    return blocks


def reference_stream(blocks, ik, lim):
    """Samples from the oracle plan, each block evaluated on its own."""
    G = np.array([b.start.G for b in blocks] + [b.end.G for b in blocks])
    nn = np.array([b.start.n for b in blocks] + [b.end.n for b in blocks])
    lam = ik(G, nn / np.linalg.norm(nn, axis=1, keepdims=True))
    nb = len(blocks)
    motion = np.array([b.kind != "dwell" for b in blocks])
    dG = np.linalg.norm(G[nb:] - G[:nb], axis=1)
    feed = np.array([b.feed_mm_s for b in blocks])
    with np.errstate(divide="ignore", invalid="ignore"):
        t_m0 = np.where(dG >= 1e-9, dG, np.abs(lam[nb:] - lam[:nb]).max(axis=1)) / feed
    blendable = np.array([b.blend == "blended" and b.stop is None for b in blocks])
    blend_out = blendable & np.r_[motion[1:], False]
    blk = BlockArrays(lam[:nb].T.copy(), lam[nb:].T.copy(), np.where(motion, t_m0, 0.0),
                      motion, blend_out, np.arange(nb), np.arange(nb) + 1)
    plan = oracle_plan(blk, lam[0], np.zeros(6), lim)
    t, segs = 0.0, []
    for k, (p0, v0, v_c, times, _) in enumerate(plan):
        if not motion[k]:
            d = max(blocks[k].dwell_s, 0.0)
            segs.append((t, d, np.array([d]), np.zeros((1, 6)), p0, v0, None))
            t += d
            continue
        st = SCurveTimes(*times)
        durs, jerk = move_phases(v0, v_c, st, stop=not blend_out[k])
        segs.append((t, float(durs.sum()), durs, jerk, p0, v0, st))
        t += float(durs.sum())
    # the stream runs on until the last blended block's pose has decelerated
    end = max([t] + [t0 + dur + st.t_a for k, (t0, dur, _, _, _, _, st) in enumerate(segs)
                     if st is not None and blend_out[k] and st.t_s > 0.0])
    n_samp = int(np.ceil(end / lim.sample_period_s - 1e-9)) + 1
    ts = np.arange(n_samp) * lim.sample_period_s
    out = {f: np.zeros((n_samp, 6)) for f in ("position", "velocity", "acceleration", "jerk")}
    label = np.full(n_samp, -1)
    pose = np.tile(np.r_[G[0], nn[0] / np.linalg.norm(nn[0])], (n_samp, 1))
    for k, (t0, dur, durs, jerk, p0, v0, st) in enumerate(segs):
        inside = (ts >= t0) & (ts < t0 + dur)
        prof, (_, p_end, _, _) = PiecewiseJerk.integrate(t0, durs, jerk, p0, v0, np.zeros(6))
        if inside.any():
            vals = prof.evaluate(ts[inside])
            for f, x in zip(("position", "velocity", "acceleration", "jerk"), vals):
                out[f][inside] = x
            label[inside] = k
        if k == len(segs) - 1:          # the samples after the end hold the final position
            out["position"][ts >= t0 + dur] = p_end
            label[ts >= t0 + dur] = k
        if st is None or st.t_m <= 0.0:
            continue
        # pose progress: the block's unit single move from t0, s = 1 after t_m + t_a
        k_s = st.jerk_scale / st.t_m
        sd, sj = move_phases(np.zeros(1), np.array([1.0 / st.t_m]), st, stop=True)
        prof, _ = PiecewiseJerk.integrate(t0, sd, sj, np.zeros(1), np.zeros(1), np.zeros(1))
        assert np.isclose(abs(sj).max(), k_s)
        s = np.zeros(n_samp)
        live = ts >= t0
        s[live] = prof.evaluate(ts[live])[0][:, 0]
        s[ts >= t0 + st.t_m + st.t_a] = 1.0
        pose += s[:, None] * np.r_[G[nb + k] - G[k], nn[nb + k] - nn[k]]
    out["G"], n_vec = pose[:, :3], pose[:, 3:]
    out["n"] = n_vec / np.linalg.norm(n_vec, axis=1, keepdims=True)
    out["block"] = label
    return out


@pytest.mark.parametrize("seed,which", [(0, "linear"), (1, "nonlinear"), (2, "linear"),
                                        (3, "nonlinear"), (4, "nonlinear")])
def test_stream_is_the_plan_evaluated_block_by_block(seed, which):
    rng = np.random.default_rng(seed)
    blocks = random_program(rng, int(rng.integers(20, 120)))
    ik = fake_ik if which == "linear" else nonlinear_ik
    ji = JointInterpolator(ik, THESIS, chunk_samples=int(rng.choice([700, 4096])))
    chunks = list(ji.generate(blocks))
    got = {f: np.concatenate([getattr(c, f) for c in chunks])
           for f in ("position", "velocity", "acceleration", "jerk", "G", "n", "block")}
    ref = reference_stream(blocks, ik, THESIS)
    assert len(got["position"]) == len(ref["position"]) == ji.summary.samples
    for f, atol in (("position", 1e-9), ("velocity", 1e-7), ("acceleration", 1e-4),
                    ("jerk", 1e-2), ("G", 1e-9), ("n", 1e-12)):
        np.testing.assert_allclose(got[f], ref[f], rtol=0, atol=atol, err_msg=f)
    # labels: the block whose interval holds the sample (the final hold: the last block)
    idx = np.array([b.index for b in blocks])
    lab = np.where(ref["block"] >= 0, idx[np.maximum(ref["block"], 0)], -1)
    moving = lab >= 0
    np.testing.assert_array_equal(got["block"][moving], lab[moving])
