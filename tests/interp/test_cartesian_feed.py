"""Cartesian mode, issue 12: rest start, full a_peak/J_peak on straight moves, corner stops,
smoothing of short-block chains, per-block feed limiter."""
from __future__ import annotations

import numpy as np

from cartesian_helpers import check_limits, concat, limits, machine, polyline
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
