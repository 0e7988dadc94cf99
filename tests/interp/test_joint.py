"""Joint (thesis) mode: durations, end positions, limits, continuity, streaming, §5.6.2 shapes."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from interp_helpers import THESIS, collect, dwell, fake_ik, line, nonlinear_ik
from tiarapost.errors import NumericalError, ProgramError, UsageError
from tiarapost.interp import InterpLimits, Interpolator, JointInterpolator
from scurve_laws import time_parameters

TS = THESIS.sample_period_s
#: relative slack on the limits (the timing law meets them to rounding)
REL = 1e-9


def run(blocks, ik=fake_ik, limits=THESIS, **kw):
    ji = JointInterpolator(ik, limits, **kw)
    out = collect(ji.generate(blocks))
    return out, ji.summary


def ik1(G, n=(0, 0, 1)):
    return fake_ik(np.atleast_2d(np.asarray(G, float)), np.atleast_2d(np.asarray(n, float)))[0]


def test_protocol_and_limits_from_machine():
    from tiarapost.machine.config import load_machine_config
    assert isinstance(JointInterpolator(fake_ik, THESIS), Interpolator)
    assert InterpLimits.from_machine(load_machine_config()) == THESIS           # §5.2.4, §5.5
    with pytest.raises(UsageError):
        InterpLimits(0.0, 1e4, 600.0, TS, 1e-3)


def test_single_move_duration_is_eq_5_16_plus_dwells():
    a, b, F = (0, 0, 2000), (-200, 150, 2010), 40.0
    blocks = [dwell(0, a, 0.05), line(1, a, b, F), dwell(2, b, 0.05)]
    out, s = run(blocks)
    d = ik1(b) - ik1(a)
    t_m = np.linalg.norm(np.subtract(b, a)) / F                               # eq 5.7
    times = time_parameters(np.max(np.abs(d)) / t_m, t_m, 4e5, 1e4)           # eqs 5.9, 5.17–5.21
    expected = 0.05 + t_m + times.t_a + 0.05                                   # eq 5.16 + dwells
    assert s.duration_s == pytest.approx(expected, rel=1e-12)
    assert abs((s.samples - 1) * TS - expected) < TS                           # to one sample
    assert s.blocks.t_m_s[1] == pytest.approx(t_m) and s.blocks.feed_achieved_mm_s[1] == pytest.approx(F)
    # the move starts after the start dwell and every sample is labelled with its block
    moving = np.flatnonzero(np.any(out["velocity"] != 0, axis=1))
    assert moving[0] * TS >= 0.05 - TS and moving[-1] * TS <= 0.05 + t_m + times.t_a
    assert set(np.unique(out["block"][:int(0.049 / TS)])) == {0}
    assert set(np.unique(out["block"][-int(0.049 / TS):])) == {2}
    np.testing.assert_array_equal(out["line"], out["block"] + 1)
    np.testing.assert_allclose(out["position"][-1], ik1(b), atol=THESIS.blu_mm)
    np.testing.assert_allclose(out["G"][-1], b, atol=1e-9)


def test_samples_at_k_times_ts_in_bounded_chunks():
    blocks = [line(i, (10 * i, 0, 2000), (10 * (i + 1), 0, 2000), 30.0) for i in range(6)]
    out, s = run(blocks, chunk_samples=1000)
    assert max(out["sizes"]) <= 1000
    assert out["k0"] == list(itertools.accumulate([0] + out["sizes"][:-1]))
    assert sum(out["sizes"]) == s.samples
    assert s.duration_s <= (s.samples - 1) * TS < s.duration_s + TS


def _random_program(draw_blocks, blend_flags, feeds, tilt):
    blocks, p = [], np.array([0.0, 0.0, 2000.0])
    n = np.array([0.0, 0.0, 1.0])
    for i, (d, bl, F, tl) in enumerate(zip(draw_blocks, blend_flags, feeds, tilt)):
        q = p + d
        n1 = n if not tl else np.array([0.2 * np.sin(i), 0.2 * np.cos(i), 1.0])
        n1 = n1 / np.linalg.norm(n1)
        blocks.append(line(i, p, q, F, "blended" if bl else "exact", n0=n, n1=n1))
        p, n = q, n1
    return blocks


programs = st.integers(1, 7).flatmap(lambda k: st.tuples(
    st.lists(st.lists(st.floats(-120, 120), min_size=3, max_size=3).map(np.array),
             min_size=k, max_size=k),
    st.lists(st.booleans(), min_size=k, max_size=k),
    st.lists(st.floats(0.5, 2000.0), min_size=k, max_size=k),      # up to 3× what the limits allow
    st.lists(st.booleans(), min_size=k, max_size=k)))


@given(programs, st.sampled_from(["linear", "nonlinear"]))
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_random_programs_respect_limits_end_on_target_and_are_continuous(prog, which):
    blocks = _random_program(*prog)
    ik = fake_ik if which == "linear" else nonlinear_ik
    out, s = run(blocks, ik=ik, chunk_samples=4096)
    p, v, a, j = out["position"], out["velocity"], out["acceleration"], out["jerk"]
    # limits on every sample (the interpolator lowers the feed where they would be exceeded)
    assert np.all(np.abs(j) <= THESIS.jerk_mm_s3 * (1 + REL))
    assert np.all(np.abs(a) <= THESIS.accel_mm_s2 * (1 + REL))
    assert np.all(np.abs(v) <= THESIS.vel_mm_s * (1 + REL))
    assert np.all(s.blocks.feed_achieved_mm_s <= s.blocks.feed_mm_s * (1 + REL))
    # every axis ends where IK of the final pose puts it, within 1 BLU, at rest
    last = blocks[-1].end
    target = ik(np.array([last.G]), np.array([last.n]))[0]
    assert np.max(np.abs(p[-1] - target)) < THESIS.blu_mm
    assert s.end_error_mm < THESIS.blu_mm
    np.testing.assert_allclose(v[-1], 0.0, atol=1e-9)
    # continuity: sample-to-sample differences bounded by the limits
    assert np.all(np.abs(np.diff(a, axis=0)) <= THESIS.jerk_mm_s3 * TS * (1 + 1e-6))
    assert np.all(np.abs(np.diff(v, axis=0)) <= THESIS.accel_mm_s2 * TS * (1 + 1e-6))
    # position consistent with velocity: trapezoid rule error ≤ J T_s³ / 12 + a T_s²/... bound
    dp = np.diff(p, axis=0) - 0.5 * (v[1:] + v[:-1]) * TS
    assert np.all(np.abs(dp) <= THESIS.jerk_mm_s3 * TS**3 / 6 + 1e-9)
    # the commanded pose moves continuously (no jumps larger than v_peak-ish tool motion)
    assert np.max(np.linalg.norm(np.diff(out["G"], axis=0), axis=1), initial=0) < 2000 * TS * 1.01
    np.testing.assert_allclose(out["G"][-1], last.G, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(out["n"], axis=1), 1.0)


def test_excessive_feed_is_lowered_not_exceeded():
    a, b = (0, 0, 2000), (2, 0, 2000)                                          # a 2 mm block at 600 mm/s
    out, s = run([line(0, a, b, 600.0)])
    assert s.blocks.feed_achieved_mm_s[0] < 600.0
    assert s.peak_jerk_mm_s3.max() <= THESIS.jerk_mm_s3 * (1 + REL)
    # the thesis verbatim (short-move rules 5.22–5.24) keeps t_m = |ΔG|/F and breaks the jerk limit
    out_t, s_t = run([line(0, a, b, 600.0)], thesis_short_moves=True)
    assert s_t.blocks.feed_achieved_mm_s[0] == pytest.approx(600.0)
    assert s_t.peak_jerk_mm_s3.max() > THESIS.jerk_mm_s3
    assert s_t.end_error_mm < THESIS.blu_mm


def test_velocity_limit_lowers_the_feed():
    lim = InterpLimits(4e5, 1e4, 20.0, TS, 20 / 8192)                         # v_peak 20 mm/s
    out, s = run([line(0, (0, 0, 2000), (0, 100, 2000), 100.0)], limits=lim)
    assert s.peak_vel_mm_s.max() == pytest.approx(20.0, rel=1e-6)
    assert s.blocks.feed_achieved_mm_s[0] < 100.0


def test_pure_reorientation_uses_feed_as_fastest_slide_speed():
    G = (0, 0, 2000)
    n1 = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    blk = line(0, G, G, 10.0, n1=tuple(n1))
    out, s = run([blk])
    d = np.max(np.abs(ik1(G, n1) - ik1(G)))
    assert s.blocks.t_m_s[0] == pytest.approx(d / 10.0)
    np.testing.assert_allclose(out["n"][-1], n1, atol=1e-9)


def test_null_and_dwell_blocks():
    a = (0, 0, 2000)
    out, s = run([line(0, a, a, 10.0), dwell(1, a, 0.003), line(2, a, (1, 0, 2000), 10.0)])
    assert s.blocks.t_m_s[0] == 0.0 and s.blocks.iterations[0] == 0
    assert 0 not in set(out["block"].tolist())
    assert np.count_nonzero(out["block"] == 1) in (10, 11)   # 0.003 s / 0.3 ms, boundary rounding


def test_blended_run_does_not_stop_and_g61_does():
    pts = [(0, 0, 2000), (30, 0, 2000), (60, 10, 2000), (90, 10, 2000)]
    blended = [line(i, pts[i], pts[i + 1], 50.0, "blended") for i in range(3)]
    exact = [line(i, pts[i], pts[i + 1], 50.0, "exact") for i in range(3)]
    ob, sb = run(blended)
    oe, se = run(exact)
    speed = lambda o: np.max(np.abs(o["velocity"]), axis=1)
    # blended: no sample inside the run has every slide at rest; exact: stops at each block end
    assert np.all(speed(ob)[np.flatnonzero(ob["block"] == 1)] > 0)
    ends = np.searchsorted(np.arange(se.samples) * TS, se.blocks.t_start_s[1:])
    assert np.all(speed(oe)[ends - 1] < 1.0)
    assert sb.duration_s < se.duration_s
    assert sb.blocks.iterations[1] >= 1


def test_rectangle_235_mm_s_profile_shapes():
    """§5.6.2: a start block from the origin, then a 10-block rectangle, blended at 235 mm/s."""
    z = 2000.0
    c = [(100, 100), (100, 0), (100, -100), (33.3, -100), (-33.3, -100), (-100, -100),
         (-100, 0), (-100, 100), (-33.3, 100), (33.3, 100), (100, 100)]
    pts = [(0.0, 0.0, z)] + [(x, y, z) for x, y in c]
    blocks = [line(i, pts[i], pts[i + 1], 235.0, "blended") for i in range(len(pts) - 1)]
    out, s = run(blocks)
    bt = s.blocks
    # feed achieved everywhere (no limit stretching), triangular acceleration (t_l = 0) and a
    # constant-velocity line in every block (t_c > 0): pure S velocity transitions
    np.testing.assert_allclose(bt.feed_achieved_mm_s, 235.0)
    assert np.all(bt.t_l_s == 0.0) and np.all(bt.t_c_s > 0.0)
    assert s.peak_accel_mm_s2.max() < THESIS.accel_mm_s2
    assert s.peak_jerk_mm_s3.max() == pytest.approx(THESIS.jerk_mm_s3, rel=1e-9)
    # no stop between the first and last block
    inside = (out["block"] > 0) & (out["block"] < len(blocks) - 1)
    assert np.all(np.max(np.abs(out["velocity"][inside]), axis=1) > 0)
    # blocks 2 and 3 (thesis numbering; our 1 and 2) go along −Y: axes 0–3 negative, 4–5 positive
    for k in (1, 2):
        seg = (out["block"] == k)
        v_mid = out["velocity"][np.flatnonzero(seg)[len(np.flatnonzero(seg)) // 2 + 200]]
        assert np.all(v_mid[:4] < 0) and np.all(v_mid[4:] > 0)
    # acceleration is triangular: at most one sample near each peak, ramps of jerk ±J
    j = out["jerk"][:, 0]
    assert set(np.unique(np.sign(j[j != 0]))) <= {-1.0, 1.0}
    np.testing.assert_allclose(np.abs(j[j != 0]).max(), np.abs(out["jerk"]).max(axis=0)[0])


def test_streaming_is_lazy_in_the_program():
    """Memory bound: the generator consumes blocks as it goes (an endless program works)."""
    consumed = []

    def endless():
        for i in itertools.count():
            consumed.append(i)
            x = 5.0 * (i % 2)
            yield line(i, (x, 0, 2000), (5.0 - x, 0, 2000), 50.0, "blended")

    gen = JointInterpolator(fake_ik, THESIS, chunk_samples=2048).generate(endless())
    first = [next(gen) for _ in range(5)]
    assert [c.k0 for c in first] == [0, 2048, 4096, 6144, 8192]
    assert len(consumed) < 5000


def test_bad_feed_and_bad_ik():
    with pytest.raises(ProgramError):
        list(JointInterpolator(fake_ik, THESIS).generate([line(0, (0, 0, 0), (1, 0, 0), 0.0)]))
    nan_ik = lambda G, n: np.full((len(G), 6), np.nan)
    with pytest.raises(NumericalError):
        list(JointInterpolator(nan_ik, THESIS).generate([line(0, (0, 0, 0), (1, 0, 0), 1.0)]))


def test_a_block_table_gives_the_stream_of_its_blocks_bit_for_bit():
    """A BlockTable is read a column slice at a time (no Block made): the same chunks, summary
    and errors as its blocks as a list (dwells, null blocks, exact and blended blocks, a stop,
    a first batch smaller than the program)."""
    from tiarapost.blocks import Block
    from tiarapost.blocktable import BlockTable
    from tiarapost.interp import joint

    rng = np.random.default_rng(4)
    pts = np.c_[rng.uniform(-30, 30, (61, 2)), np.full(61, 2000.0)]
    pts[7] = pts[6]                                                 # a null block
    blocks = [line(i, tuple(pts[i]), tuple(pts[i + 1]), float(rng.uniform(20, 80)),
                   "blended" if i % 7 else "exact") for i in range(60)]
    blocks[20] = dwell(20, blocks[19].end.G, 0.004)
    b = blocks[33]
    blocks[33] = Block(index=33, line=b.line, column=1, kind="linear", start=b.start,
                       end=b.end, feed_mm_s=b.feed_mm_s, blend="blended", stop="M1")
    table = BlockTable.from_blocks(blocks)
    first = joint.FIRST_BATCH_BLOCKS
    try:
        joint.FIRST_BATCH_BLOCKS = 16
        (a, sa), (t, st_) = run(blocks), run(table)
    finally:
        joint.FIRST_BATCH_BLOCKS = first
    for k in a:
        assert np.array_equal(a[k], t[k]), k
    for f in ("index", "t_start_s", "t_m_s", "feed_achieved_mm_s", "iterations"):
        assert np.array_equal(getattr(sa.blocks, f), getattr(st_.blocks, f), equal_nan=True), f
    bad = list(blocks)
    b = bad[41]
    bad[41] = Block(index=41, line=b.line, column=3, kind="linear", start=b.start, end=b.end,
                    feed_mm_s=0.0)
    msgs = []
    for prog in (bad, BlockTable.from_blocks(bad)):
        with pytest.raises(ProgramError) as e:
            run(prog)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1] and "block 41" in msgs[0]


def test_empty_program():
    out = list((ji := JointInterpolator(fake_ik, THESIS)).generate([]))
    assert out == [] and ji.summary.samples == 0


def test_rectangle_with_the_real_inverse_kinematics():
    """§5.6.2 with the machine's IK: triangular acceleration, pure S velocity, and on the −Y
    blocks (thesis blocks 2 and 3) axes 0–3 move negative (up, towards home), 4–5 positive."""
    kin = pytest.importorskip("tiarapost.kinematics")
    from tiarapost.machine import load_machine
    m = load_machine()
    ik = lambda G, n: kin.inverse(m, G, n).slides
    z = 2064.0
    c = [(150, 100), (150, 0), (150, -100), (50, -100), (-50, -100), (-150, -100), (-150, 0),
         (-150, 100), (-50, 100), (50, 100), (150, 100)]
    pts = [(0.0, 0.0, z)] + [(x, y, z) for x, y in c]
    blocks = [line(i, pts[i], pts[i + 1], 235.0, "blended") for i in range(len(pts) - 1)]
    out, s = run(blocks, ik=ik)
    np.testing.assert_allclose(s.blocks.feed_achieved_mm_s, 235.0)
    assert np.all(s.blocks.t_l_s == 0.0) and np.all(s.blocks.t_c_s > 0.0)
    assert s.peak_accel_mm_s2.max() < THESIS.accel_mm_s2
    for k in (1, 2):
        idx = np.flatnonzero(out["block"] == k)
        v_mid = out["velocity"][idx[len(idx) // 2]]
        assert np.all(v_mid[:4] < 0) and np.all(v_mid[4:] > 0)
    target = ik(np.array([pts[-1]]), np.array([[0.0, 0.0, 1.0]]))[0]
    assert np.max(np.abs(out["position"][-1] - target)) < THESIS.blu_mm


def test_summary_peaks_bound_every_sample():
    pts = [(0, 0, 2000), (40, 0, 2000), (40, 30, 2010), (0, 0, 2000)]
    blocks = [line(i, pts[i], pts[i + 1], 150.0, "blended") for i in range(3)]
    out, s = run(blocks)
    for key, peak in (("velocity", s.peak_vel_mm_s), ("acceleration", s.peak_accel_mm_s2),
                      ("jerk", s.peak_jerk_mm_s3)):
        sampled = np.max(np.abs(out[key]), axis=0)
        assert np.all(sampled <= peak * (1 + 1e-12))
        assert np.all(sampled >= peak * 0.98)      # 0.3 ms sampling sees (almost) the peak


def test_joint_mode_bows_the_tool_tip_as_measured():
    """BRIEF §4: straight joint-space moves between block ends bow the tool tip off the line
    (Appendix A machine, n = (0,0,1)): 282.8 mm in one block 7.4 mm, in 6 blocks 0.21 mm."""
    kin = pytest.importorskip("tiarapost.kinematics")
    from tiarapost.machine import load_machine
    m = load_machine()
    ik = lambda G, n: kin.inverse(m, G, n).slides
    a, b = np.array([0.0, -100.0, 2064.0]), np.array([-200.0, 100.0, 2064.0])
    u = (b - a) / np.linalg.norm(b - a)
    for n_blocks, expected in ((1, 7.4), (6, 0.21)):
        pts = [a + (b - a) * i / n_blocks for i in range(n_blocks + 1)]
        blocks = [line(i, pts[i], pts[i + 1], 20.0) for i in range(n_blocks)]
        out, _ = run(blocks, ik=ik)
        fk = kin.forward(m, out["position"][::40], guess_G=a)
        assert fk.converged.all()
        r = fk.G - a
        bow = np.max(np.linalg.norm(r - np.outer(r @ u, u), axis=1))
        assert bow == pytest.approx(expected, abs=0.01)


def test_program_stop_and_dwell_end_a_blended_run():
    from dataclasses import replace
    pts = [(0, 0, 2000), (30, 0, 2000), (60, 10, 2000), (90, 10, 2000)]
    blocks = [line(i, pts[i], pts[i + 1], 50.0, "blended") for i in range(3)]
    stopped = [blocks[0], replace(blocks[1], stop="M0"), blocks[2]]
    with_dwell = [blocks[0], dwell(1, pts[1], 0.01), replace(blocks[1], index=2, line=3),
                  replace(blocks[2], index=3, line=4)]
    for prog, stop_block in ((stopped, 1), (with_dwell, 0)):
        out, s = run(prog)
        bt = s.blocks
        # the stopping block returns to rest (t_m + t_a, eq 5.16); the block before it blends (t_m)
        assert bt.t_start_s[stop_block + 1] - bt.t_start_s[stop_block] == pytest.approx(
            bt.t_m_s[stop_block] + bt.t_a_s[stop_block], rel=1e-12)
        if stop_block:
            assert bt.t_start_s[1] - bt.t_start_s[0] == pytest.approx(bt.t_m_s[0], rel=1e-12)
        k = np.flatnonzero(out["block"] == stop_block)[-1]          # its last sample
        assert np.max(np.abs(out["velocity"][k])) < 0.5               # within one sample of rest


def test_pose_of_a_blend_into_a_short_block_ends_exact():
    """Hypothesis found it: a 1 mm block at F2 blended into a 1 mm block at F47 — the first
    block's pose decelerates over its own t_a (44 ms), longer than the short block (43 ms);
    the stream now runs until that tail ends, so the last commanded pose is the program's
    end (it was 1.47 µm short)."""
    blocks = _random_program([np.array([0., 0., 9.]), np.array([0., 1., 0.]),
                              np.array([0., 0., 1.])], [True, True, False], [200.0, 2.0, 47.0],
                             [False, False, False])
    out, s = run(blocks, ik=nonlinear_ik, chunk_samples=4096)
    np.testing.assert_allclose(out["G"][-1], blocks[-1].end.G, atol=1e-9)
    np.testing.assert_allclose(out["velocity"][-1], 0.0, atol=1e-9)
    assert s.end_error_mm < THESIS.blu_mm


def test_chunk_buffers_are_reused_only_once_released():
    """A chunk's buffer is written again only after the consumer has let go of it: chunks kept
    (or one of their arrays kept) stay as they were emitted."""
    blocks = [line(0, (0, 0, 2000), (-80, 40, 2000), 100.0),
              line(1, (-80, 40, 2000), (30, -60, 2010), 300.0, "blended"),
              line(2, (30, -60, 2010), (0, 0, 2000), 200.0)]
    kept = list(JointInterpolator(fake_ik, THESIS, chunk_samples=256).generate(blocks))
    ref = [(c.position.copy(), c.G.copy()) for c in kept]
    held = []
    for i, c in enumerate(JointInterpolator(fake_ik, THESIS, chunk_samples=256).generate(blocks)):
        np.testing.assert_array_equal(c.position, ref[i][0])
        if i % 3 == 0:
            held.append((i, c.G))              # one view of the buffer keeps it
        del c
    for i, G in held:
        np.testing.assert_array_equal(G, ref[i][1])
    for c, (p, G) in zip(kept, ref):
        np.testing.assert_array_equal(c.position, p)
        np.testing.assert_array_equal(c.G, G)
