"""The code table (tiarapost.gcode.codes) and the recorded codes (modal.py): refusals with
their reasons, codes of other dialects, G-number precision, M7–M9, M48–M53, G96/G97,
M100–M199, G64 semantics."""
from __future__ import annotations

import pytest

from tiarapost.errors import ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.gcode.codes import G_GROUP, M_GROUP, NOT_YET, REFUSED, gcodes, mcodes, status
from tiarapost.gcode.interpreter import Interpreter

from .test_offsets import scan_line
from .rs274_oracle import canon, needs_rs274

S = GcodeSettings(start_G=(0.0, 0.0, 0.0), work_offsets={}, path_tolerance_mm=0.02)


def run(text, settings=S):
    return parse_program(text, settings).blocks


def err(text, settings=S):
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, settings, name="t.ngc")
    return e.value.errors[0]


def interp(text):
    it = Interpreter(S)
    for k, line in enumerate(text.splitlines(), 1):
        it.execute(scan_line(line), k, 1)
    return it


@pytest.mark.parametrize("text, column, fragment", [
    ("C1", 1, "non-zero C word refused: a hexapod has 5 DOF"),
    ("G0 X1 C0.5", 7, "non-zero C word refused"),
    ("G7", 1, "G7 refused: lathe diameter mode"),
    ("G8", 1, "G8 refused: lathe radius mode"),
    ("G33 Z1 K1", 1, "G33 refused: spindle-synchronized motion (threading)"),
    ("G33.1 Z1 K1", 1, "G33.1 refused: rigid tapping"),
    ("G76 P1 Z1", 1, "G76 refused: lathe threading cycle"),
    ("G1 F10\nG38.2 Z-1", 1, "G38.2 refused: probing"),
    ("G38.5 Z-1", 1, "G38.5 refused: probing"),
    ("G70 Q1", 1, "G70 refused: lathe finishing cycle"),
    ("G71 Q1", 1, "G71 refused: lathe roughing cycle"),
    ("G72 Q1", 1, "G72 refused: lathe facing cycle"),
    ("G95", 1, "G95 refused: feed per revolution"),
    ("G17.1", 1, "G17.1 refused: UVW planes"),
    ("M19", 1, "M19 refused: spindle orientation"),
    ("M60", 1, "M60 refused: pallet change"),
    ("M66 P0", 1, "M66 refused: digital/analog I/O"),
    ("G6.2", 1, "G6.2 is Fanuc's NURBS interpolation, not a LinuxCNC code"),
    ("G28.2", 1, "G28.2 is the homing cycle of grbl/RepRap controllers"),
    ("G1.04 X1", 1, "G-code out of range: G1.04"),
    ("G1.01 X1", 1, "G-code out of range"),
    ("G0 G1.001 X1", 4, "G-code out of range"),
    ("G54.1", 1, "unknown g code used: G54.1"),
    ("M1.5", 1, "non integer value for integer: M1.5"),
    ("M200", 1, "unknown m code used: M200"),
    ("M7 M9", 4, "two M codes used from the same modal group (coolant)"),
    ("G96 D-1 S10", 5, "negative D word used with G96"),
    ("G1 X1 D2 F10", 7, "D word with no G96 to use it"),
    ("M50 P2", 5, "P word of M50 must be 0 (disable) or 1 (enable)"),
])
def test_code_errors(text, column, fragment):
    e = err(text)
    assert fragment in e.message, e.message
    assert e.column == column


def test_every_code_has_a_group_and_a_status():
    for code in REFUSED.keys() | NOT_YET.keys():
        assert code in G_GROUP or code in M_GROUP, code
        assert status(code)
    assert status("G1") is None and status("M3") is None
    assert gcodes(["1.0001"]) == {"motion": "G1"}          # within 0.001 of a tenth: G1
    assert mcodes(["7", "8"]) == {"coolant": "M7 M8"}


@needs_rs274
@pytest.mark.parametrize("text, ok", [("G1.0001 X1 F10", True), ("G1.001 X1 F10", False),
                                      ("G1.04 X1 F10", False), ("G92.3", True),
                                      ("G59.3 G0 X1", True)])
def test_g_number_precision_matches_rs274(tmp_path, text, ok):
    _, _, error = canon(f"G21\n{text}\nM2\n", tmp_path)
    assert (error is None) == ok, error
    if ok:
        run(text)
    else:
        assert "G-code out of range" in err(text).message
        assert "G-code out of range" in error


def test_coolant_is_recorded():
    bs = run("G1 X1 F60\nM7 X2\nM8 X3\nM9 X4\nM8 M7 X5\nM9\nM8\nX6")
    assert [b.coolant for b in bs] == ["off", "mist", "mist+flood", "off", "mist+flood", "flood"]


def test_override_switches_are_recorded():
    bs = run("G1 X1 F60\nM49 X2\nM48 X3\nM50 P0 X4\nM51 P0 X5\nM52 X6\nM53 P0 X7\nM50 X8")
    assert [b.overrides for b in bs] == [
        "feed spindle feed_hold", "feed_hold", "feed spindle feed_hold", "spindle feed_hold",
        "feed_hold", "feed_hold adaptive", "adaptive", "feed adaptive"]


def test_spindle_speed_modes_are_recorded():
    it = interp("S1000 M3\nG96 S200 D3000")
    assert (it.rpm, it.css, it.css_mode) == (1000.0, 200.0, True)
    assert "G96 D3000: maximum spindle speed recorded only" in it.messages[0][1]
    it.execute(scan_line("G20 S100"), 3, 1)                   # S before G20: m/min
    assert it.css == 100.0
    it.execute(scan_line("S100"), 4, 1)                       # ft/min under G20
    assert it.css == pytest.approx(30.48)
    it.execute(scan_line("G97 S500"), 5, 1)
    assert (it.rpm, it.css, it.css_mode) == (500.0, 0.0, False)
    bs = run("G96 S150 M3\nG1 X1 F60\nG97 S8000\nX2")
    assert [(b.css_m_min, b.spindle_rpm, b.spindle) for b in bs] == [
        (150.0, 0.0, "cw"), (0.0, 8000.0, "cw")]


def test_user_m_codes_are_reported_not_run():
    it = interp("M101\nG0 X1\nM150 P2 Q3.5")
    assert it.messages == [(1, "M101: user M-code reported, not run"),
                           (3, "M150 P2 Q3.5: user M-code reported, not run")]
    assert run("M100\nG1 X1 F60 M199") and len(run("M100\nG1 X1 F60 M199")) == 1


def test_g64_without_p_is_the_machine_path_tolerance():
    """Issue 12: G64 alone = the machine's default bound (settings.path_tolerance_mm, from
    [program] path_tolerance); LinuxCNC's G64 without P has no bound at all."""
    bs = run("G64 G1 X1 F60\nG64 P0.005 X2\nG61 X3\nG64 X4\nG20 G64 P0.001 X1\nG61.1 X2")
    assert [(b.blend, b.tolerance_mm) for b in bs] == [
        ("blended", 0.02), ("blended", 0.005), ("exact", 0.0), ("blended", 0.02),
        ("blended", pytest.approx(0.0254)), ("exact", 0.0)]
    it = interp("G64 P0.01 Q0.01")
    assert "G64 Q" in it.messages[0][1]


def test_f_before_units_against_rs274_feed(tmp_path):
    """The issue's example: the program in mm, then ``G20 G1 X1 F10``: 10 mm/min."""
    (b,) = run("G21\nG20 G1 X1 F10")
    assert b.feed_mm_s == pytest.approx(10.0 / 60.0)
    assert b.end.G[0] == pytest.approx(25.4)


@needs_rs274
def test_f_before_units_matches_rs274(tmp_path):
    from .test_offsets import against_rs274

    against_rs274("G21\nG20 G1 X1 F10\nG21 G1 X0 F10\nG20 X1\nG21 F5 X3\nM2\n", tmp_path, 4)


# ---- no traceback on any combination of codes and words -----------------------------------
from hypothesis import given, settings as hsettings, strategies as st  # noqa: E402

_G = st.sampled_from(["0", "1", "2", "3", "4", "10", "17", "18", "19", "20", "21", "28", "28.1",
                      "30", "30.1", "43", "43.1", "43.2", "49", "52", "53", "54", "59.3", "61",
                      "64", "80", "90", "91", "90.1", "92", "92.1", "92.2", "92.3", "94", "96",
                      "97", "1.04", "6.2", "33", "7"])
_M = st.sampled_from(["0", "3", "5", "6", "7", "8", "9", "48", "49", "50", "52", "53", "61",
                      "100", "150", "19", "1.5"])
_V = st.sampled_from(["0", "1", "-1", "2.5", "20", "-0.001", "90", "1e0", "3"])
_word = st.one_of(st.tuples(st.just("G"), _G), st.tuples(st.just("M"), _M),
                  st.tuples(st.sampled_from(list("XYZABCFIJKRPQLHDST")), _V.filter(
                      lambda v: v != "1e0")))


@hsettings(max_examples=300, deadline=None)
@given(st.lists(st.lists(_word, max_size=7), min_size=1, max_size=8))
def test_any_line_of_codes_is_run_or_refused_with_a_line_error(lines):
    from tiarapost.gcode.codes import LineError

    it = Interpreter(S)
    for k, words in enumerate(lines, 1):
        try:
            blocks, _ = it.execute(list(words), k, 1)
        except LineError as exc:
            assert exc.message
            continue
        for b in blocks:
            assert all(map(lambda v: v == v, b.end.G)) and len(b.end.n) == 3


@needs_rs274
def test_m70_m71_m72_match_rs274(tmp_path):
    from .test_offsets import against_rs274

    against_rs274("G21 F200 G90\nG0 X0 Y0 Z0\nM70\nF50 G91 G20\nM72\nG1 X1\nF20\nM71\nG1 X2\n"
                  "M70\nG10 L2 P2 X5\nG55 G91 G17\nM72\nG1 X3\nM2\n", tmp_path, 3)


M73_PROGRAM = """G21 G90 G17 F100
o<s> sub
  M73
  G20 G91 G18 F5 G55
  G1 X1
  (DEBUG,in metric=#<_metric> abs=#<_absolute> plane=#<_plane>)
o<s> endsub
o<t> sub
  M73
  G91 F7
  o<t> if [1]
    o<t> return
  o<t> endif
  G90
o<t> endsub
o<u> sub
  G91
o<u> endsub
G10 L2 P2 X5
o<s> call
(DEBUG,after metric=#<_metric> abs=#<_absolute> plane=#<_plane>)
G1 X1
o<t> call
G1 X2
M73
o<u> call
G1 X1
M2
"""


@needs_rs274
def test_m73_restores_on_return_like_rs274(tmp_path):
    """M73 in a subroutine: its modal state comes back at endsub and at return (from inside
    an if); M73 in the main program restores nothing (o<u>'s G91 stays)."""
    from .test_offsets import against_rs274

    blocks = against_rs274(M73_PROGRAM, tmp_path, 4)
    assert [round(b.end.G[0], 6) for b in blocks] == [25.4, 1.0, 2.0, 3.0]


def test_m73_state_per_call_level():
    from .ngc_helpers import messages

    assert messages(M73_PROGRAM) == ["in metric=0.000000 abs=0.000000 plane=180.000000",
                                     "after metric=1.000000 abs=1.000000 plane=170.000000"]


def test_modal_state_save_restore():
    it = interp("G21 F600 G90 S100 M3 M8\nM70\nG20 G91 F10 G55 G64 S5 M5 M9 G18\nM72")
    assert (it.unit, it.absolute, it.feed, it.cs, it.blend, it.rpm, it.spindle, it.coolant,
            it.plane) == (1.0, True, 10.0, 1, "exact", 100.0, "cw", "flood", "G17")
    it.execute([("M", "71")], 5, 1)
    with pytest.raises(Exception, match="missing M70"):
        it.execute([("M", "72")], 6, 1)


def test_predefined_named_globals_of_the_modal_state():
    it = interp("G20 G91 G55 G18 G1 F10 S500 M4 M7 G43.1 Z1")   # F10 read before G20
    got = {k: it.named_state(k) for k in ("_metric", "_imperial", "_incremental",
                                          "_coord_system", "_plane", "_motion_mode", "_feed",
                                          "_rpm", "_spindle_on", "_spindle_cw", "_mist",
                                          "_flood", "_tool_offset", "_ccomp")}
    assert got == {"_metric": 0.0, "_imperial": 1.0, "_incremental": 1.0,
                   "_coord_system": 550.0, "_plane": 180.0, "_motion_mode": 10.0,
                   "_feed": pytest.approx(10 / 25.4), "_rpm": 500.0, "_spindle_on": 1.0,
                   "_spindle_cw": 0.0, "_mist": 1.0, "_flood": 0.0, "_tool_offset": 1.0,
                   "_ccomp": 400.0}
    assert it.named_state("_z") == pytest.approx(1.0) and it.named_state("_nope") is None
    assert (it.named_state("_retract_r_plane"), it.named_state("_retract_old_z")) == (1.0, 0.0)
    it.execute([("G", "59.3")], 2, 1)
    assert it.named_state("_coord_system") == 593.0
