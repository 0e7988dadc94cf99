"""Cartesian mode, issue 12: rest start, full a_peak/J_peak on straight moves, corner stops,
smoothing of short-block chains, per-block feed limiter."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from cartesian_helpers import (check_limits, concat, fk_deviation, limits, machine,
                               pieces_of_any_batch, polyline)
from tiarapost.interp import JointInterpolator
from tiarapost.interp.cartesian import CartesianInterpolator
from tiarapost.kinematics import inverse


def run(blocks, **kw):
    ci = CartesianInterpolator(machine(), limits(), **kw)
    s = concat(ci.generate(blocks))
    return ci, s


def joint_duration(blocks) -> float:
    ji = JointInterpolator(lambda G, n: inverse(machine(), G, n).slides, limits())
    for _ in ji.generate(blocks):
        pass
    return ji.summary.duration_s


def test_stream_starts_and_ends_at_rest():
    ci, s = run(polyline([(0, 0, 2064), (100, 0, 2064)], 50.0, blend="exact"))
    for f in ("velocity", "acceleration", "jerk"):
        assert np.all(s[f][0] == 0.0), f
        assert np.all(s[f][-1] == 0.0), f
    q0 = inverse(machine(), (0, 0, 2064), (0, 0, 1)).slides[0]
    np.testing.assert_allclose(s["position"][0], q0, atol=1e-12)


def test_single_straight_move_follows_the_thesis_law():
    """A single G1 moves with the full a_peak and J_peak: within 1 % of joint mode's
    rest-to-rest law (t_m + t_a, eq 5.16) on the same slides (was 1.5–4 % slower; the rest
    is the 1 % margins, the max of Q1 over the move and 6 samples of rest)."""
    for feed, length in ((50.0, 200.0), (235.0, 100.0), (100.0, 400.0)):
        blocks = polyline([(-length / 2, 0, 2064), (length / 2, 0, 2064)], feed, blend="exact")
        ci, s = run(blocks)
        check_limits(s, limits())
        t_c, t_j = ci.summary.duration_s, joint_duration(blocks)
        assert t_c <= 1.01 * t_j, (feed, t_c, t_j)
        assert ci.report.retries == 0


def wave(n_mm=200, amp=5.0, period=100.0, step=1.0, z0=2064.0, x0=-100.0):
    x = x0 + np.arange(0, n_mm + step / 2, step)
    return np.c_[x, np.zeros_like(x), z0 + amp * np.sin(2 * np.pi * (x - x0) / period)]


def test_sharp_corner_stops_when_faster(monkeypatch):
    """A 90° corner at P0.05 and 64 mm/s: stopping (S-curves with the full a_peak, J_peak) is
    faster than the 0.1 mm blend crossed at 11 mm/s, so the path goes through the corner."""
    import tiarapost.interp.path as path

    corner = np.array([50.0, 0.0, 2100.0])
    blocks = polyline([(0, 0, 2100), corner, (50, 50, 2100)], 64.0, tol=0.05)
    ci, s = run(blocks)
    check_limits(s, limits())
    at_rest = np.all(s["velocity"] == 0.0, axis=1)
    assert (np.linalg.norm(s["G"][at_rest] - corner, axis=1) < 1e-9).any()
    monkeypatch.setattr(path, "corner_stops", lambda theta, *a: np.zeros(len(theta), bool))
    ci_b, s_b = run(blocks)
    assert not (np.linalg.norm(s_b["G"][np.all(s_b["velocity"] == 0.0, axis=1)] - corner,
                               axis=1) < 1e-3).any()
    assert ci.summary.duration_s < 0.97 * ci_b.summary.duration_s


def test_wave_row_smoothed_at_full_feed():
    """The issue's wave row (1 mm chords, 5 mm Z wave, period 100 mm, F3000, G64 P0.01), 200 mm:
    the chords become one curvature-continuous curve; ≥ 95 % of F over ≥ 80 % of the time,
    ≤ 1.10 × joint mode (was 1.29 × on the 500 mm row), FK of every sample within P."""
    from tiarapost.interp.path import build_pieces
    from tiarapost.interp.pieces import PieceArrays

    P, F = 0.01, 50.0
    blocks = polyline(wave(), F, tol=P)
    pa = PieceArrays.concat(list(build_pieces(blocks, 0.001, limits=limits())))
    assert pa.is_blend.sum() >= 0.95 * len(blocks)          # smooth pieces, not corner blends
    ci, s = run(blocks)
    check_limits(s, limits())
    assert ci.report.retries == 0
    dev = fk_deviation(s, blocks)
    assert dev.max() <= P, dev.max()
    speed = np.linalg.norm(np.diff(s["G"], axis=0), axis=1) / limits().sample_period_s
    assert np.mean(speed >= 0.95 * F) >= 0.8
    assert ci.summary.duration_s <= 1.10 * joint_duration(blocks)


def test_tilting_chain_smoothed_within_tolerance():
    """A slowly tilting 5-axis chain (B changes 0.1° a block) on an arc of 1 mm chords: smooth
    pieces with the tool axis, slide limits on every sample, FK within P."""
    P = 0.01
    th = np.linspace(0.0, 1.2, 121)
    pts = np.c_[-60 + 80 * np.sin(th), 80 * (1 - np.cos(th)), np.full_like(th, 2080.0)]
    b = np.radians(0.1) * np.arange(len(th))
    normals = np.c_[np.sin(b), np.zeros_like(b), np.cos(b)]
    blocks = polyline(pts, 40.0, tol=P, normals=normals)
    ci, s = run(blocks)
    check_limits(s, limits())
    assert fk_deviation(s, blocks).max() <= P
    n_end = s["n"][-1]
    np.testing.assert_allclose(n_end, normals[-1], atol=1e-9)
    speed = np.linalg.norm(np.diff(s["G"], axis=0), axis=1) / limits().sample_period_s
    assert np.mean(speed >= 0.95 * 40.0) >= 0.8


def test_smooth_pieces_do_not_depend_on_batches():
    """Smooth chains, corner stops, corner blends and exact stops across batch boundaries: the
    pieces are the same for any batch size; every smooth piece is C2 with its neighbours."""
    rng = np.random.default_rng(5)
    pts = wave(60)
    pts = np.r_[pts, pts[-1] + np.c_[np.zeros(8), np.cumsum(rng.uniform(1, 3, 8)), np.zeros(8)]]
    blocks = polyline(pts, 50.0, tol=0.01)
    blocks[30] = replace(blocks[30], blend="exact")
    ref = pieces_of_any_batch(blocks, (1, 2, 5), limits=limits())
    # G2 joins: value, first and second σ-derivative continuous between consecutive pieces
    c, L = ref.ctrl, ref.length[:, None]
    joined = ~ref.stop_after[:-1]
    d1_end, d1_start = 5 * (c[:-1, 5] - c[:-1, 4]) / L[:-1], 5 * (c[1:, 1] - c[1:, 0]) / L[1:]
    d2_end = 20 * (c[:-1, 5] - 2 * c[:-1, 4] + c[:-1, 3]) / L[:-1] ** 2
    d2_start = 20 * (c[1:, 2] - 2 * c[1:, 1] + c[1:, 0]) / L[1:] ** 2
    np.testing.assert_allclose(c[:-1, 5][joined], c[1:, 0][joined], atol=1e-9)
    np.testing.assert_allclose(d1_end[joined], d1_start[joined], atol=1e-7)
    np.testing.assert_allclose(d2_end[joined], d2_start[joined], atol=1e-5)


def test_per_block_limiter_recorded():
    """BlockTimings.limiter says what limited each block: the feed, a slide's speed limit,
    block length between stops, curvature, the tolerance of a slow corner blend."""
    from tiarapost.interp.base import LIMITERS

    def limiters(blocks):
        ci, _ = run(blocks)
        return [LIMITERS[c] if c >= 0 else None for c in ci.summary.blocks.limiter]

    assert limiters(polyline([(0, 0, 2064), (100, 0, 2064)], 50.0, blend="exact")) == ["feed"]
    assert limiters(polyline([(0, 0, 2064), (300, 0, 2064)], 5000.0, blend="exact")) \
        == ["velocity"]
    assert limiters(polyline([(0, 0, 2064), (0.2, 0, 2064)], 200.0, blend="exact")) \
        == ["block length"]
    # a tight helix of 0.5 mm chords (R10, 3 turns) at a high feed: curvature (alternating
    # with the jerk filter's erosion of it, and acceleration ramps at both ends)
    th = np.arange(0.0, 6 * np.pi, 0.05)
    helix = np.c_[10 * np.cos(th), 10 * np.sin(th), 2064.0 + th / np.pi]
    got = limiters(polyline(helix, 500.0, tol=0.01))
    assert got.count("curvature") >= 0.25 * len(got) and "feed" not in got, got
    # a zigzag of 1 mm blocks turning 0.4 rad, P0.05, at 150 mm/s: the corner blends (sized
    # by the tolerance) limit
    x = np.arange(30) * np.cos(0.2)
    zig = np.c_[x, (np.arange(30) % 2) * np.sin(0.2), np.full(30, 2064.0)]
    got = limiters(polyline(zig, 150.0, tol=0.05))
    assert got.count("tolerance") >= 0.5 * len(got), got


def test_collinear_blocks_between_stops_are_one_s_curve():
    """Collinear blocks joined without a blend form one S-curve span (full a_peak, J_peak):
    ten 10 mm blocks take the time of one 100 mm block, whatever the look-ahead window (the
    span is committed only once complete)."""
    one = polyline([(-50, 0, 2064), (50, 0, 2064)], 200.0, blend="exact")
    x = np.linspace(-50, 50, 11)
    ten = polyline(np.c_[x, np.zeros(11), np.full(11, 2064.0)], 200.0)
    ci1, _ = run(one)
    ci10, s10 = run(ten)
    check_limits(s10, limits())
    assert abs(ci10.summary.duration_s - ci1.summary.duration_s) < 1e-3
    ci_w, s_w = run(ten, window_mm=25.0)
    np.testing.assert_allclose(s_w["position"], s10["position"], rtol=0, atol=1e-9)


def test_random_sharp_moves_at_the_stop_and_go_optimum():
    """Random 0.2–2 mm moves in random 3-D directions, G64 P0.01 (issue 12's random program,
    shortened): within P on every sample and within the peaks, and within 6 % of joint mode's
    G61 time — the jerk-limited rest-to-rest optimum on the same moves, the fastest a motion
    that stops at the sharp corners can be. (Joint mode's G64 is faster only by cutting the
    corners by up to 25 × P: benchmarks/cam/random_moves.py, docs/interpolation_cartesian.md.)"""
    rng = np.random.default_rng(11)
    d = rng.normal(size=(80, 3))
    steps = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.2, 2.0, (80, 1))
    pts = np.array([0.0, 0.0, 2064.0]) + np.r_[np.zeros((1, 3)), np.cumsum(steps, axis=0)]
    blocks = polyline(pts, 50.0, tol=0.01)
    ci, s = run(blocks)
    check_limits(s, limits())
    assert fk_deviation(s, blocks).max() <= 0.01
    g61 = joint_duration([replace(b, blend="exact") for b in blocks])
    assert ci.summary.duration_s <= 1.06 * g61


def test_uneven_cam_chords_are_one_smooth_curve():
    """CAM chords of very different lengths along one smooth curve (0.1–1.2 mm, up to 12× apart,
    as in LinuxCNC's 3D_Chips) are smoothed, not cut into corner blends, and stay within P."""
    from tiarapost.interp.path import build_pieces
    from tiarapost.interp.pieces import PieceArrays

    rng = np.random.default_rng(4)
    x = -60.0 + np.cumsum(np.r_[0.0, rng.choice([0.1, 0.4, 1.2], 120)])
    pts = np.c_[x, np.zeros_like(x), 2064.0 + 5.0 * np.sin(2 * np.pi * x / 80.0)]
    blocks = polyline(pts, 40.0, tol=0.05)
    pa = PieceArrays.concat(list(build_pieces(blocks, 0.001, limits=limits())))
    assert not np.any(pa.is_blend & (pa.block != pa.block2))       # no corner blend
    ci, s = run(blocks)
    check_limits(s, limits())
    assert fk_deviation(s, blocks).max() <= 0.05
