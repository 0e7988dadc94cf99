"""Splines G5, G5.1, G5.2/G5.3 (tiarapost.gcode.splines)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tiarapost.gcode.codes import LineError
from tiarapost.gcode.splines import (SplineContext, SplineState, evaluate, g5, g5_1, g5_2,
                                     g5_3, knot_vector, linearise)

from .rs274_canon import canon, needs_rs274

TOL = 0.001


def _bezier(ctrl, t):
    n = len(ctrl) - 1
    t = np.asarray(t)[:, None]
    return sum(math.comb(n, k) * t ** k * (1 - t) ** (n - k) * ctrl[k] for k in range(n + 1))


def _max_dev(curve, poly):
    """Largest distance of the points ``curve`` from the polyline ``poly``."""
    a, b = poly[:-1], poly[1:]
    d = b - a
    L2 = np.maximum((d ** 2).sum(axis=1), 1e-300)
    rel = curve[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(axis=2) / L2, 0, 1)
    dist = np.sqrt(((rel - t[..., None] * d[None]) ** 2).sum(axis=2))
    return dist.min(axis=1).max()


def test_knot_vector_is_linuxcncs():
    assert knot_vector(4, 4).tolist() == [0, 0, 0, 0, 1, 1, 1, 1]
    assert knot_vector(5, 3).tolist() == [0, 0, 0, 1, 2, 3, 3, 3]


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=3, max_size=4))
@settings(max_examples=40, deadline=None)
def test_bezier_cases_match_bernstein_and_stay_within_tolerance(pts):
    ctrl = np.array(pts)
    order = len(ctrl)
    t = np.linspace(0, 1, 257)
    ref = _bezier(ctrl, t)
    assert np.allclose(evaluate(ctrl, np.ones(order), order, t), ref, atol=1e-9)
    chords = linearise(ctrl, np.ones(order), order, TOL)
    assert np.allclose(chords[-1], ctrl[-1])
    poly = np.vstack([ctrl[:1], chords])
    assert _max_dev(_bezier(ctrl, np.linspace(0, 1, 4001)), poly) <= TOL * 1.05


def test_rational_quarter_circle():
    """Weights (1, √2/2, 1): a quarter circle of radius 10; the chords lie on it."""
    ctrl = np.array([[10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    w = np.array([1.0, math.sqrt(0.5), 1.0])
    u = np.linspace(0, 1, 101)
    r = np.hypot(*evaluate(ctrl, w, 3, u).T)
    assert np.allclose(r, 10.0, atol=1e-12)
    chords = linearise(ctrl, w, 3, TOL)
    assert np.allclose(np.hypot(*chords.T), 10.0, atol=1e-12)
    # the chord count is what the chordal tolerance asks for: phi = 2 acos(1 - tol/r)
    n_min = math.ceil((math.pi / 2) / (2 * math.acos(1 - TOL / 10)))
    assert n_min <= len(chords) <= 4 * n_min


def test_g5_control_points_and_continuation():
    ctx = SplineContext((0.0, 0.0, 5.0))
    pts, state = g5({"I": 0, "J": 3, "P": 0, "Q": -3, "X": 1, "Y": 1}, ctx, SplineState())
    assert state.ij == (-0.0, 3.0)
    assert pts[-1].tolist() == [1.0, 1.0, 5.0] and np.all(pts[:, 2] == 5.0)
    ref = _bezier(np.array([[0, 0], [0, 3], [1, -2], [1, 1.0]]), np.linspace(0, 1, 2001))
    assert _max_dev(ref, np.vstack([[0, 0], pts[:, :2]])) <= TOL * 1.05
    # the next G5 without I J starts tangent: P1 = start + (-P, -Q) of the previous
    ctx2 = SplineContext(tuple(pts[-1]))
    pts2, _ = g5({"P": 0, "Q": -3, "X": 2, "Y": 2}, ctx2, state)
    ref2 = _bezier(np.array([[1, 1], [1, 4], [2, -1], [2, 2.0]]), np.linspace(0, 1, 2001))
    assert _max_dev(ref2, np.vstack([[1, 1], pts2[:, :2]])) <= TOL * 1.05


def test_units_offsets_incremental():
    ctx = SplineContext((100.0, 200.0, 0.0), absolute=False, unit=25.4)
    pts, _ = g5_1({"I": 1, "J": 0, "X": 1, "Y": 1}, ctx, SplineState())
    assert pts[-1].tolist() == [125.4, 225.4, 0.0]
    ctx = SplineContext((0.0, 0.0, 0.0), offset=(10.0, 20.0, 30.0))
    pts, _ = g5_1({"I": 1, "J": 0, "X": 1, "Y": 1}, ctx, SplineState())
    assert pts[-1].tolist() == [11.0, 21.0, 0.0]


def test_nurbs_block():
    ctx = SplineContext((0.0, 0.0, 1.0))
    s = g5_2({"P": 3}, ctx, SplineState())                   # weight of the start point
    s = g5_2({"X": 1, "Y": 0, "P": 1, "L": 4}, ctx, s)
    s = g5_2({"X": 1, "Y": 1, "P": 1}, ctx, s)
    s = g5_2({"X": 2, "Y": 1, "P": 2}, ctx, s)
    assert s.order == 4 and s.points[0] == (0.0, 0.0, 3.0)
    pts, s = g5_3(ctx, s)
    assert s.points == () and pts[-1].tolist() == [2.0, 1.0, 1.0]
    ctrl = np.array([[0, 0], [1, 0], [1, 1], [2, 1.0]])
    w = np.array([3.0, 1, 1, 2])
    dense = evaluate(ctrl, w, 4, np.linspace(0, 1, 4001))
    # a rational cubic Bézier, by the weighted Bernstein formula
    t = np.linspace(0, 1, 4001)[:, None]
    B = np.hstack([math.comb(3, k) * t ** k * (1 - t) ** (3 - k) for k in range(4)]) * w
    assert np.allclose(dense, (B @ ctrl) / B.sum(axis=1)[:, None], atol=1e-12)
    assert _max_dev(dense, np.vstack([[0, 0], pts[:, :2]])) <= TOL * 1.05


ERRORS = [
    ("G5 I1 J0 P0 Q-3 X1 Y1 Z3", "may not have motion in Z"),
    ("G5 I1 J0 P0 Q-3 X1 Y1 A3", "may not have motion in Z, A"),
    ("G18 G5 I1 J0 P0 Q-3 X1 Z3", "XY plane"),
    ("G5.1 I1 X1 Y1", "both I and J with G5.1"),
    ("G5 I1 J0 X1 Y1", "both P and Q with G5"),
    ("G5 I1 P0 Q-3 X1 Y1", "both I and J, or neither"),
    ("G5.2 X0 Y1 P1 L4\nX2 Y2 P1\nG5.3", "at least equal to the order L = 4"),
    ("G5.2 X0 Y1 P1\nX2 Y2\nG5.3", "positive weight P"),
    ("G5.3", "without G5.2 first"),
    ("G5.2 X1 P1\nG5.3", "both X and Y"),
]


def _drive(text):
    """Run spline lines with the module (G17/G18 and the spline codes only)."""
    ctx, state, mode = SplineContext((0.0, 0.0, 0.0)), SplineState(), None
    for line in text.splitlines():
        words = {}
        for tok in line.split():
            if tok[0] == "G":
                g = tok
                if g == "G18":
                    ctx = SplineContext(ctx.pos, "G18")
                else:
                    mode = g
                continue
            words[tok[0]] = float(tok[1:])
        if mode == "G5":
            pts, state = g5(words, ctx, state)
        elif mode == "G5.1":
            pts, state = g5_1(words, ctx, state)
        elif mode == "G5.2":
            state = g5_2(words, ctx, state)
        elif mode == "G5.3":
            pts, state = g5_3(ctx, state)


@pytest.mark.parametrize("text,message", ERRORS)
def test_errors(text, message):
    with pytest.raises(LineError) as exc:
        _drive(text)
    assert message.lower() in exc.value.message.lower()


@needs_rs274
@pytest.mark.parametrize("text,message", ERRORS)
def test_rs274_rejects_the_same(text, message, tmp_path):
    _, _, error = canon(f"G21 F100\nG0 X0 Y0 Z0\n{text}\nM2\n", tmp_path)
    assert error is not None


@needs_rs274
def test_end_points_match_rs274(tmp_path):
    """rs274 prints NURBS_FEED without its points: the following move's start (the G1 that
    follows each spline goes back to where the spline ended, +1 in X) is compared."""
    prog = ["G21 F100", "G0 X0 Y0 Z0", "G5 I0 J3 P0 Q-3 X1 Y1", "G5 P0 Q-3 X2 Y2",
            "G5.1 X3 Y1 I1 J0", "G91 G5.1 X1 Y1 I1 J0", "G90 G5.2 X4 Y3 P1 L3", "X6 Y3 P2",
            "X6 Y0 P1", "G5.3"]
    ref, _, error = canon("\n".join(prog) + "\nG1 X10\nM2\n", tmp_path)
    assert error is None
    assert [k for k, _ in ref] == ["rapid", "nurbs", "nurbs", "nurbs", "nurbs", "nurbs", "feed"]
    assert ref[-1][1] == (10.0, 0.0, 0.0)      # the last spline ended at Y0
    ctx, s = SplineContext((0.0, 0.0, 0.0)), SplineState()
    p, s = g5({"I": 0, "J": 3, "P": 0, "Q": -3, "X": 1, "Y": 1}, ctx, s)
    p, s = g5({"P": 0, "Q": -3, "X": 2, "Y": 2}, SplineContext(tuple(p[-1])), s)
    p, s = g5_1({"X": 3, "Y": 1, "I": 1, "J": 0}, SplineContext(tuple(p[-1])), s)
    p, s = g5_1({"X": 1, "Y": 1, "I": 1, "J": 0}, SplineContext(tuple(p[-1]), absolute=False), s)
    assert p[-1].tolist() == [4.0, 2.0, 0.0]
    c = SplineContext(tuple(p[-1]))
    s = g5_2({"X": 4, "Y": 3, "P": 1, "L": 3}, c, s)
    s = g5_2({"X": 6, "Y": 3, "P": 2}, c, s)
    s = g5_2({"X": 6, "Y": 0, "P": 1}, c, s)
    p, s = g5_3(c, s)
    assert p[-1].tolist() == [6.0, 0.0, 0.0]


# -- through the interpreter (parse_program) ---------------------------------------------------

def _blocks(text):
    from tiarapost.gcode import GcodeSettings, parse_program

    s = GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={})
    return parse_program(text, s).blocks


def test_interpreter_spline_blocks():
    blocks = _blocks("G21 F600\nG0 X0 Y0 Z5\nG5 I0 J3 P0 Q-3 X1 Y1\nG5 P0 Q-3 X2 Y2\n"
                     "G5.1 X3 Y1 I1 J0\nG5.2 X4 Y3 P1 L3\nX6 Y3 P2\nX6 Y0 P1\nG5.3\nG1 X10\nM2\n")
    by_line = {}
    for b in blocks:
        by_line.setdefault(b.line, []).append(b)
    for ln, end in ((3, (1, 1)), (4, (2, 2)), (5, (3, 1)), (9, (6, 0))):
        bl = by_line[ln]
        assert {b.kind for b in bl} == {"arc"} and bl[-1].end.G == (*map(float, end), 5.0)
        assert all(b.feed_mm_s == 10.0 for b in bl)
        for p, q in zip(bl, bl[1:]):
            assert p.end is q.start                     # one chain of chords
    assert 6 not in by_line and 7 not in by_line and 8 not in by_line   # collected, no moves
    assert by_line[10][0].start.G == (6.0, 0.0, 5.0) and by_line[10][0].kind == "linear"


def test_interpreter_spline_errors():
    from tiarapost.errors import ProgramErrors

    for text, message in [("G21 F100\nG5.2 X1 Y1 P1\nG1 X3\nM2\n", "close it with G5.3"),
                          ("G21 F100\nG5.2 X1 Y1 P1\nM2\n", "G5.2 NURBS block open"),
                          ("G21 F100\nG5 I1 J0 P0 Q1 X1 Y1 Z1\nM2\n", "may not have motion"),
                          ("G21\nG5 I1 J0 P0 Q1 X1 Y1\nM2\n", "zero feed rate"),
                          ("G21 F100\nG5.3\nM2\n", "without G5.2 first")]:
        with pytest.raises(ProgramErrors) as exc:
            _blocks(text)
        assert message.lower() in exc.value.errors[0].message.lower(), (text, exc.value)
