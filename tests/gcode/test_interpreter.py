"""Every supported code, and every interpretation error (LinuxCNC / grbl wording)."""
import math

import numpy as np
import pytest

from tiarapost.blocks import Block
from tiarapost.errors import ProgramError, ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program, tilts_of, tool_axis
from tiarapost.gcode.arcs import (CENTER_ARC_RADIUS_TOLERANCE_MM, RADIUS_TOLERANCE_MM,
                                  SPIRAL_RELATIVE_TOLERANCE)
from tiarapost.gcode.interpreter import make_block


def run(text, settings):
    return parse_program(text, settings).blocks


def err(text, settings) -> ProgramError:
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, settings, name="t.ngc")
    return e.value.errors[0]


def test_start_pose_and_g0_rapid_feed(settings):
    (b,) = run("G0 X10 Y20 Z2000", settings)
    assert b.kind == "rapid" and b.feed_mm_s == 200.0
    assert b.start.G == (0.0, 0.0, 1990.0) and b.end.G == (10.0, 20.0, 2000.0)
    assert (b.line, b.column, b.index) == (1, 1, 0)


def test_g1_feed_per_minute_to_mm_s_and_modal_motion(settings):
    bs = run("G1 X10 F600\nY5\nF1200\nX0", settings)
    assert [b.kind for b in bs] == ["linear"] * 3
    assert [b.feed_mm_s for b in bs] == [10.0, 10.0, 20.0]
    assert bs[1].end.G == (10.0, 5.0, 1990.0)


def test_g20_inches_and_g21(settings):
    bs = run("G20\nG1 X1 F60\nG21 X10", settings)
    assert bs[0].end.G[0] == pytest.approx(25.4) and bs[0].feed_mm_s == pytest.approx(25.4)
    assert bs[1].end.G[0] == 10.0 and bs[1].feed_mm_s == pytest.approx(25.4)


def test_f_is_read_before_g20_g21_of_its_line(settings):
    """LinuxCNC's order of execution: F (step 4) before the units (step 16). With the
    program in mm, ``G20 G1 X1 F10`` feeds at 10 mm/min (issue 11)."""
    bs = run("G20 G1 X1 F10\nG21 G1 X0 F10\nG20 X1", settings)
    assert bs[0].end.G[0] == pytest.approx(25.4)
    assert bs[0].feed_mm_s == pytest.approx(10 / 60)
    assert bs[1].feed_mm_s == pytest.approx(254 / 60)      # F10 in inches, then G21
    assert bs[2].feed_mm_s == pytest.approx(254 / 60)      # the feed is kept in mm/s


def test_g91_incremental_and_g90(settings):
    bs = run("G91 G1 X1 Y2 Z3 F60\nX1\nG90 X0", settings)
    assert bs[0].end.G == (1.0, 2.0, 1993.0)
    assert bs[1].end.G == (2.0, 2.0, 1993.0)
    assert bs[2].end.G == (0.0, 2.0, 1993.0)


def test_work_offsets_g54_g59(settings):
    bs = run("G55 G0 X1 Y1 Z1\nG54 X1 Y1 Z2000\nG56 X5", settings)
    assert bs[0].end.G == (11.0, 21.0, 2001.0)
    assert bs[1].end.G == (1.0, 1.0, 2000.0)   # G54 not defined: zero offset
    assert bs[2].end.G == (5.0, 1.0, 2000.0)
    for code in ("G57", "G58", "G59"):
        assert run(f"{code} G0 X3", settings)[0].end.G[0] == 3.0


def test_path_control_g61_g61_1_g64(settings):
    bs = run("G64 P0.05 G1 X1 F60\nG61 X2\nG64 X3\nG61.1 X4\nG20 G64 P0.01 X0.1", settings)
    assert [(b.blend, b.tolerance_mm) for b in bs[:4]] == [
        ("blended", 0.05), ("exact", 0.0), ("blended", settings.path_tolerance_mm),
        ("exact", 0.0)]
    assert bs[4].tolerance_mm == pytest.approx(0.254)


def test_g4_dwell_block(settings):
    bs = run("G1 X1 F60\nG4 P2.5", settings)
    d = bs[1]
    assert d.kind == "dwell" and d.dwell_s == 2.5 and d.feed_mm_s == 0.0
    assert d.start == d.end == bs[0].end and d.length_mm == 0.0


def test_g94_accepted_g40_g49_g80(settings):
    bs = run("G94 G40 G49 G1 X1 F60", settings)
    assert len(bs) == 1
    e = err("G80\nX1", settings)
    assert "G80" in e.message and e.line == 2


def test_spindle_and_tool(settings):
    bs = run("T3 G1 X1 F60\nM6 S1000 M3 X2\nM4 X3\nM5 X4", settings)
    assert [(b.tool, b.spindle, b.spindle_rpm) for b in bs] == [
        (0, "off", 0.0), (3, "cw", 1000.0), (3, "ccw", 1000.0), (3, "off", 1000.0)]


@pytest.mark.parametrize("code", ["M0", "M1", "M2", "M30"])
def test_stops_mark_the_last_block_before_them(code, settings):
    bs = run(f"G1 X1 F60\nX2\n{code}\nX3", settings)
    assert bs[1].stop == code and bs[0].stop is None
    if code in ("M2", "M30"):
        assert len(bs) == 2          # program end: the rest is not read
    else:
        assert len(bs) == 3 and bs[2].stop is None


def test_stop_on_a_motion_line_applies_after_its_motion(settings):
    bs = run("G1 X1 F60 M0\nX2", settings)
    assert bs[0].stop == "M0"


def test_tilts_a_b_tool_axis(settings):
    (b,) = run("G1 X1 A10 B-5 F60", settings)
    a, bb = math.radians(10), math.radians(-5)
    assert b.end.n == pytest.approx((math.sin(bb) * math.cos(a), -math.sin(a), math.cos(a) * math.cos(bb)))
    # Ry(B) Rx(A) (0,0,1)
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(bb), 0, math.sin(bb)], [0, 1, 0], [-math.sin(bb), 0, math.cos(bb)]])
    assert np.allclose(Ry @ Rx @ [0, 0, 1], b.end.n)
    assert b.start.n == (0.0, 0.0, 1.0)
    assert tilts_of(tool_axis(7.0, -3.0)) == pytest.approx((7.0, -3.0))


def test_pure_reorientation_is_a_block_and_zero_moves_are_dropped(settings):
    bs = run("G1 X0 Y0 Z1990 F60\nA5", settings)
    assert len(bs) == 1 and bs[0].length_mm == 0.0 and bs[0].end.n != bs[0].start.n


def test_start_orientation_from_settings():
    s = GcodeSettings(start_n=tool_axis(3.0, 4.0))
    bs = run("G1 X1 F60\nG91 A1", s)
    assert bs[0].end.n == pytest.approx(tool_axis(3.0, 4.0))
    assert bs[1].end.n == pytest.approx(tool_axis(4.0, 4.0))


def test_c_word_zero_ok_nonzero_error(settings):
    assert len(run("G1 X1 C0 F60", settings)) == 1
    e = err("G1 X1 C5 F60", settings)
    assert "C word" in e.message and e.column == 7


# ---- arcs --------------------------------------------------------------------------------
def _check_arc(bs, centre, radius, plane_axes, tol):
    bs = [b for b in bs if b.kind != "rapid"]
    pts = np.array([bs[0].start.G] + [b.end.G for b in bs])
    i1, i2 = plane_axes
    r = np.hypot(pts[:, i1] - centre[0], pts[:, i2] - centre[1])
    assert np.allclose(r, radius, atol=1e-9)
    # chordal error at chord midpoints
    mid = 0.5 * (pts[1:] + pts[:-1])
    rm = np.hypot(mid[:, i1] - centre[0], mid[:, i2] - centre[1])
    assert np.all(radius - rm <= tol + 1e-12)
    assert all(b.kind == "arc" for b in bs)


def test_g2_g3_ijk_quarter_arcs(settings):
    bs = run("G0 X10 Y0\nG3 X0 Y10 I-10 J0 F600", settings)
    _check_arc(bs, (0, 0), 10, (0, 1), 0.001)
    assert bs[-1].end.G == (0.0, 10.0, 1990.0)
    bs = bs[1:]
    n_expected = math.ceil((math.pi / 2) / (2 * math.acos(1 - 0.001 / 10)))
    assert len(bs) == n_expected
    mid = bs[len(bs) // 2].end.G
    assert mid[0] > 0 and mid[1] > 0               # CCW from +X to +Y passes the first quadrant
    bs = run("G0 X10 Y0\nG2 X0 Y10 I-10 J0 F600", settings)
    mid = bs[len(bs) // 2].end.G
    assert mid[0] < 0 or mid[1] < 0                # CW: the long way round


def test_full_circle_ijk(settings):
    bs = run("G0 X10 Y0\nG2 X10 Y0 I-10 F600", settings)
    _check_arc(bs, (0, 0), 10, (0, 1), 0.001)
    assert sum(b.length_mm for b in bs[1:]) == pytest.approx(2 * math.pi * 10, rel=1e-4)


def test_r_form_short_and_long_arcs(settings):
    short = run("G0 X10 Y0\nG3 X0 Y10 R10 F600", settings)
    _check_arc(short, (0, 0), 10, (0, 1), 0.001)
    long = run("G0 X10 Y0\nG3 X0 Y10 R-10 F600", settings)
    _check_arc(long, (10, 10), 10, (0, 1), 0.001)
    assert sum(b.length_mm for b in long[1:]) == pytest.approx(1.5 * math.pi * 10, rel=1e-4)


def test_r_form_semicircle_within_tolerance(settings):
    bs = run(f"G0 X10 Y0\nG2 X-10 Y0 R{10 - RADIUS_TOLERANCE_MM / 2} F600", settings)
    assert bs[-1].end.G == (-10.0, 0.0, 1990.0)
    e = err(f"G0 X10 Y0\nG2 X-10 Y0 R{10 - 2 * RADIUS_TOLERANCE_MM} F600", settings)
    assert "arc radius too small to reach end point" in e.message and "0.00127" in e.message
    assert e.line == 2 and e.column == 12


@pytest.mark.parametrize("plane, words, centre, axes", [
    ("G18", "G0 X0 Y0 Z2010\nG18 G3 X10 Z2000 I0 K-10", (2000, 0), (2, 0)),
    ("G19", "G0 X0 Y10 Z2000\nG19 G2 Y0 Z2010 J-10 K0", (0, 2000), (1, 2)),
])
def test_arcs_in_g18_g19(plane, words, centre, axes, settings):
    bs = run(words + " F600", settings)
    _check_arc(bs, centre, 10, axes, 0.001)


def test_g18_ccw_is_about_plus_y(settings):
    # from +Z to +X about +Y (right-handed): CCW seen from +Y
    bs = run("G0 X0 Y0 Z2010\nG18 G3 X10 Z2000 I0 K-10 F600", settings)
    mid = bs[len(bs) // 2].end.G
    assert mid[0] > 0 and mid[2] > 2000


def test_helical_arc_interpolates_normal_axis_and_tilts(settings):
    bs = run("G0 X10 Y0 Z2000\nG3 X10 Y0 Z2010 I-10 A8 F600", settings)
    z = np.array([b.end.G[2] for b in bs])
    assert np.all(np.diff(z) > 0) and z[-1] == 2010.0
    a = [tilts_of(b.end.n)[0] for b in bs]
    assert np.all(np.diff(a) > 0) and a[-1] == pytest.approx(8.0)


def test_g90_1_absolute_centre_and_g91_1(settings):
    bs = run("G0 X10 Y0\nG90.1 G3 X0 Y10 I0 J0 F600", settings)
    _check_arc(bs, (0, 0), 10, (0, 1), 0.001)
    bs = run("G0 X10 Y0\nG90.1\nG91.1 G3 X0 Y10 I-10 J0 F600", settings)
    _check_arc(bs, (0, 0), 10, (0, 1), 0.001)


def test_chordal_tolerance_setting():
    coarse = run("G0 X10 Y0\nG3 X10 Y0 I-10 F600", GcodeSettings(chordal_tolerance_mm=0.1))
    fine = run("G0 X10 Y0\nG3 X10 Y0 I-10 F600", GcodeSettings(chordal_tolerance_mm=0.001))
    assert len(coarse) < len(fine)
    assert len(coarse) - 1 == math.ceil(2 * math.pi / (2 * math.acos(1 - 0.1 / 10)))


def test_ijk_radius_difference_tolerances(settings):
    """LinuxCNC's arc_data_ijk rejects an arc only when the radii differ by more than the
    absolute AND the relative tolerance (issue 11: 265 arcs in 21 files were refused)."""
    # 100 mm radius: 2 x the absolute tolerance is 0.057 % (< 0.1 %): accepted
    big = 100 + 2 * CENTER_ARC_RADIUS_TOLERANCE_MM
    bs = run(f"G0 X100 Y0\nG3 X0 Y{big} I-100 J0 F600", settings)
    assert bs[-1].end.G[1] == pytest.approx(big)
    # the example: 0.05 mm, 0.0999 %
    bs = run("G0 X0 Y0\nG2 X0 Y-100.05 I0 J-50 F600", settings)
    assert bs[-1].end.G[:2] == (0.0, -100.05)
    # 10 mm radius: 0.015 mm = 0.15 % but < 0.028 mm: accepted
    run(f"G0 X10 Y0\nG3 X0 Y{10 + 1.5 * SPIRAL_RELATIVE_TOLERANCE * 10} I-10 J0 F600", settings)
    # both exceeded: 0.03 mm and 0.3 % (rs274: "Radius to end of arc differs ...")
    e = err("G0 X0 Y0\nG2 X0 Y-20.03 I0 J-10 F600", settings)
    assert "radius to end of arc differs from radius to start" in e.message
    assert "0.02828 mm or 0.1%, both exceeded" in e.message
    assert e.column == e.source_line.index("I") + 1


def test_arc_errors(settings):
    e = err("G0 X10 Y0\nG2 X10 Y0 R10 F600", settings)
    assert "full circle cannot be given in R format" in e.message
    e = err("G0 X10 Y0\nG2 X0 Y10 I0 J0 F600", settings)
    assert "zero-radius arc" in e.message
    e = err("G0 X10 Y0\nG2 X0 Y10 F600", settings)
    assert "I J K or R" in e.message
    e = err("G0 X10 Y0\nG2 R5 F600", settings)
    assert "all axes missing with G2 in R format" in e.message
    bs = run("G0 X10 Y0 Z2000\nG2 I5 F600", settings)   # I J K alone: a full circle (LinuxCNC)
    assert bs[-1].end.G == (10.0, 0.0, 2000.0) and len(bs) > 10
    e = err("G0 X10 Y0\nG2 X0 Y10 I-10 K3 F600", settings)
    assert "K word given for an arc in the G17 plane" in e.message and e.column == 16
    e = err("G0 X10 Y0\nG2 X0 Y10 I-10 R3 F600", settings)
    assert "cannot mix R" in e.message
    e = err("G1 X1 I3 F60", settings)
    assert "I word with no G2 or G3" in e.message


# ---- errors ------------------------------------------------------------------------------
@pytest.mark.parametrize("text, line, column, fragment", [
    ("G0 G1 X1", 1, 4, "two G codes used from the same modal group (motion): G0 and G1"),
    ("G17 G18", 1, 5, "(plane)"),
    ("G90 G91", 1, 5, "(distance mode)"),
    ("M3 M4", 1, 4, "two M codes used from the same modal group (spindle)"),
    ("G1 X1 X2 F60", 1, 7, "multiple X words on one line"),
    ("G1 X1 F60 F70", 1, 11, "multiple F words"),
    ("G1 X1", 1, 1, "cannot do G1 with zero feed rate"),
    ("G1 F60\nG1 F0 X1", 2, 1, "zero feed rate"),
    ("G2 X1 Y1 R1", 1, 1, "cannot do G2 with zero feed rate"),
    ("G1 X1 F-3", 1, 7, "negative F word used"),
    ("G4", 1, 1, "dwell time P word missing with G4"),
    ("G4 P-1", 1, 4, "negative P"),
    ("G1 X1 P3 F60", 1, 7, "P word with no G2, G3, G4, G10, G64"),
    ("G7", 1, 1, "G7 refused: lathe diameter mode"),
    ("M98 P1", 1, 1, "M98 not supported (Fanuc-style subprograms)"),
    ("G1 G95 X1 F1", 1, 4, "G95 refused: feed per revolution"),
    ("G41.1 X1", 1, 1, "G41.1 with no D word (the tool diameter)"),
    ("G123", 1, 1, "unknown g code used: G123"),
    ("G1.5", 1, 1, "unknown g code used: G1.5"),
    ("M77", 1, 1, "unknown m code used: M77"),
    ("G1 X1 Q2 F60", 1, 7, "Q word with no G64, M61 or M100–M199 to use it"),
    ("G1 X1 U2 F60", 1, 7, "U word not supported"),
    ("T1.5", 1, 1, "T word must be a non-negative integer"),
    ("S-100", 1, 1, "negative spindle speed"),
])
def test_errors(text, line, column, fragment, settings):
    e = err(text, settings)
    assert (e.line, e.column) == (line, column), e.message
    assert fragment in e.message
    assert e.file == "t.ngc" and e.source_line


def test_error_rendering_has_caret(settings):
    with pytest.raises(ProgramErrors) as ex:
        parse_program("G1 X1 F60\n  G1 X1 X2\n", settings, name="a.ngc")
    text = str(ex.value)
    assert text.startswith("a.ngc:2:9: error: multiple X words on one line")
    assert "\n      G1 X1 X2\n            ^" in text


def test_interpretation_continues_after_an_error(settings):
    with pytest.raises(ProgramErrors) as ex:
        parse_program("G1 X1\nG1 X2 F60\nG1 Q1\nG7\n", settings)
    assert [e.line for e in ex.value.errors] == [1, 3, 4]


def test_blocks_are_plain_frozen_blocks(settings):
    bs = run("G1 X1 F60\nG3 X0 Y1 I-1 J0\nG4 P1", settings)
    assert all(type(b) is Block for b in bs)
    assert [b.index for b in bs] == list(range(len(bs)))
    for b in bs:  # the fast constructor builds exactly what Block(...) builds
        fields = [getattr(b, f) for f in ("index", "line", "column", "kind", "start", "end",
                                          "feed_mm_s", "blend", "tolerance_mm", "dwell_s",
                                          "spindle", "spindle_rpm", "tool")]
        assert b == Block(*fields) == make_block(*fields)
        with pytest.raises(Exception):
            b.kind = "x"
    for a, b in zip(bs[:-1], bs[1:]):
        assert a.end == b.start


def test_wrapper_percent_ends_the_program(settings):
    bs = run("%\nG1 X1 F60\n%\nG1 X5 garbage", settings)
    assert len(bs) == 1


def test_block_delete_skips_line(settings):
    bs = run("G1 X1 F60\n/G1 X5\nX2", settings)
    assert [b.end.G[0] for b in bs] == [1.0, 2.0]


def test_settings_from_machine_and_validation():
    from tiarapost.machine import load_machine_config

    cfg = load_machine_config()
    s = GcodeSettings.from_machine(cfg)
    assert s.start_G == (0.0, 0.0, 1990.0) and s.rapid_feed_mm_s == cfg.dynamics.rapid_feed_mm_s
    assert s.chordal_tolerance_mm == cfg.program.chordal_tolerance_mm
    s2 = GcodeSettings.from_machine(cfg, chordal_tolerance_mm=0.01, start_G=(1, 2, 2000))
    assert s2.chordal_tolerance_mm == 0.01 and s2.start_G == (1.0, 2.0, 2000.0)
    for bad in (dict(start_n=(0, 0, 0)), dict(chordal_tolerance_mm=0), dict(work_offsets={"G53": (0, 0, 0)})):
        with pytest.raises(ValueError):
            GcodeSettings(**bad)


def test_file_reading_chunks_keep_utf8_and_hash(tmp_path, monkeypatch, settings):
    import hashlib

    from tiarapost.gcode import program as program_mod

    monkeypatch.setattr(program_mod, "READ_CHUNK_BYTES", 7)
    text = "G1 X1 F60 (é ü)\n(ñ) X2\nX3"
    path = tmp_path / "u.ngc"
    path.write_text(text, encoding="utf-8")
    prog = parse_program(path, settings)
    assert [b.end.G[0] for b in prog.blocks] == [1.0, 2.0, 3.0]
    assert prog.source_sha256 == hashlib.sha256(text.encode()).hexdigest()
    assert prog.source_sha256 == parse_program(text, settings).source_sha256


def test_a_failed_fast_move_leaves_the_state_before_the_line(settings):
    """G1 with no feed in force and new tilts: the error is reported and the tilts of the
    failed line do not carry over (the state is that before the line)."""
    from tiarapost.gcode import iter_blocks

    got = []
    with pytest.raises(ProgramErrors) as e:
        for b in iter_blocks(["G1", "X1 A5", "F600", "X2"], settings, "t.ngc"):
            got.append(b)
    (only,) = e.value.errors
    assert (only.line, only.column) == (2, 4) and "zero feed rate" in only.message
    (b,) = got
    assert b.line == 4 and b.end.n == settings.start_n and b.end.G[0] == 2.0


def test_emit_moves_builds_blocks_in_the_state_in_force(settings):
    """The interface of the expanding codes (cycles, splines, cutter compensation)."""
    from tiarapost.gcode.interpreter import Interpreter
    from tiarapost.gcode.moves import DWELL, FEED, RAPID, Move

    it = Interpreter(settings)
    it.execute([("G", "43.1"), ("Z", "10"), ("F", "600")], 1, 1)
    bs = it.emit_moves([Move(RAPID, (0.0, 0.0, 2010.0)), Move(FEED, (0.0, 0.0, 1995.0), spindle="ccw"),
                        Move(DWELL, (0.0, 0.0, 1995.0), 0.5)], 2, 1)
    assert [b.kind for b in bs] == ["rapid", "linear", "dwell"]
    assert bs[0].end.G == (0.0, 0.0, 2000.0) and bs[1].end.G == (0.0, 0.0, 1985.0)
    assert bs[1].spindle == "ccw" and it.spindle == "off" and bs[1].feed_mm_s == 10.0
    assert bs[2].dwell_s == 0.5 and bs[2].tool_length_mm == 10.0
