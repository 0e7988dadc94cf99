"""Feed modes G93/G94 (tiarapost.gcode.feedmode) against LinuxCNC's rs274."""
from __future__ import annotations

import math

import pytest

from tiarapost.gcode.codes import LineError
from tiarapost.gcode.feedmode import arc_length, f_value, line_length, move_feed_mm_s

from .rs274_canon import canon, needs_rs274


def _g93(f, length, unit=1.0):
    """Our G93 feed in program units/min (what rs274's SET_FEED_RATE prints)."""
    return move_feed_mm_s("G93", f_value("G93", f, unit), True, length, unit, "G1") * 60.0 / unit


CASES = [
    # (program lines after "G21 G93" / "G20 G93", [(F, length), ...] of its feed moves)
    ("G21 G93\nG1 X2 F3", [(3, line_length((0, 0, 0), (2, 0, 0), (0, 0), (0, 0), 1.0))]),
    ("G21 G93\nG1 X0.001 F3", [(3, 0.001)]),                 # max(0.1, …)
    ("G21 G93\nG1 A10 F2", [(2, line_length((0, 0, 0), (0, 0, 0), (0, 0), (10, 0), 1.0))]),
    ("G21 G93\nG1 X1 A20 F1", [(1, line_length((0, 0, 0), (1, 0, 0), (0, 0), (20, 0), 1.0))]),
    ("G21 G93\nG2 X10 Y0 Z5 I5 J0 F1", [(1, arc_length(math.pi, 5.0, 5.0, 1.0))]),   # helix
    ("G20 G93\nG1 X1 Y1 F2", [(2, line_length((0, 0, 0), (25.4, 25.4, 0), (0, 0), (0, 0),
                                              25.4))]),
]


@needs_rs274
@pytest.mark.parametrize("text,moves", CASES)
def test_inverse_time_feed_matches_rs274(text, moves, tmp_path):
    _, feeds, error = canon(text + "\nM2\n", tmp_path)
    assert error is None
    got = [f for f in feeds if f > 0]
    assert len(got) == len(moves)
    for ref, (f, length) in zip(got, moves):
        assert _g93(f, length) == pytest.approx(ref, rel=1e-4, abs=1e-4)


def test_inverse_time_needs_f_on_every_move():
    with pytest.raises(LineError, match="F word missing with inverse time G1 move"):
        move_feed_mm_s("G93", 3.0, False, 1.0, 1.0, "G1")
    with pytest.raises(LineError, match="F word missing with inverse time arc move"):
        move_feed_mm_s("G93", 3.0, False, 1.0, 1.0, "G2")


@needs_rs274
def test_rs274_wants_f_on_every_inverse_time_move(tmp_path):
    _, _, error = canon("G21 G93 F3\nG1 X1\nM2\n", tmp_path)
    assert "F word missing with inverse time" in error
    _, _, error = canon("G21 F100\nG1 X1\nG94 G1 X2\nM2\n", tmp_path)   # G94 resets F
    assert "zero feed rate" in error.lower()


def test_units_per_minute():
    assert move_feed_mm_s("G94", f_value("G94", 600, 1.0), False, 0, 1.0, "G1") == 10.0
    assert move_feed_mm_s("G94", f_value("G94", 10, 25.4), False, 0, 25.4, "G1") == \
        pytest.approx(254 / 60)
    with pytest.raises(LineError, match="zero feed rate"):
        move_feed_mm_s("G94", 0.0, False, 0, 1.0, "G1")
    with pytest.raises(LineError, match="negative F"):
        f_value("G94", -1, 1.0)


# -- through the interpreter (parse_program) ---------------------------------------------------

def _blocks(text):
    from tiarapost.gcode import GcodeSettings, parse_program

    s = GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={})
    return parse_program(text, s).blocks


@needs_rs274
def test_interpreter_inverse_time_feeds_match_rs274(tmp_path):
    text = ("G21 G93\nG0 X0 Y0 Z0\nG1 X10 F2\nG1 Y5 F4\nG2 X15 Y10 R5 F1\nG1 A10 F2\n"
            "G2 X25 Y10 Z5 I5 J0 F1\nG94 G1 X0 F50\nM2\n")
    _, feeds, error = canon(text, tmp_path)
    assert error is None
    ref = [f / 60.0 for f in feeds if f > 0]
    ours = []
    for b in _blocks(text):
        if b.kind in ("linear", "arc") and (not ours or ours[-1][0] != b.line):
            ours.append((b.line, b.feed_mm_s))
    assert len(ours) == len(ref)
    for (_, f), r in zip(ours, ref):
        assert f == pytest.approx(r, rel=1e-4)


def test_interpreter_inverse_time_errors():
    from tiarapost.errors import ProgramErrors

    for text, message in [("G21 G93\nG1 X1 F2\nG1 X2\nM2\n", "F word missing with inverse time G1"),
                          ("G21 G93 F2\nG2 X2 I1 J0\nM2\n", "F word missing with inverse time arc"),
                          ("G21 F100\nG1 X1\nG94 G1 X2\nM2\n", "zero feed rate"),
                          ("G21 G93\nG81 X1 Z-1 R1 F2\nM2\n", "inverse time")]:
        with pytest.raises(ProgramErrors) as exc:
            _blocks(text)
        assert message.lower() in exc.value.errors[0].message.lower(), (text, exc.value)
    blocks = _blocks("G21 G93\nG1 X1 F2\nG94 F600\nG1 X2\nM2\n")
    assert [b.feed_mm_s for b in blocks] == [pytest.approx(2 / 60), 10.0]
