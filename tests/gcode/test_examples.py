"""Every example in examples/ parses, with the expected block list."""
import math
from pathlib import Path

import numpy as np
import pytest

from tiarapost.gcode import GcodeSettings, load_program, tilts_of

EX = Path(__file__).resolve().parents[2] / "examples"
S = GcodeSettings()  # the bundled machine's defaults: start (0, 0, 1990), chordal 0.001 mm


def load(name):
    return load_program(EX / name, S).blocks


def kinds(blocks):
    return [b.kind for b in blocks]


def chords(radius, sweep, tol=0.001):
    return math.ceil(sweep / (2 * math.acos(1 - tol / radius)))


def test_straightness_thesis_5_6_1():
    bs = load("straightness.ngc")
    moves = [b for b in bs if b.kind == "linear"]
    dwells = [b for b in bs if b.kind == "dwell"]
    assert bs[0].kind == "rapid" and bs[0].end.G == (0.0, -100.0, 2064.0)
    assert len(moves) == 12 and len(dwells) == 11 and len(bs) == 24
    assert [m.feed_mm_s for m in moves] == [20.0] + [32.0] * 10 + [20.0]
    assert [d.dwell_s for d in dwells] == [0.05] + [15.0] * 9 + [0.05]
    assert moves[5].end.G == (-200.0, 100.0, 2064.0) and moves[-1].end.G == (0.0, -100.0, 2064.0)
    assert all(b.blend == "exact" and b.end.n == (0.0, 0.0, 1.0) for b in bs)
    assert sum(m.length_mm for m in moves) == pytest.approx(2 * math.hypot(200, 200), abs=1e-3)
    # 11 dwells: 0.05 s + 9 × 15 s + 0.05 s = 135.1 s; with ~19.3 s of motion this matches the
    # thesis' 514,721 profile points × 0.3 ms = 154.4 s
    assert sum(d.dwell_s for d in dwells) == pytest.approx(135.1)
    assert bs[-1].stop == "M2"


def test_rectangle_blended_thesis_5_6_2():
    bs = load("rectangle_blended.ngc")
    assert kinds(bs) == ["rapid"] + ["linear"] * 11
    moves = bs[1:]
    assert all(b.blend == "blended" and b.feed_mm_s == 235.0 for b in moves)
    assert moves[0].start.G == (0.0, 0.0, 2064.0) and moves[0].end.G == (150.0, 100.0, 2064.0)
    assert [round(b.length_mm, 9) for b in moves[1:]] == [100.0] * 10
    assert moves[-1].end.G == moves[0].end.G
    # the second and third blocks run along -Y (thesis: axes 0-3 negative, 4-5 positive)
    for b in moves[1:3]:
        d = [e - s for e, s in zip(b.end.G, b.start.G)]
        assert d[0] == 0 and d[1] == -100.0 and d[2] == 0


def test_rectangle_csv_matches_gcode():
    csv_blocks = load("rectangle_blended.csv")
    g_blocks = load("rectangle_blended.ngc")[1:]
    assert len(csv_blocks) == 11
    for c, g in zip(csv_blocks, g_blocks):
        assert c.start == g.start and c.end == g.end
        assert (c.feed_mm_s, c.blend, c.kind) == (g.feed_mm_s, g.blend, g.kind)


@pytest.mark.parametrize("name, start, end, cycles", [
    ("repeatability_xb.ngc", (-200.0, 100.0, 2064.0), (-100.0, 100.0, 2064.0), 3),
    ("repeatability_zb.ngc", (-200.0, 100.0, 2064.0), (-200.0, 100.0, 2164.0), 3),
    ("repeatability_diagonal.ngc", (-100.0, 0.0, 2064.0), (-200.0, 100.0, 2064.0), 9),
])
def test_repeatability_moves_thesis_6_5_1(name, start, end, cycles):
    bs = load(name)
    assert kinds(bs) == ["rapid", "dwell"] + ["linear", "dwell"] * (2 * cycles)
    assert bs[0].end.G == start and bs[1].dwell_s == 20.0
    moves = [b for b in bs if b.kind == "linear"]
    assert [m.end.G for m in moves] == [end, start] * cycles
    assert [m.feed_mm_s for m in moves] == [16.0, 32.0] * cycles
    assert all(d.dwell_s == 20.0 for d in bs if d.kind == "dwell")


def test_circle():
    bs = load("circle.ngc")
    full = chords(100, 2 * math.pi)
    half = chords(100, math.pi)
    assert kinds(bs) == ["rapid"] + ["arc"] * (full + half)
    assert bs[full].end.G == (100.0, 0.0, 2100.0)
    assert bs[-1].end.G == (-100.0, 0.0, 2100.0)
    pts = np.array([b.end.G for b in bs[1:full + 1]])
    assert np.allclose(np.hypot(pts[:, 0], pts[:, 1]), 100.0)
    half_pts = np.array([b.end.G for b in bs[full + 1:]])
    assert np.allclose(np.hypot(half_pts[:, 0], half_pts[:, 2] - 2100), 100.0)
    assert np.all(half_pts[:, 1] == 0.0) and np.all(half_pts[:-1, 2] > 2100)  # G2 in G18 via +Z
    assert bs[-1].stop == "M2"


def test_helix():
    bs = load("helix.ngc")
    per_turn = chords(50, 2 * math.pi)
    assert kinds(bs) == ["rapid"] + ["arc"] * (3 * per_turn) + ["rapid"]
    z = np.array([b.end.G[2] for b in bs[1:-1]])
    assert np.all(np.diff(z) > 0) and z[-1] == 2130.0
    assert bs[per_turn].end.G == (50.0, 0.0, 2110.0)
    assert bs[-1].stop == "M30"


def test_five_axis():
    bs = load("five_axis.ngc")
    assert bs[0].kind == "rapid" and bs[0].end.G == (-200.0, -150.0, 2150.0)
    lines = [b for b in bs if b.kind == "linear"]
    assert [b.line for b in lines] == [8, 9, 10, 11, 12, 14]
    assert tilts_of(lines[1].end.n) == pytest.approx((0.0, 10.0))
    assert tilts_of(lines[2].end.n) == pytest.approx((-10.0, 0.0))
    assert tilts_of(lines[3].end.n) == pytest.approx((0.0, -10.0))
    arcs = [b for b in bs if b.kind == "arc"]
    a = [tilts_of(b.end.n)[0] for b in arcs]
    assert np.all(np.diff(a) > 0) and a[-1] == pytest.approx(5.0)
    assert lines[-1].end.G == (0.0, -50.0, 2150.0) and tilts_of(lines[-1].end.n)[0] == pytest.approx(0.0)
    assert all(b.tool == 1 and b.spindle == "cw" and b.spindle_rpm == 12000 for b in bs)
    for b in bs:
        G = np.array(b.end.G)
        assert np.all(np.abs(G[:2]) <= 300) and 2000 <= G[2] <= 2300
        A, B = tilts_of(b.end.n)
        assert abs(A) <= 10 + 1e-9 and abs(B) <= 10 + 1e-9
    assert bs[-1].stop == "M30"
