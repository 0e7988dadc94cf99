"""Cartesian mode on hypothesis-generated CAM-like chains: short blocks sampling a smooth
curve (random chord lengths, a sharp corner or two, slowly tilting tool axis) — the smoothed
path stays within P of the programmed blocks under FK of every sample, every slide within its
J, a, v, and the program ends at its last pose."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from cartesian_helpers import check_limits, concat, fk_deviation, limits, machine, polyline
from tiarapost.interp.cartesian import CartesianInterpolator

#: FK round-off allowance on top of the tolerance, mm
FK_EPS_MM = 1e-7


@st.composite
def chain(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(8, 120))
    step = draw(st.sampled_from([0.2, 0.5, 1.0, 3.0]))
    h = step * rng.uniform(0.5, 1.5, n)
    s = np.r_[0.0, np.cumsum(h)]
    amp = draw(st.floats(0.0, 10.0))
    period = draw(st.floats(10.0, 200.0))
    heading = rng.uniform(0, 2 * np.pi)
    x = s * np.cos(heading) - 50.0
    y = s * np.sin(heading) + amp * np.sin(2 * np.pi * s / period)
    z = 2064.0 + amp * np.cos(2 * np.pi * s / period) * draw(st.sampled_from([0.0, 1.0]))
    pts = np.c_[x, y, z]
    if draw(st.booleans()):                               # a sharp corner somewhere
        k = int(rng.integers(1, n))
        pts[k:, 1] += (pts[k:, 0] - pts[k, 0]) * 0.8
    tilt = np.radians(draw(st.floats(0.0, 0.1))) * np.arange(n + 1)
    tilt = np.clip(tilt, 0.0, np.radians(10.0))
    normals = np.c_[np.sin(tilt), np.zeros_like(tilt), np.cos(tilt)]
    feed = draw(st.sampled_from([20.0, 50.0, 150.0, 300.0]))
    tol = draw(st.sampled_from([0.001, 0.01, 0.05]))
    return polyline(pts, feed, tol=tol, normals=normals), tol


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chain())
def test_smoothed_chains_within_tolerance_and_limits(case):
    blocks, tol = case
    ci = CartesianInterpolator(machine(), limits())
    s = concat(ci.generate(blocks))
    check_limits(s, limits())
    dev = fk_deviation(s, blocks)
    assert dev.max() <= tol + FK_EPS_MM, (dev.max(), int(np.argmax(dev)))
    np.testing.assert_allclose(s["G"][-1], blocks[-1].end.G, atol=1e-9)
    assert np.all(s["velocity"][0] == 0.0) and np.all(s["velocity"][-1] == 0.0)
