"""Cartesian (path-exact) mode: FK deviation, limits, look-ahead, blending, joint-mode bowing."""
from __future__ import annotations

import numpy as np
import pytest

from cartesian_helpers import (FK_EPS_MM, PIECE_FIELDS, check_limits, concat,
                               joint_linear_chunks, limits, machine, pieces_of_any_batch,
                               polyline, tip_speed)
from tiarapost.blocks import Block, Pose
from tiarapost.interp.base import Interpolator
from tiarapost.interp.cartesian import CartesianInterpolator
from tiarapost.interp.deviation import path_deviation
from tiarapost.kinematics import inverse


def run(blocks, **kw):
    ci = CartesianInterpolator(machine(), limits(), **kw)
    s = concat(ci.generate(blocks))
    return ci, s


def test_protocol_and_summary():
    ci, s = run(polyline([(0, -100, 2064), (-200, 100, 2064)], 64.0))
    assert isinstance(ci, Interpolator)
    assert ci.summary.mode == "cartesian" and ci.summary.samples == len(s["k"])
    assert ci.summary.end_error_mm < limits().blu_mm
    # the machine ends where IK of the final pose puts it, at rest
    lam = inverse(machine(), (-200, 100, 2064), (0, 0, 1)).slides[0]
    np.testing.assert_allclose(s["position"][-1], lam, atol=1e-9)
    assert np.all(s["velocity"][-3:] == 0)
    feed = ci.summary.blocks.feed_achieved_mm_s[0]
    assert 55.0 < feed <= 64.0
    assert ci.report.max_limit_ratio <= 1.0


@pytest.mark.parametrize("nblocks, expect_mm, rel", [(1, 7.4, 0.01), (6, 0.21, 0.03),
                                                     (24, 0.013, 0.03)])
def test_joint_mode_bowing_reproduced(nblocks, expect_mm, rel):
    pts = np.linspace((0, -100, 2064), (-200, 100, 2064), nblocks + 1)
    blocks = polyline(pts, 64.0, blend="exact")
    rep = path_deviation(machine(), joint_linear_chunks(blocks), blocks)
    assert rep.max_mm == pytest.approx(expect_mm, rel=rel)
    assert rep.fk_unconverged == 0


def test_joint_mode_bowing_long_line():
    pts = np.linspace((-600, -500, 2100), (600, -500, 2100), 2)
    blocks = polyline(pts, 64.0, blend="exact")
    rep = path_deviation(machine(), joint_linear_chunks(blocks), blocks)
    assert rep.max_mm == pytest.approx(140.0, rel=0.01)


def test_joint_interpolator_bowing_and_cartesian_straight():
    """The real joint interpolator bows 7.4 mm on the 282.8 mm block; cartesian mode does not."""
    from tiarapost.interp import JointInterpolator

    blocks = polyline([(0, -100, 2064), (-200, 100, 2064)], 64.0, blend="exact")
    ji = JointInterpolator(lambda G, n: inverse(machine(), G, n).slides, limits())
    rep_j = path_deviation(machine(), ji.generate(blocks), blocks, stride=4)
    assert rep_j.max_mm == pytest.approx(7.4, rel=0.01)
    ci, s = run(blocks)
    rep_c = path_deviation(machine(), s["chunks"], blocks, stride=4)
    assert rep_c.max_mm <= machine().program.path_tolerance_mm
    assert ci.summary.duration_s > 0 and ji.summary.duration_s > 0


def test_long_line_straight_within_limits():
    blocks = polyline([(-600, -500, 2100), (600, -500, 2100)], 200.0)
    ci, s = run(blocks)
    check_limits(s, limits())
    rep = path_deviation(machine(), s["chunks"], blocks, stride=8)
    assert rep.max_mm <= 1e-6


def test_collinear_cam_segments_g64_do_not_crawl():
    x = np.arange(1001) * 0.5 - 250.0
    pts = np.c_[x, np.zeros_like(x), np.full_like(x, 2100.0)]
    ci, s = run(polyline(pts, 64.0, blend="blended"))
    v = tip_speed(s, limits().sample_period_s)
    mid = v[len(v) // 4: 3 * len(v) // 4]
    assert mid.min() >= 0.95 * 64.0
    assert v.max() <= 64.0 * (1 + 1e-9)
    check_limits(s, limits())


def test_collinear_cam_segments_g61_stop_at_each_block_end():
    x = np.arange(201) * 0.5 - 50.0
    pts = np.c_[x, np.zeros_like(x), np.full_like(x, 2100.0)]
    blocks = polyline(pts, 64.0, blend="exact")
    ci, s = run(blocks)
    check_limits(s, limits())
    G = s["G"]
    still = np.flatnonzero(np.all(s["velocity"] == 0.0, axis=1))
    for b in blocks:
        at_end = np.linalg.norm(G[still] - b.end.G, axis=1) < 1e-9
        assert at_end.any(), f"no stop at the end of block {b.index}"


def test_g61_tiny_blocks_close_to_joint_mode_time():
    """1000 × 0.5 mm in G61: short exact-stop spans use an unfiltered S-curve (41.0 s with the
    filtered profile); joint mode (26.9 s) is the jerk-limited optimum on the same slide moves,
    cartesian pays at most a few percent (margins and 3 samples of rest per stop)."""
    from tiarapost.interp import JointInterpolator

    x = np.arange(1001) * 0.5 - 250.0
    pts = np.c_[x, np.zeros_like(x), np.full_like(x, 2100.0)]
    blocks = polyline(pts, 64.0, blend="exact")
    ci, s = run(blocks)
    check_limits(s, limits())
    ji = JointInterpolator(lambda G, n: inverse(machine(), G, n).slides, limits())
    for _ in ji.generate(blocks):
        pass
    t_c, t_j = ci.summary.duration_s, ji.summary.duration_s
    assert t_c <= 1.05 * t_j, (t_c, t_j)
    assert ci.report.retries == 0
    # at rest exactly at every block end, and the tool tip on the line throughout
    G = s["G"]
    still = G[np.all(s["velocity"] == 0.0, axis=1)]
    for b in blocks[::50]:
        assert (np.linalg.norm(still - b.end.G, axis=1) < 1e-9).any(), b.index
    assert np.abs(G[:, 1:] - pts[0, 1:]).max() < 1e-9


def test_corner_g64_p_bounded_and_no_stop():
    """A 90° corner with a tolerance large enough to be worth blending (P2); with P0.05 or P0.5
    stopping is faster (1.598 vs 1.71 / 1.613 s) and it stops (test_cartesian_feed)."""
    P = 2.0
    corner = np.array([50.0, 0.0, 2100.0])
    blocks = polyline([(0, 0, 2100), corner, (50, 50, 2100)], 64.0, tol=P)
    ci, s = run(blocks)
    check_limits(s, limits())
    # FK of the emitted setpoints: closest approach to the corner, and speed there
    from tiarapost.kinematics import forward

    fk = forward(machine(), s["position"], s["G"], s["n"])
    d_corner = np.linalg.norm(fk.G - corner, axis=1)
    i = int(np.argmin(d_corner))
    assert d_corner[i] <= P
    v = tip_speed(s, limits().sample_period_s)
    mid = v[len(v) // 5: 4 * len(v) // 5]
    assert mid.min() > 1.0                                   # never stops
    rep = path_deviation(machine(), s["chunks"], blocks)
    assert rep.max_mm <= P


def test_corner_g61_stops_exactly():
    corner = (50.0, 0.0, 2100.0)
    blocks = polyline([(0, 0, 2100), corner, (50, 50, 2100)], 64.0, blend="exact")
    ci, s = run(blocks)
    rep = path_deviation(machine(), s["chunks"], blocks)
    assert rep.max_mm <= 1e-6
    at = np.linalg.norm(s["G"] - corner, axis=1) < 1e-12
    assert np.any(np.all(s["velocity"][at] == 0.0, axis=1))     # at rest at the corner


def test_arc_chain_and_tilt_within_tolerance_and_limits():
    th = np.linspace(0.0, np.pi, 200)
    pts = np.c_[80 * np.cos(th), 80 * np.sin(th), 2150 + 0.0 * th]
    tilt = np.radians(8.0) * np.sin(th)
    ns = np.c_[np.sin(tilt), np.zeros_like(tilt), np.cos(tilt)]
    blocks = polyline(pts, 150.0, kind="arc", normals=ns)
    ci, s = run(blocks)
    check_limits(s, limits())
    rep = path_deviation(machine(), s["chunks"], blocks, stride=2)
    assert rep.max_mm <= machine().program.path_tolerance_mm + FK_EPS_MM
    v = tip_speed(s, limits().sample_period_s)
    # near-tangent chords run through without stopping; the 1 µm blends of a 1.26 mm-chord
    # polyline have curvature spikes, so the feed gives way (docs/interpolation_cartesian.md)
    assert v[len(v) // 10: 9 * len(v) // 10].min() > 0.4 * 150.0
    assert np.median(v) > 0.5 * 150.0


def test_reorientation_dwell_rapid_sequence():
    m = machine()
    b = [Block(0, 1, 1, "rapid", Pose((0, 0, 2100)), Pose((100, 50, 2150)), 200.0, "blended"),
         Block(1, 2, 1, "dwell", Pose((100, 50, 2150)), Pose((100, 50, 2150)), 0.0, dwell_s=0.2),
         Block(2, 3, 1, "linear", Pose((100, 50, 2150)),
               Pose((100, 50, 2150), (np.sin(0.1), 0, np.cos(0.1))), 30.0, "blended"),
         Block(3, 4, 1, "linear", Pose((100, 50, 2150), (np.sin(0.1), 0, np.cos(0.1))),
               Pose((0, 0, 2100), (np.sin(0.1), 0, np.cos(0.1))), 100.0, "blended")]
    ci, s = run(b)
    check_limits(s, limits())
    T = limits().sample_period_s
    dwell_samples = np.sum(s["block"] == 1)
    assert dwell_samples * T >= 0.2 - 2 * T
    rep = path_deviation(m, s["chunks"], b, stride=2)
    assert rep.max_mm <= 1e-6
    assert set(np.unique(s["block"])) == {0, 1, 2, 3}


def test_streaming_chunks_bounded():
    x = np.linspace(-300, 300, 7)
    pts = np.c_[x, np.zeros_like(x), np.full_like(x, 2100.0)]
    ci = CartesianInterpolator(machine(), limits(), chunk_samples=1000, window_mm=50.0)
    sizes = [len(c) for c in ci.generate(polyline(np.r_[pts, pts[::-1][1:]], 20.0))]
    assert max(sizes) <= 1000 and sum(sizes) == ci.summary.samples


def test_path_deviation_array_form_matches_chunks():
    blocks = polyline([(0, -100, 2064), (-200, 100, 2064)], 64.0, blend="exact")
    chunks = list(joint_linear_chunks(blocks, 500))
    a = path_deviation(machine(), chunks, blocks)
    pos = np.concatenate([c.position for c in chunks])
    b = path_deviation(machine(), pos, blocks,
                       sample_block=np.concatenate([c.block for c in chunks]),
                       commanded_G=np.concatenate([c.G for c in chunks]),
                       commanded_n=np.concatenate([c.n for c in chunks]))
    assert a.max_mm == pytest.approx(b.max_mm) and b.at_block == 0
    d = b.to_dict(sample_period_s=0.0003)
    assert d["max_mm"] == pytest.approx(7.4, rel=0.01) and d["line"] == 1


def test_lookahead_window_does_not_change_the_motion():
    """Committing only what the stop-at-window-end assumption cannot reach makes the result
    independent of the look-ahead window (to round-off)."""
    th = np.linspace(0, 4 * np.pi, 300)
    pts = np.c_[100 * np.cos(th), 60 * np.sin(th), 2100 + 20 * th / np.pi]
    blocks = polyline(pts, 150.0, tol=0.01)
    ref = None
    for w in (400.0, 25.0):
        ci = CartesianInterpolator(machine(), limits(), window_mm=w)
        pos = concat(ci.generate(blocks))["position"]
        if ref is None:
            ref = pos
        else:
            assert pos.shape == ref.shape
            np.testing.assert_allclose(pos, ref, rtol=0, atol=1e-9)


def test_program_stop_and_bad_feed():
    from dataclasses import replace

    from tiarapost.errors import ProgramError

    blocks = polyline([(0, 0, 2100), (20, 0, 2100), (20, 20, 2100)], 64.0, tol=0.05)
    blocks[0] = replace(blocks[0], stop="M0")             # a program stop ends the blended run
    ci, s = run(blocks)
    at = np.linalg.norm(s["G"] - blocks[0].end.G, axis=1) < 1e-12
    assert np.any(np.all(s["velocity"][at] == 0.0, axis=1))
    with pytest.raises(ProgramError):
        run([replace(blocks[1], feed_mm_s=0.0)])
    with pytest.raises(ProgramError, match="continuous"):
        run([blocks[0], replace(blocks[1], start=Pose((25.0, 0.0, 2100.0)))])


def test_long_program_memory_bounded():
    """A long CAM program streams: the piece buffer stays a window, not the program."""
    import tracemalloc

    x = np.arange(2001) * 0.5 - 500.0
    pts = np.c_[100 * np.sin(x / 50.0), 100 * np.cos(x / 70.0), 2100 + 0.0 * x]
    blocks = polyline(pts, 300.0, tol=0.01)
    ci = CartesianInterpolator(machine(), limits())
    tracemalloc.start()
    n = 0
    for c in ci.generate(iter(blocks)):
        n += len(c)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert n == ci.summary.samples and peak < 60e6


def test_path_batches_and_pose_evaluation():
    """Pieces do not depend on the batch size (dwells, stops, blends across batch boundaries),
    and the pose evaluation (power basis, straight fast path) matches the Bernstein sum."""
    from math import comb

    rng = np.random.default_rng(3)
    pts = np.c_[np.cumsum(rng.uniform(-3, 3, 41)), np.cumsum(rng.uniform(-3, 3, 41)),
                np.full(41, 2100.0)]
    blocks = polyline(pts, 50.0, tol=0.01)
    out, k = [], 0
    for i, b in enumerate(blocks):        # dwells, exact stops and program stops sprinkled in
        out.append(Block(k, k + 1, 1, b.kind, b.start, b.end, b.feed_mm_s,
                         "exact" if i % 7 == 3 else "blended", b.tolerance_mm,
                         stop="M1" if i % 11 == 5 else None))
        k += 1
        if i % 5 == 2:
            out.append(Block(k, k + 1, 1, "dwell", b.end, b.end, 0.0, dwell_s=0.1 * i))
            k += 1
    ref = pieces_of_any_batch(out, (1, 2, 3, 7),
                              fields=PIECE_FIELDS + ("block2", "line", "rest_s", "dwell_block"))
    assert ref.is_blend.any() and ref.stop_after.sum() > 3 and ref.rest_s.sum() > 0
    sig = np.linspace(ref.sigma0[0], ref.end, 5001)
    for s in (sig, sig[ref.is_blend[np.searchsorted(ref.sigma0, sig, "right") - 1]]):
        G, n, idx = ref.pose(s)
        u = np.clip((s - ref.sigma0[idx]) / ref.length[idx], 0, 1)
        w = np.stack([comb(5, j) * u**j * (1 - u) ** (5 - j) for j in range(6)], axis=1)
        X = np.einsum("nk,nkd->nd", w, ref.ctrl[idx])
        np.testing.assert_allclose(G, X[:, :3], rtol=0, atol=1e-9)
        np.testing.assert_allclose(n, X[:, 3:] / np.linalg.norm(X[:, 3:], axis=1)[:, None],
                                   rtol=0, atol=1e-12)


def _zigzag_blocks():
    """A short 3-axis zig-zag of 2 mm G64 chords (≈ 1.5 s), as the scale raster."""
    x = np.r_[np.arange(0.0, 40.0, 2.0), np.arange(40.0, 0.0, -2.0)]
    pts = np.c_[x - 20.0, np.r_[np.zeros(20), np.full(20, 5.0)], np.full(40, 2100.0)]
    return polyline(pts, 50.0)


#: jerk difference (mm/s³) allowed between the same motion early and late in a program
JERK_NOISE_MAX = 0.05


def test_derivatives_do_not_pick_up_noise_far_into_a_program(monkeypatch):
    """The same motion 3 h into a program has the same jerk to round-off: sample times are
    taken relative to the window's first sample, not as absolute program time (whose
    round-off, ≈ 1e-12 s there, gave every sample jerk noise of ≈ ±1 mm/s³; the stream stores
    jerk on a 1 mm/s³ grid). (σ is likewise taken relative to a multiple of 1024 mm.)"""
    from tiarapost.interp import _emit

    blocks = _zigzag_blocks()
    ref = concat(CartesianInterpolator(machine()).generate(blocks))
    K = 36_000_000                                      # samples: 3 h at 0.3 ms
    start = _emit.WindowState.start

    def late_start(self, *a):
        start(self, *a)
        self.k_next = self.k_next_emit = self.t_k = K
        self.t += K * limits().sample_period_s

    monkeypatch.setattr(_emit.WindowState, "start", late_start)
    late = concat(CartesianInterpolator(machine()).generate(blocks))
    assert len(late["position"]) == len(ref["position"]) and late["k"][0] == K
    np.testing.assert_allclose(late["position"], ref["position"], rtol=0, atol=1e-10)
    assert np.max(np.abs(late["jerk"] - ref["jerk"])) < JERK_NOISE_MAX


def _samples_capped(blocks, cap):
    """Samples of the cartesian interpolation of ``blocks``, counting no further than ``cap``."""
    total = 0
    for ch in CartesianInterpolator(machine(), limits()).generate(blocks):
        total += len(ch.position)
        if total > cap:
            break
    return total


def test_an_arc_at_the_default_tolerance_runs_at_its_feed():
    """G64 alone (the 1 µm path tolerance) on an R10 arc: its 0.28 mm chords, each taken whole by
    the corner blends at its two ends, left straight parts of 1e-8 mm between them whose
    round-off derivatives capped the feed near zero (> 6000 s for 16 mm; with P0.0015, where the
    chain is smooth, 1.8 s). The straight part now goes into the blend or the chain's
    transition after it, and the arc runs as with P0.0015, within its tolerance."""
    from tiarapost.gcode import GcodeSettings, parse_program

    settings = GcodeSettings.from_machine(machine().config)

    def blocks(p):
        return list(parse_program(f"G21 G90\nG0 X10 Y0 Z2100\n{p}\nG3 X0 Y10 R10 F1500\nM2\n",
                                  settings).blocks)

    ref = _samples_capped(blocks("G64 P0.0015"), 100_000)
    default = blocks("G64")
    assert _samples_capped(default, 2 * ref) <= 1.05 * ref
    _, s = run(default)
    rep = path_deviation(machine(), s["chunks"], default)
    assert rep.max_mm <= machine().program.path_tolerance_mm + FK_EPS_MM
    check_limits(s, limits())


def _zigzag(delta, n=40):
    """0.28 mm chords turning 1.6° at 25 mm/s under the path tolerance, their lengths
    alternating by 2 ``delta`` (straight parts of 2 ``delta`` between the corner blends)."""
    pts, x, y, a = [(0.0, 0.0, 2100.0)], 0.0, 0.0, 0.0
    for k in range(n):
        step = 0.28 + (2 * delta if k % 2 else 0.0)
        x, y, a = x + step * np.cos(a), y + step * np.sin(a), a + np.radians(1.6)
        pts.append((x, y, 2100.0))
    return polyline(pts, 25.0, blend="blended")


def test_a_blend_that_took_a_straight_part_keeps_unit_speed_at_both_ends():
    """The blend whose incoming side grew by a straight part (d_a = d + ε) has its control
    points spaced ℓ/5 at each end (ℓ = d_a + d): dG/dσ is the line's unit tangent at both ends,
    with zero curvature. Spaced as the symmetric blend's (−d_a, −0.6 d_a, …) the speed jumped by
    ε/2d at each end, and a 4.8 µm straight part gave a 0.05 mm/s step: an acceleration change
    of 133.5 mm/s² in one period, which verify refused."""
    from tiarapost.interp.path import _blend_offsets

    d_a, d_b = np.array([0.1948, 0.14]), np.array([0.1870, 0.14])
    w = _blend_offsets(d_a, d_b)
    ell = d_a + d_b
    np.testing.assert_allclose(5 * (w[:, 1] - w[:, 0]) / ell, 1.0, rtol=1e-12)
    np.testing.assert_allclose(5 * (w[:, 5] - w[:, 4]) / ell, 1.0, rtol=1e-12)
    np.testing.assert_allclose(w[:, 2] - 2 * w[:, 1] + w[:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(w[:, 5] - 2 * w[:, 4] + w[:, 3], 0.0, atol=1e-15)
    np.testing.assert_allclose(w[1], [-0.14, -0.084, -0.028, 0.028, 0.084, 0.14], rtol=1e-12)


def test_tiny_straight_parts_between_blends_do_not_slow_the_path():
    """A polyline of 0.28 mm chords turning 1.6° whose lengths alternate by 2δ (straight parts of
    2δ between the corner blends, δ from 0 to 5 nm): the same time as δ = 10 nm."""
    ref = _samples_capped(_zigzag(1e-5), 100_000)
    for delta in (0.0, 1e-8, 1e-7, 1e-6, 1e-5 / 2):
        assert _samples_capped(_zigzag(delta), 2 * ref) <= 1.02 * ref, delta
