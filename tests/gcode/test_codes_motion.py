"""Motion words beyond X Y Z A B: polar coordinates (@ ^), arc turns (G2/G3 P), a full
circle from I J K alone — against rs274 and by hand."""
from __future__ import annotations

import math

import pytest

from tiarapost.errors import ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program

from .rs274_oracle import needs_rs274
from .test_offsets import against_rs274

S = GcodeSettings(start_G=(0.0, 0.0, 0.0), work_offsets={})


def ends(text):
    return [b.end.G for b in parse_program(text, S).blocks]


def err(text):
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, S, name="t.ngc")
    return e.value.errors[0]


@needs_rs274
def test_polar_coordinates_match_rs274(tmp_path):
    against_rs274("""G21 G90
G0 X1 Y1
G1 @2 F100
^0
G91 ^90
@1
G90 G10 L2 P1 X5 Y-3
G0 @2 ^45 Z3
G20 G91 G1 @-0.1 ^4.5
@-0.1 ^4.5
G90 G21 G0 X1 Y0
G2 @1 ^90 I-1
M2
""", tmp_path, 10)


def test_polar_by_hand():
    (e,) = ends("G0 @10 ^30")
    assert e == pytest.approx((10 * math.cos(math.radians(30)), 5.0, 0.0))
    _, e = ends("G0 X1 Y0\nG91 G0 @1 ^90")           # increments of (r, θ) about the origin
    assert e == pytest.approx((0.0, 2.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("text, fragment", [
    ("G0 @1 X1", "cannot specify both polar coordinate and X word"),
    ("G53 G0 @1 ^3", "cannot use polar coordinates with G53"),
    ("G0 X0 Y0\nG0 @1", "must specify angle in polar coordinate if at the origin"),
])
def test_polar_errors(text, fragment):
    assert fragment in err(text).message


@needs_rs274
def test_arc_turns_and_full_circles_match_rs274(tmp_path):
    against_rs274("""G21 G90 G17
G0 X0 Y0 Z0
G2 X1 Y0 I0.5 P2 F100
G3 X0 Y0 R0.5 P3 Z-3
G2 I0.5 J0.5
G18 G3 X0 Z-3 K1 P2
G19 G2 J1 P2 X2
M2
""", tmp_path, 5)


def test_arc_turns_by_hand():
    one = parse_program("G0 X10 Y0\nG3 X10 Y0 I-10 F600 Z10", S).blocks
    three = parse_program("G0 X10 Y0\nG3 X10 Y0 I-10 F600 Z10 P3", S).blocks
    assert len(three) - 1 == pytest.approx(3 * (len(one) - 1), abs=3)
    assert three[-1].end.G == (10.0, 0.0, 10.0)
    z = [b.end.G[2] for b in three[1:]]
    assert z == sorted(z)                                   # the helix rises over all turns


@pytest.mark.parametrize("text, fragment", [
    ("G2 X1 Y0 I0.5 P0 F10", "P value not an integer ≥ 1 with G2"),
    ("G2 X1 Y0 I0.5 P1.5 F10", "P value not an integer ≥ 1 with G2"),
    ("G0 X1 Y1\nG2 R1 F10", "all axes missing with G2 in R format"),
    ("G2 F10\nP2", "P word with G2 but no arc"),
])
def test_arc_word_errors(text, fragment):
    assert fragment in err(text).message
