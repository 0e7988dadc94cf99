"""Tools (tiarapost.gcode.tools): the tool.tbl file, T/M6/M61, G43/G43.1/G43.2/G49, G10
L1/L10/L11, and the tool length convention (controlled point = tip − L·n)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
from hypothesis import given, settings as hsettings, strategies as st
import pytest

from tiarapost.errors import MachineFileError, ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program, tool_axis
from tiarapost.gcode.interpreter import Interpreter
from tiarapost.gcode.tools import Tool, load_tool_table

from .test_offsets import scan_line
from .rs274_oracle import needs_rs274
from .test_offsets import against_rs274


@pytest.fixture
def table(tmp_path):
    path = tmp_path / "tool.tbl"
    path.write_text("T1 P1 Z25.4 D6.35 ;quarter inch end mill\n\n"
                    "t2 p2 z10 d3\n"
                    "T3 P3 Z50 D12 I0 J0 Q0   ; with lathe fields at 0\n"
                    "T9 P9 X2 Z5 ;lathe tool\n")
    return str(path)


def settings(table=None, **kw):
    return GcodeSettings(start_G=(0.0, 0.0, 100.0), work_offsets={}, tool_table=table, **kw)


def run(text, table=None):
    return parse_program(text, settings(table)).blocks


def err(text, table=None):
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, settings(table), name="t.ngc")
    return e.value.errors[0]


def interp(text, table=None):
    it = Interpreter(settings(table))
    for k, line in enumerate(text.splitlines(), 1):
        it.execute(scan_line(line), k, 1)
    return it


def test_tool_table_file(table):
    tools = load_tool_table(table)
    assert tools[1] == Tool(1, 1, 25.4, 6.35, (0.0,) * 8, "quarter inch end mill")
    assert tools[2].length_mm == 10.0 and tools[3].diameter_mm == 12.0
    assert tools[9].other[0] == 2.0


def test_an_inch_tool_table_is_read_in_inches(tmp_path, table):
    """``tool_table_units = "inch"`` (``--tool-table-units inch``): a table from an inch
    LinuxCNC configuration, its lengths and diameters × 25.4 — the same blocks as its mm twin."""
    inch = tmp_path / "inch.tbl"
    inch.write_text("T1 P1 Z1 D0.25 ;quarter inch end mill\nT2 P2 Z0.5\n")
    tools = load_tool_table(inch, 25.4)
    assert tools[1] == Tool(1, 1, 25.4, 6.35, (0.0,) * 8, "quarter inch end mill")
    prog = "T1 M6\nG43 H1\nG0 X10 Y0 Z120 A10\nG1 X20 F600\nM2\n"
    a = parse_program(prog, settings(str(inch), tool_table_units="inch")).blocks
    b = parse_program(prog, settings(table)).blocks
    assert [x.end for x in a] == [x.end for x in b] and a[-1].tool_length_mm == 25.4
    with pytest.raises(ValueError, match="tool table units 'cm'"):
        settings(table, tool_table_units="cm")


@pytest.mark.parametrize("text, fragment", [
    ("P1 Z1", "missing or bad T word"),
    ("T1.5 Z1", "missing or bad T word"),
    ("T1 Zx", "bad number"),
    ("T1 K3", "unknown word"),
    ("T1 Z1 Z2", "two Z words"),
    ("T1 Z1\nT1 Z2", "tool 1 listed twice"),
])
def test_tool_table_errors(tmp_path, text, fragment):
    path = tmp_path / "bad.tbl"
    path.write_text(text)
    with pytest.raises(MachineFileError) as e:
        load_tool_table(path)
    assert fragment in str(e.value) and "bad.tbl" in str(e.value)
    with pytest.raises(MachineFileError):
        load_tool_table(tmp_path / "missing.tbl")


def test_g43_shifts_the_pose_by_the_length_along_the_axis(table):
    """The controlled point is the programmed tip minus L along n (from the spindle to the
    tip), for any tool axis; the blocks carry tool number and length."""
    bs = run("T1 M6\nG43 H1\nG0 X10 Y0 Z120 A10 B-5\nG1 X20 F600\nG49\nG0 Z130", table)
    n = tool_axis(10.0, -5.0)
    tip = np.array([10.0, 0.0, 120.0])
    assert np.allclose(bs[0].end.G, tip - 25.4 * np.asarray(n), atol=1e-12)
    assert bs[0].tool == 1 and bs[0].tool_length_mm == 25.4
    assert np.allclose(bs[1].end.G, [20.0, 0.0, 120.0] - 25.4 * np.asarray(n), atol=1e-12)
    # G49: the tip becomes the controlled point (the machine does not move), Z130 moves it
    ctrl = bs[1].end.G
    assert bs[-1].tool_length_mm == 0.0 and bs[-1].end.G == (ctrl[0], ctrl[1], 130.0)


def test_the_sign_agrees_with_the_kinematics():
    """A machine whose tool is L longer (platform surface to tip L_spi + L: the platform
    joints L further back along −Z_G) puts the platform where the machine file's machine is
    with its tip at the controlled point."""
    from tiarapost.kinematics import platform_joints
    from tiarapost.machine import load_machine_config
    from tiarapost.machine.model import Machine

    m = Machine.from_config(load_machine_config())
    length = 40.0
    longer = replace(m, P_G=m.P_G - np.array([0.0, 0.0, length]))
    it = Interpreter(settings())
    it.execute(scan_line(f"G43.1 Z{length}"), 1, 1)
    (b,), _ = it.execute(scan_line("G0 X10 Y-20 Z2050 A7 B12"), 2, 1)
    tip = np.array([10.0, -20.0, 2050.0])
    assert np.allclose(platform_joints(longer, tip, b.end.n),
                       platform_joints(m, b.end.G, b.end.n), atol=1e-9)


def test_a_length_change_does_not_move_the_machine(table):
    it = interp("G0 X0 Y0 Z100\nT1 M6 G43", table)
    assert it.pose.G == (0.0, 0.0, 100.0)              # the controlled point stayed
    assert it.pos == (0.0, 0.0, 125.4)                 # the programmed tip moved out by L
    assert it.params.get(5422) == pytest.approx(125.4)
    (b,), _ = it.execute(scan_line("G91 G1 Z-1 F60"), 3, 1)
    assert b.start.G == (0.0, 0.0, 100.0) and b.end.G == pytest.approx((0.0, 0.0, 99.0))


def test_g43_variants_and_g49(table):
    it = interp("T2 M6\nG43", table)
    assert (it.tool, it.tool_length, it.tlo_mode) == (2, 10.0, "G43")
    it.execute(scan_line("G43 H1"), 2, 1)
    assert it.tool_length == 25.4
    it.execute(scan_line("G43.2 H2"), 3, 1)
    assert it.tool_length == pytest.approx(35.4) and it.tlo_mode == "G43.2"
    it.execute(scan_line("G20 G43.1 Z1"), 4, 1)
    assert it.tool_length == 25.4 and it.tlo_mode == "G43.1"
    it.execute(scan_line("G49"), 5, 1)
    assert it.tool_length == 0.0


def test_m6_and_m61_change_the_length_when_g43_is_in_force(table):
    """Issue 11: with G43 in force a tool change takes the new tool's length (LinuxCNC keeps
    the old offset until the next G43). G43.1 (dynamic) is kept."""
    it = interp("T1 M6\nG43\nT2 M6", table)
    assert (it.tool, it.tool_length) == (2, 10.0)
    it.execute(scan_line("M61 Q3"), 4, 1)
    assert (it.tool, it.tool_length) == (3, 50.0)
    it.execute(scan_line("G43.1 Z7\nT1 M6".splitlines()[0]), 5, 1)
    it.execute(scan_line("T1 M6"), 6, 1)
    assert (it.tool, it.tool_length) == (1, 7.0)


def test_tool_parameters_are_live(table):
    it = interp("T1 M6 G43", table)
    g = it.params.get
    assert (g(5400), g(5403), g(5410)) == (1.0, 25.4, 6.35)
    it.execute(scan_line("G20"), 2, 1)
    assert g(5403) == pytest.approx(1.0) and g(5410) == pytest.approx(0.25)


def test_without_a_table_lengths_are_zero_with_a_note():
    it = interp("T4 M6\nG0 Z2\nG43 H4\nG0 Z1")
    assert it.tool == 4 and it.tool_length == 0.0
    assert it.messages == [(3, "tool 4: no tool table given (--tool-table), tool lengths are 0")]


def test_g10_l1_l10_l11(table):
    it = interp("G10 L1 P2 Z12 R2\nT2 M6 G43", table)
    assert it.tools[2].length_mm == 12.0 and it.tools[2].diameter_mm == 4.0
    assert it.tool_length == 12.0
    # L10: the length such that the current point is at Z = 0 (the controlled point stays)
    it.execute(scan_line("G0 Z100"), 3, 1)
    c = it.pose.G
    it.execute(scan_line("G10 L10 P2 Z0"), 4, 1)
    assert it.tools[2].length_mm == pytest.approx(-c[2])
    it.execute(scan_line("G43 H2"), 5, 1)
    assert it.params.get(5422) == pytest.approx(0.0, abs=1e-12) and it.pose.G == c
    it.execute(scan_line("G10 L2 P9 Z10"), 6, 1)
    it.execute(scan_line("G10 L11 P2 Z0"), 7, 1)
    assert it.tools[2].length_mm == pytest.approx(10.0 - c[2])


@pytest.mark.parametrize("text, fragment", [
    ("T5", "requested tool 5 not found in the tool table"),
    ("G43 H7", "requested tool 7 not found in the tool table"),
    ("T9 M6 G43", "tool 9 has X/Y/A/B/C/U/V/W offsets"),
    ("G43.1 X1 Z2", "G43.1 X: only a length (Z) offset"),
    ("G43.2", "H word missing with G43.2"),
    ("M61", "Q word missing with M61"),
    ("M61 Q1.5", "Q word must be a non-negative integer"),
    ("G1 X1 H2 F10", "H word with no G43 or G43.2 to use it"),
    ("G10 L1 Z3", "P word missing with G10 L1"),
    ("G10 L1 P0 Z3", "tool 0 is no tool"),
])
def test_tool_errors(table, text, fragment):
    assert fragment in err(text, table).message


def test_cutter_comp_without_a_tool_table_says_which_option_gives_one(table):
    """G41 D4 needs tool 4's diameter: without --tool-table the error names the option; with a
    table that lacks the tool, only the missing tool."""
    text = "G21 G17 G90\nG0 X0 Y0 Z100\nG41 D4\nG1 X10 F300\nM2\n"
    e = err(text)
    assert "tool 4 not found in the tool table" in e.message and "--tool-table" in e.message
    e = err(text, table)
    assert "tool 4 not found in the tool table" in e.message and "--tool-table" not in e.message


@needs_rs274
def test_tool_length_offsets_match_rs274(tmp_path):
    """Tip positions (rs274 prints program coordinates, the tool offset apart) after G43 H,
    G43.1, G43.2, G49 and G10 L1, each followed by an absolute move (the oracle's tools:
    tool k is 0.1·k in long)."""
    bs = against_rs274("""G21 G90
G0 X0 Y0 Z0
T1 M6
G43
G0 Z10
G1 X5 F300
T3 M6
G43 H3
G1 Z5 X1
G43.2 H2
G1 Z4
G43.1 Z7
G1 X2 Z3
G49
G1 X3 Z2
G10 L1 P5 Z12
T5 M6
G43 H5
G1 Z1
G20
G43.1 Z1
G1 X1 Z1
G21
G49
G1 Z0.5
M2
""", tmp_path, 9)
    assert [round(b.tool_length_mm, 6) for b in bs] == [
        2.54, 2.54, 7.62, 12.7, 7.0, 0.0, 12.0, 25.4, 0.0]


def test_cli_tool_table_option(tmp_path, capsys, table):
    import json

    from tiarapost.cli import main

    prog = tmp_path / "t.ngc"
    prog.write_text("G0 X0 Y0 Z2000\nT1 M6 G43\nG0 Z2050\nM2\n")
    assert main(["parse", str(prog), "--json", "--tool-table", table]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["blocks"][-1]["end"]["G"] == [0.0, 0.0, pytest.approx(2050 - 25.4)]
    assert main(["parse", str(prog), "--tool-table", str(tmp_path / "none.tbl")]) == 2
    assert "none.tbl: cannot read" in capsys.readouterr().err


def test_m6_stops_the_spindle_and_g10_l1_without_a_table():
    it = interp("S1000 M3\nT2 M6")
    assert it.spindle == "off" and it.tool == 2
    bs = run("S1000 M3 T1 M6\nG1 X1 F60")           # M6 runs before M3 on one line
    assert bs[0].spindle == "cw"
    it = interp("G10 L1 P2 Z5\nT1 M6 G43\nT2 M6")     # no table: other tools still length 0
    assert it.tool_length == 5.0 and it.tools[2].length_mm == 5.0


_c = st.floats(-200, 200, allow_nan=False).map(lambda f: f"{f:.3f}")


@hsettings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_c, _c, _c, st.floats(-20, 20).map(lambda f: f"{f:.2f}")),
                min_size=1, max_size=6), st.sampled_from(["0", "12.5", "-3"]))
def test_fast_rows_and_the_general_move_agree_under_a_tool_length(moves, length):
    """Rows of X Y Z A (the batched fast path) and the same moves with G1 on each line (the
    general move) give equal blocks with a tool length offset in force."""
    head = f"G21 G43.1 Z{length} F600\n"
    plain = head + "\n".join(f"G1 X{x} Y{y} Z{z} A{a}" if k == 0 else f"X{x} Y{y} Z{z} A{a}"
                             for k, (x, y, z, a) in enumerate(moves))
    with_g1 = head + "\n".join(f"G1 X{x} Y{y} Z{z} A{a}" for x, y, z, a in moves)
    s = settings()
    a = parse_program(plain, s).blocks
    b = parse_program(with_g1, s).blocks
    assert [(x.start, x.end, x.tool_length_mm) for x in a] == \
        [(y.start, y.end, y.tool_length_mm) for y in b]
