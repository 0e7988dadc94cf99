"""Cartesian mode on hypothesis-generated programs: lines, arcs, tilts ≤ 10°, G61/G64 mixes.

Every program must stay within the path tolerance of the programmed polyline (or the G64 P of a
blended corner) under forward kinematics of the emitted setpoints, with every slide within its
jerk, acceleration and velocity peaks.
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from cartesian_helpers import FK_EPS_MM, check_limits, concat, limits, machine, polyline
from tiarapost.interp.cartesian import CartesianInterpolator
from tiarapost.interp.deviation import path_deviation

MAX_TILT_RAD = np.radians(10.0)

coord = st.tuples(st.floats(-300, 300), st.floats(-300, 300), st.floats(2000, 2300))


@st.composite
def segment(draw):
    """A line or an arc (chain of chords) with tilt, as a list of (point, normal) after a start."""
    kind = draw(st.sampled_from(["line", "arc"]))
    end = np.array(draw(coord))
    a = draw(st.floats(-MAX_TILT_RAD, MAX_TILT_RAD))
    b = draw(st.floats(-MAX_TILT_RAD, MAX_TILT_RAD))
    if abs(a) + abs(b) > MAX_TILT_RAD:
        a, b = a / 2, b / 2
    n = np.array([np.sin(b) * np.cos(a), -np.sin(a), np.cos(a) * np.cos(b)])
    radius = draw(st.floats(5.0, 60.0))
    chords = draw(st.integers(3, 24))
    return kind, end, n, radius, chords


@st.composite
def program(draw):
    start = np.array(draw(coord))
    pts, ns, kinds = [start], [np.array([0.0, 0.0, 1.0])], []
    for kind, end, n, r, k in draw(st.lists(segment(), min_size=1, max_size=4)):
        p0 = pts[-1]
        if kind == "arc":
            c = p0 + np.array([r, 0.0, 0.0])
            if not (-300 <= c[0] + r <= 300):
                c = p0 - np.array([r, 0.0, 0.0])
            phi0 = np.arctan2(p0[1] - c[1], p0[0] - c[0])
            phi = phi0 + np.linspace(0, np.pi / 2, k + 1)[1:]
            arc = np.c_[c[0] + r * np.cos(phi), c[1] + r * np.sin(phi), np.full(k, p0[2])]
            arc = np.clip(arc, [-300, -300, 2000], [300, 300, 2300])
            for j, q in enumerate(arc):
                pts.append(q)
                ns.append(ns[-1] + (n - ns[-1]) * (j + 1) / k)
                kinds.append("arc")
        else:
            pts.append(end)
            ns.append(n)
            kinds.append("linear")
    feed = draw(st.sampled_from([20.0, 64.0, 150.0, 200.0]))
    blend = draw(st.sampled_from(["blended", "exact"]))
    tol = draw(st.sampled_from([0.0, 0.01, 0.05]))
    ns = [v / np.linalg.norm(v) for v in ns]
    blocks = polyline(pts, feed, blend=blend, tol=tol, normals=ns)
    return [b.__class__(**{**b.__dict__, "kind": k}) for b, k in zip(blocks, kinds)]


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(program())
def test_random_programs_path_exact_within_limits(blocks):
    assume(sum(b.length_mm for b in blocks) > 1.0)
    tol = machine().program.path_tolerance_mm
    ci = CartesianInterpolator(machine(), limits())
    s = concat(ci.generate(blocks))
    check_limits(s, limits())
    rep = path_deviation(machine(), s["chunks"], blocks, stride=3)
    allowed = max([tol] + [b.tolerance_mm for b in blocks if b.blend == "blended"])
    assert rep.fk_unconverged == 0
    assert rep.max_mm <= allowed + FK_EPS_MM, (rep.max_mm, rep.at_block)
    # every motion block is reached and the program ends at rest at the last pose
    np.testing.assert_allclose(s["G"][-1], blocks[-1].end.G, atol=1e-9)
    assert ci.summary.end_error_mm < 1e-9
