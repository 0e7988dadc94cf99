"""Joint mode planned on arrays (issue 14) against the block-by-block oracle.

The oracle below is the per-block planner as it was before vectorising (the chain of §5.2.4–§5.4,
one block at a time, with the scalar §5.4 loop): the batched planner must give the same plan bit
for bit. The stream of ``generate()`` is checked against an independent evaluation of that
plan: each block's slides integrated on their own (:class:`PiecewiseJerk`) and the commanded pose
from its definition ``G(t) = G_0 + Σ_k s_k(t) ΔG_k`` (each block's unit single move).
"""
from __future__ import annotations

import numpy as np
import pytest

from interp_helpers import THESIS, dwell, fake_ik, line, nonlinear_ik
from tiarapost.errors import NumericalError
from tiarapost.interp import JointInterpolator
from tiarapost.interp.joint_plan import (DIVERGED_STRETCH, MAX_STRETCH_ROUNDS, STRETCH_FACTOR,
                                         BlockArrays, plan_blocks)
from tiarapost.interp.phases import PiecewiseJerk
from tiarapost.interp.scurve import (LIMIT_REL_TOL, SCurveTimes, acceleration_times,
                                     blend_target_velocity, min_move_time, move_phases)

TS = THESIS.sample_period_s


# ------------------------------------------------------------------ the block-by-block oracle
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


@pytest.mark.parametrize("n_blk,seed", [(1, 0), (2, 1), (31, 2), (33, 3), (64, 4), (97, 5),
                                        (400, 6), (1500, 7)])
def test_batched_plan_is_the_block_by_block_plan_bit_for_bit(n_blk, seed):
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


@pytest.mark.parametrize("n_blk,seed,thesis", [(1, 0, False), (5, 1, False), (40, 2, False),
                                               (300, 3, False), (150, 4, True), (150, 5, True)])
def test_lanes_and_floats_plan_the_same_bits(n_blk, seed, thesis, monkeypatch):
    """Small batches are planned on Python floats (SCALAR_MAX_BLOCKS): the lanes give the same
    plan bit for bit, and the same error where a block cannot be planned."""
    import tiarapost.interp.joint_plan as jp

    rng = np.random.default_rng(200 + seed)
    blk = random_chain(rng, n_blk, thesis=thesis)
    p_start = blk.lam_start[:, 0] + rng.normal(size=6) * 1e-3
    v_start = np.zeros(6) if seed % 2 else rng.normal(size=6) * 20.0
    plans = []
    for limit in (10 ** 9, 0):                     # floats, then lanes
        monkeypatch.setattr(jp, "SCALAR_MAX_BLOCKS", limit)
        try:
            plans.append(plan_blocks(blk, p_start, v_start, THESIS, thesis))
        except NumericalError as e:
            plans.append(str(e))
    if isinstance(plans[0], str) or isinstance(plans[1], str):
        assert plans[0] == plans[1]
        return
    for f in ("p0", "v0", "v_c", "t_s", "t_l", "t_c", "t_m", "iterations", "p_end", "v_end"):
        a, b = getattr(plans[0], f), getattr(plans[1], f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        np.testing.assert_array_equal(a, b, err_msg=f)


@pytest.mark.parametrize("seed", range(4))
def test_batched_plan_thesis_short_moves(seed):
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
