"""Coordinate systems and offsets (tiarapost.gcode.offsets): G10 L2/L20, G54–G59.3 with
rotation, G92/G92.1/G92.2/G92.3, G52, G53, G28/G28.1/G30/G30.1 and the parameter table —
checked against LinuxCNC's rs274 where it is installed, and by hand."""
from __future__ import annotations

import math
import re
from dataclasses import replace

import pytest

from tiarapost.blocks import Pose
from tiarapost.errors import ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.gcode.interpreter import Interpreter

from .rs274_oracle import compare, needs_rs274, oracle_settings, run_file

_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def scan_line(line: str):
    """The words of a line of literal numbers, as the interpreter takes them (the tests of
    the codes do not depend on the language layer's reader)."""
    return [(L.upper(), v) for L, v in _WORD.findall(line.split(";")[0])]


ORIGIN = GcodeSettings(start_G=(0.0, 0.0, 0.0), work_offsets={})


def tips(blocks):
    """The blocks with the programmed tip (pose + tool length · n) instead of the controlled
    point: what rs274 prints (it keeps the tool length offset apart)."""
    def tip(p, length):
        return Pose(tuple(g + length * k for g, k in zip(p.G, p.n)), p.n)

    return [replace(b, start=tip(b.start, b.tool_length_mm), end=tip(b.end, b.tool_length_mm))
            for b in blocks]


def against_rs274(text: str, tmp_path, min_moves: int):
    """Run ``text`` in both interpreters; every move must match (end, tool axis, feed)."""
    path = tmp_path / "prog.ngc"
    path.write_text(text)
    run = run_file(path)
    assert run.ran_to_end, run.error
    prog = parse_program(path, oracle_settings())
    res = compare(run, tips(prog.blocks))
    assert res.ok, "\n".join(res.mismatches)
    assert res.matched >= min_moves
    return prog.blocks


def interp(settings=ORIGIN, text=""):
    it = Interpreter(settings)
    for k, line in enumerate(text.splitlines(), 1):
        words = scan_line(line)
        if words:
            it.execute(words, k, 1)
    return it


def ends(text, settings=ORIGIN):
    return [b.end.G for b in parse_program(text, settings).blocks]


def err(text, settings=ORIGIN):
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, settings, name="t.ngc")
    return e.value.errors[0]


# ---- against rs274 ---------------------------------------------------------------------
@needs_rs274
def test_g10_l2_coordinate_systems_and_rotation_match_rs274(tmp_path):
    against_rs274("""G21 G90 G17
G0 X1 Y2 Z3
G10 L2 P2 X10 Y20 Z30 R30
G55
G1 X1 Y0 Z0 F100
G91 G1 X1 Y1
G90
G2 X4 Y3 I2 J0
G3 X2 Y1 R2
G10 L2 P0 X12
G1 X0 Y0
G10 L2 P3 X-5 Y3 Z1 A2 B-1
G56 G0 X0 Y0 A0 B0
G1 X3 A1
G59.1 G0 X1
G10 L2 P9 X7 Y7 R-45
G59.3 G0 X1 Y1
G59.2 X2
G54 G0 X0 Y0 Z0
M2
""", tmp_path, 12)


@needs_rs274
def test_g92_g52_match_rs274(tmp_path):
    against_rs274("""G21 G90
G0 X2 Y2 Z1
G92 X5 Y5
G1 X6 Y5 F200
G0 A5 B3
G92 A1
G1 A2
G92.2
G1 X0
G92.3
G1 X1
G92.1
G1 X0 Y0
G52 X1 Y1
G0 X0 Y0
G91 G52 X3
G90 G0 X0
G52 X0 Y0
G10 L2 P1 X1 R20
G92 X0 Y0
G1 X1 Y1
G92.1
G0 X0 Y0
M2
""", tmp_path, 11)


@needs_rs274
def test_g10_l20_g28_g30_g53_match_rs274(tmp_path):
    against_rs274("""G21 G90
G0 X3 Y0 Z1
G10 L20 P0 X2 Z7
G1 X3 Z8 F100
G10 L20 P2 Y5
G55 G0 Y6
G54
G28.1
G0 X10 Y10 Z10
G28
G0 X10 Y10 Z10
G91 G28 X-1 Y0
G90
G0 X50 Y5 Z5 A3
G30.1
G0 X0 Y0 Z0 A0
G30 Z40
G30
G53 G0 X1 Y2 Z3
G53 G1 X4 F50
G20 G0 X1
G53 G0 X1
G21
M2
""", tmp_path, 15)


@needs_rs274
def test_offsets_in_inches_match_rs274(tmp_path):
    against_rs274("""G20 G90
G0 X1 Y1 Z0.5
G10 L2 P1 X1 Y2
G1 X0 Y0 F10
G92 X1
G1 X2 Y1
G21 G1 X10
G92.1
G0 X0
G20 G28.1
G0 X2
G28
M2
""", tmp_path, 7)


# ---- by hand -----------------------------------------------------------------------------
def test_g10_l2_sets_the_parameters_and_the_current_system():
    it = interp(text="G10 L2 P2 X10 Y20 Z30 A1 B2 R15\nG10 L2 P0 X5")
    p = it.params.get
    assert [p(5241 + j) for j in (0, 1, 2, 3, 4, 9)] == [10, 20, 30, 1, 2, 15]
    assert p(5221) == 5 and p(5220) == 1          # P0 = the current system (G54)
    assert it.offset == (5.0, 0.0, 0.0)
    interp_g55 = interp(text="G10 L2 P2 X10 Y20 Z30\nG55")
    assert interp_g55.params.get(5220) == 2 and interp_g55.offset == (10.0, 20.0, 30.0)


def test_work_offsets_of_the_settings_are_the_table():
    s = GcodeSettings(start_G=(0, 0, 0), work_offsets={"G55": (10.0, 20.0, 2000.0)})
    it = interp(s)
    assert [it.params.get(5241 + j) for j in range(3)] == [10.0, 20.0, 2000.0]
    assert ends("G55 G0 X1 Y1 Z1\nG10 L2 P2 Z1900\nG55 Z1", s) == [(11, 21, 2001), (11, 21, 1901)]


def test_rotation_turns_program_xy_about_the_origin():
    (e,) = ends("G10 L2 P1 X100 R90\nG0 X10 Y0 Z0")
    assert e == pytest.approx((100.0, 10.0, 0.0))
    # incremental moves are rotated too; Z is not
    (_, e) = ends("G10 L2 P1 R30\nG0 X0 Y0 Z1\nG91 G0 X2 Z1")
    assert e == pytest.approx((2 * math.cos(math.radians(30)), 2 * math.sin(math.radians(30)), 2))


def test_g92_makes_the_current_point_the_given_coordinates():
    it = interp(text="G0 X2 Y3 Z4\nG92 X0 Y0")
    assert it.params.get(5210) == 1
    assert [it.params.get(5211 + j) for j in range(3)] == [2, 3, 0]
    assert [it.params.get(5420 + j) for j in range(3)] == [0, 0, 4]     # live position
    it.execute(scan_line("G0 X1"), 3, 1)
    assert it.pos == (3.0, 3.0, 4.0)
    it.execute(scan_line("G92.2"), 4, 1)
    assert it.params.get(5210) == 0 and it.params.get(5211) == 2     # parameters kept
    it.execute(scan_line("G92.3"), 5, 1)
    assert it.g92[:2] == (2.0, 3.0)
    it.execute(scan_line("G92.1"), 6, 1)
    assert it.params.get(5211) == 0 and it.g92 == (0.0,) * 5


def test_g52_is_the_offset_itself():
    it = interp(text="G0 X7\nG52 X1 Y2")
    assert it.g92[:2] == (1.0, 2.0)
    assert ends("G52 X1 Y2\nG0 X0 Y0 Z0") == [(1.0, 2.0, 0.0)]


def test_g28_g30_positions_are_parameters():
    it = interp(text="G0 X1 Y2 Z3 A4 B5\nG28.1\nG0 X7\nG30.1")
    assert [it.params.get(5161 + j) for j in range(5)] == [1, 2, 3, 4, 5]
    assert [it.params.get(5181 + j) for j in range(5)] == [7, 2, 3, 4, 5]
    # default: the start pose (the machine's home), not machine zero
    s = GcodeSettings(start_G=(0, 0, 1990), work_offsets={})
    assert ends("G0 X10 Y10 Z2000\nG28", s)[-1] == (0.0, 0.0, 1990.0)
    # G28 with axes: rapid to the intermediate point, then home for those axes only
    bs = parse_program("G0 X10 Y10 Z2000\nG28 Z2010", s).blocks
    assert [b.end.G for b in bs[1:]] == [(10, 10, 2010), (10, 10, 1990)]
    assert all(b.kind == "rapid" for b in bs)


def test_g28_keeps_the_motion_mode():
    bs = parse_program("G1 X1 F60\nG28\nX2", ORIGIN).blocks
    assert [b.kind for b in bs] == ["linear", "rapid", "linear"]


def test_g53_is_machine_coordinates_for_one_line():
    s = GcodeSettings(start_G=(0, 0, 0), work_offsets={"G54": (100.0, 0.0, 0.0)})
    assert ends("G0 X0\nG53 G0 X5\nX1", s) == [(100, 0, 0), (5, 0, 0), (101, 0, 0)]
    # a G53 move that moves nothing makes no block (the stop goes on the block before)
    bs = parse_program("G0 X1\nG53 G0 X1 Z0\nM0\nG0 X2", ORIGIN).blocks
    assert [b.end.G[0] for b in bs] == [1.0, 2.0] and bs[0].stop == "M0"


@pytest.mark.parametrize("text, fragment", [
    ("G91 G53 G0 X1", "cannot use G53 incremental"),
    ("G53 G2 X1 Y0 I1", "must use G0 or G1 with G53"),
    ("G92 X1 G1 Y2 F10", "cannot use two G codes that both use axis values"),
    ("G28 G0 X1", "cannot use two G codes that both use axis values"),
    ("G10 L2 P10 X1", "P value out of range (0-9) with G10 L2"),
    ("G10 L2 X1", "P word missing with G10 L2"),
    ("G10 L3 P1", "line with G10 does not have L1, L10, L11, L2 or L20"),
    ("G10 P1 X1", "line with G10 does not have"),
    ("G92", "all axes missing with G92"),
    ("G1 X1 L2 F10", "L word with no G10 to use it"),
])
def test_offset_errors(text, fragment):
    assert fragment in err(text).message


def test_l20_sets_the_origin_from_the_current_point():
    it = interp(text="G0 X3 Y4 Z5\nG10 L20 P1 X1 Z0")
    assert it.g5x[:3] == (2.0, 0.0, 5.0)
    assert [it.params.get(5420 + j) for j in range(3)] == [1, 4, 0]


# ---- properties ----------------------------------------------------------------------------
from hypothesis import given, settings as hsettings, strategies as st  # noqa: E402

_num = st.floats(-500, 500, allow_nan=False).map(lambda f: f"{f:.4f}")


@hsettings(max_examples=100, deadline=None)
@given(st.lists(_num, min_size=5, max_size=5), st.floats(-180, 180), st.lists(_num, min_size=5,
       max_size=5), st.lists(_num, min_size=5, max_size=5), st.sampled_from(["G20", "G21"]))
def test_program_and_machine_coordinates_round_trip(origin, rot, g92, p, units):
    """G10 L2 (with R) and G92 in any units: the live #5420–#5424 of a move's end are the
    programmed values (LinuxCNC's program coordinates)."""
    from tiarapost.gcode import offsets

    it = Interpreter(ORIGIN)
    words = [("G", "10"), ("L", "2"), ("P", "1"), ("R", f"{rot:.6f}")]
    it.execute(words + list(zip("XYZAB", origin)), 1, 1)
    it.execute([("G", units[1:])], 2, 1)
    it.execute([("G", "92")] + list(zip("XYZAB", g92)), 3, 1)
    it.execute([("G", "0")] + list(zip("XYZAB", p)), 4, 1)
    got = [it.params.get(5420 + j) for j in range(5)]
    assert got == pytest.approx([float(v) for v in p], abs=1e-6)
    q = offsets.to_program(it)
    assert offsets.to_machine(it, q)[0] == pytest.approx(it.pos, abs=1e-9)
