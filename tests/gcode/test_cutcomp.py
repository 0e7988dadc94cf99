"""Cutter radius compensation (tiarapost.gcode.cutcomp) against LinuxCNC's rs274."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from tiarapost.gcode.arcs import arc_centre
from tiarapost.gcode.codes import LineError
from tiarapost.gcode.cutcomp import CompMove, CutterComp, find_turn

from .rs274_canon import canon, needs_rs274

_WORD = re.compile(r"([A-Z])\s*([-+]?[0-9.]+)")
TOOLS_INCH = {1: 0.25, 2: 0.5, 3: 0.0625, 4: 0.125}
"""Tool table diameters (rs274 reads the table in inches)."""


def drive(text, tools=TOOLS_INCH):
    """A minimal G17/G20 driver of the compensation (G0 G1 G2 G3 G40 G41 G42 G41.1 G42.1 D,
    X Y Z I J R, absolute): the compensated moves as (kind, end, centre, ccw)."""
    pos = (0.0, 0.0, 0.0)
    comp = CutterComp(pos)
    motion, out = None, []
    for raw in text.upper().splitlines():
        words = _WORD.findall(raw)
        vals = {k: float(v) for k, v in words if k not in "GMFNT"}
        gs = ["G" + v.rstrip("0").rstrip(".") if "." in v else "G" + str(int(float(v)))
              for k, v in words if k == "G"]
        for g in gs:
            if g == "G40":
                out += comp.off()
            elif g in ("G41", "G42", "G41.1", "G42.1"):
                comp.on(g, vals.pop("D", None), pos, lambda n: tools.get(n), 0)
            elif g in ("G0", "G1", "G2", "G3"):
                motion = g
        axes = {k: v for k, v in vals.items() if k in "XYZ"}
        if not axes or motion is None:
            continue
        end = tuple(axes.get(k, pos[i]) for i, k in enumerate("XYZ"))
        if motion in ("G0", "G1"):
            out += comp.straight("rapid" if motion == "G0" else "feed", end)
        else:
            start = comp.programmed if comp.active else pos
            if "R" in vals:
                c = arc_centre("G17", motion == "G3", start, end, None, vals["R"], True)
            else:
                c = arc_centre("G17", motion == "G3", start, end,
                               (start[0] + vals.get("I", 0.0), start[1] + vals.get("J", 0.0)),
                               None, True)
            out += comp.arc(motion == "G3", end, (c[0], c[1]))
        pos = end
    out += comp.flush()
    return out


def _ours(moves):
    res = []
    for m in moves:
        if m.kind == "arc":
            res.append(("arc", m.end[:2] + m.centre + (1 if m.ccw else -1, m.end[2])))
        else:
            res.append((m.kind, m.end))
    return res


def _theirs(moves):
    res = []
    for kind, v in moves:
        if kind == "arc":
            res.append(("arc", (v[0], v[1], v[2], v[3], int(v[4]), v[5])))
        else:
            res.append((kind, v))
    return res


def _rs274(text, tmp_path):
    """rs274's moves (kind, values) with our tool table, and its error message or None."""
    tbl = tmp_path / "tool.tbl"
    tbl.write_text("".join(f"T{n} P{n} D{d} ;\n" for n, d in TOOLS_INCH.items()))
    moves, _, error = canon(text + "\nM2\n", tmp_path, tool_table=tbl)
    return moves, error


PROGRAMS = {
    "square_left": "G20 F30\nG0 X-0.5 Y-0.5 Z0\nG41 D1\nG1 X0 Y0\nY1\nX1\nY0\nX0\nG40\n"
                   "G0 X-0.5 Y-0.5",
    "square_right": "G20 F30\nG0 X-0.5 Y-0.5 Z0\nG42 D2\nG1 X0 Y0\nY1\nX1\nY0\nX0\nG40\n"
                    "G0 X-0.5",
    "arcs": "G20 F30\nG0 X-0.2 Y-0.2 Z0\nG42.1 D0.25\nG1 X0 Y0\nG1 Y1\nG3 R0.25 X-0.25 Y1.25\n"
            "G1 X-0.5\nG2 R0.25 X-0.75 Y1.5\nG1 Y1.75\nG40\nG0 X0.2 Y-0.2 Z0\nG41.1 D0.25\n"
            "G1 X0 Y0\nG1 Y1\nG3 R0.25 X-0.25 Y1.25\nG1 X-0.5\nG2 R0.25 X-0.75 Y1.5\n"
            "G1 Y1.75\nG40",
    "ijk_arcs": "G20 F30\nG0 X-1 Y0 Z0\nG41 D3\nG1 X0 Y0\nG2 X1 Y0 I0.5 J0\n"
                "G3 X2 Y0 I0.5 J0\nG1 X2 Y-1\nG2 X1 Y-1 I-0.5 J0\nG1 X0 Y-1\nG40\nG0 X-1 Y-2",
    "z_moves_in_corner": "G20 F30\nG0 X-0.5 Y-0.5 Z0\nG41.1 D0.25\nG1 X0 Y0\nY1\nZ-0.1\nZ0\nX1\n"
                         "Y0\nG40\nG0 X2",
    "dynamic_g41_1": "G20 F30\nG0 X-1 Y-1 Z0\nG41.1 D0.3\nG1 X0 Y0\nX1 Y0.5\nX2 Y0\nX1 Y-1\n"
                     "G40\nG0 X-1 Y-1",
    "rapid_corner": "G20 F30\nG0 X-1 Y-1 Z0\nG41.1 D0.25\nG0 X0 Y0\nG0 Y1\nG1 X1\nG40\nG0 X3",
    "entry_arc": "G20 F30\nG0 X0 Y-2 Z0\nG42.1 D0.25\nG3 X1 Y-1 I0 J1\nG1 Y1\nX0\nG40\nG0 Y3",
    "outside_circle": "G20 F30\nG0 X-2 Y0 Z0\nG41.1 D0.5\nG1 X-1 Y0\nG2 X-1 Y0 I1 J0\nG1 X-1 Y1\n"
                      "G40\nG0 X-2",
    "concave_arc_line": "G20 F30\nG0 X0 Y-1 Z0\nG41.1 D0.25\nG1 X0 Y0\nG3 X1 Y1 I1 J0\nG1 X1 Y3\n"
                        "G2 X2 Y4 I1 J0\nG1 X4 Y4\nG40\nG0 X5",
}


@needs_rs274
@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_matches_rs274(name, tmp_path):
    text = PROGRAMS[name]
    ref, error = _rs274(text, tmp_path)
    assert error is None, error
    ours = _ours(drive(text))
    ref = _theirs(ref)
    assert [k for k, _ in ours] == [k for k, _ in ref], (ours, ref)
    for (k, a), (_, b) in zip(ours, ref):
        assert max(abs(x - y) for x, y in zip(a, b)) < 2e-4, (k, a, b)


ERRORS = [
    ("G41.1 D0.25\nG1 X-0.9 Y0", "entry move is not greater than the tool radius"),
    ("G41.1 D0.25\nG1 X1 Y0\nG41 D1", "already on"),
    ("G41.1 D0.25\nG1 X1 Y0\nG40\nG2 X2 Y0 R0.5", "must be straight"),
    ("G41.1 D0.5\nG1 X0 Y0\nG1 X0 Y1\nG1 X-0.1 Y1\nG1 X-0.1 Y0",
     "straight feed in concave corner cannot be reached by the tool without gouging"),
    ("G42.1 D0.5\nG1 X1 Y0\nG2 X1.2 Y-0.2 I0 J-0.2", "tool radius not less than arc radius"),
    ("G41.1\nG1 X1 Y0", "with no D word"),
    ("G41 D9\nG1 X1 Y0", "not found in the tool table"),
]


@pytest.mark.parametrize("text,message", ERRORS)
def test_errors(text, message):
    with pytest.raises(LineError) as exc:
        drive("G20 F30\nG0 X-1 Y0 Z0\n" + text)
    assert message.lower() in exc.value.message.lower()


@needs_rs274
@pytest.mark.parametrize("text,message", ERRORS[:6])
def test_rs274_rejects_the_same(text, message, tmp_path):
    _, error = _rs274("G20 F30\nG0 X-1 Y0 Z0\n" + text, tmp_path)
    assert error is not None


def test_tool_table_diameter_is_the_d_tool():
    assert drive(PROGRAMS["square_left"].replace("G41 D1", "G41.1 D0.25")) == \
        drive(PROGRAMS["square_left"])


def test_negative_diameter_swaps_sides_and_zero_radius_passes_through():
    a = drive("G20\nG0 X-1 Y0\nG41.1 D-0.5\nG1 X0 Y0\nX1\nG40")
    b = drive("G20\nG0 X-1 Y0\nG42.1 D0.5\nG1 X0 Y0\nX1\nG40")
    assert a == b
    c = drive("G20\nG0 X-1 Y0\nG41.1 D0\nG1 X0 Y0\nX1\nG40")
    assert [m.end for m in c] == [(-1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)]


def test_dwell_keeps_its_place_and_follows_the_corner():
    comp = CutterComp((0.0, -5.0, 0.0))
    comp.on("G41.1", 2.0, (0.0, -5.0, 0.0), lambda n: None, 0)
    out = comp.straight("feed", (0.0, 0.0, 0.0), "a")
    out += comp.other("dwell", "d")
    out += comp.straight("feed", (-5.0, 0.0, 0.0), "b")   # concave: the entry end moves back
    out += comp.off()
    assert [m.kind for m in out] == ["feed", "dwell", "feed"]
    assert out[0].end == pytest.approx((-1.0, -1.0, 0.0))
    assert out[1].end == out[0].end


def test_find_turn():
    assert find_turn(1, 0, 0, 0, 1, 0, 1) == pytest.approx(math.pi / 2)
    assert find_turn(1, 0, 0, 0, -1, 0, 1) == pytest.approx(-3 * math.pi / 2)
    assert find_turn(1, 0, 0, 0, 1, 1, 0) == pytest.approx(2 * math.pi)


def test_moves_are_compmoves():
    out = drive(PROGRAMS["square_left"])
    assert all(isinstance(m, CompMove) for m in out)


# -- through the interpreter (parse_program) ---------------------------------------------------

def _blocks(text, tmp_path):
    from tiarapost.gcode import GcodeSettings, parse_program

    tbl = tmp_path / "tool-mm.tbl"
    tbl.write_text("".join(f"T{n} P{n} D{d * 25.4} ;\n" for n, d in TOOLS_INCH.items()))
    s = GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={},
                      tool_table=str(tbl))
    return parse_program(text + "\nM2\n", s).blocks


def _match(blocks, ref, tol_in=2e-4):
    """rs274's moves (inches) against the blocks: a line = the next block, an arc = the run of
    chords on its circle up to its end."""
    ours = [(b.kind, np.asarray(b.end.G) / 25.4) for b in blocks if b.kind != "dwell"]
    j = 0
    for kind, v in ref:
        if kind == "arc":
            end = np.array([v[0], v[1], v[5]])
            centre = np.array(v[2:4])
            radius = np.hypot(*(end[:2] - centre))
            while True:
                k, p = ours[j]
                assert k == "arc", (j, k, v)
                assert abs(np.hypot(*(p[:2] - centre)) - radius) < tol_in + 0.001 / 25.4
                j += 1
                if np.max(np.abs(p - end)) < tol_in:
                    break
        else:
            k, p = ours[j]
            assert k == ("rapid" if kind == "rapid" else "linear"), (j, k, kind)
            assert np.max(np.abs(p - np.asarray(v))) < tol_in, (j, p, v)
            j += 1
    assert j == len(ours)


@needs_rs274
@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_interpreter_matches_rs274(name, tmp_path):
    ref, error = _rs274(PROGRAMS[name], tmp_path)
    assert error is None
    _match(_blocks(PROGRAMS[name], tmp_path), ref)


@needs_rs274
@pytest.mark.parametrize("name", ["comp.ngc", "comp-g1.ngc"])
def test_linuxcnc_sample_programs(name, tmp_path):
    """LinuxCNC's own cutter-compensation samples (G17 part: up to the G18 half)."""
    import pathlib

    path = pathlib.Path("/usr/share/linuxcnc/ncfiles") / name
    if not path.exists():
        pytest.skip(f"{path} not installed")
    text = path.read_text()
    text = text.split("g20 g64 g18")[0].replace("%", "")
    text = "\n".join(line for line in text.splitlines() if not line.lower().startswith("m2"))
    ref, error = _rs274(text, tmp_path)
    assert error is None
    _match(_blocks(text, tmp_path), ref)


def test_interpreter_errors(tmp_path):
    from tiarapost.errors import ProgramErrors

    cases = [("G20 F30\nG0 X-1 Y0\nG41.1 D0.25\nG1 X0 Y0\nG18", "cannot change planes"),
             ("G20 F30\nG0 X-1 Y0\nG41.1 D0.25\nG1 X0 Y0\nG81 X1 Z-1 R1", "canned cycles"),
             ("G20 F30\nG0 X-1 Y0\nG41.1 D0.25\nG1 X0 Y0\nT1 M6", "cannot change tools"),
             ("G20 F30\nG0 X-1 Y0\nG41.1 D0.25\nG1 X0 Y0\nG28", "G28 or G30"),
             ("G20 F30\nG19 G41.1 D0.25", "allowed only in XY, XZ planes"),
             ("G20 F30\nG0 X-1 Y0\nG41 D7\nG1 X0 Y0", "tool 7 not found")]
    for text, message in cases:
        with pytest.raises(ProgramErrors) as exc:
            _blocks(text, tmp_path)
        assert message.lower() in exc.value.errors[0].message.lower(), (text, exc.value)


@needs_rs274
def test_rs274_refuses_compensation_in_the_yz_plane(tmp_path):
    """G19: LinuxCNC's "Cutter radius compensation allowed only in XY, XZ planes" (G18 runs:
    tests/gcode/ngc/cutter_comp_g18.ngc and LinuxCNC's comp.ngc in the file oracle)."""
    _, error = _rs274("G20 F30\nG19 G0 Y-1 Z0\nG41.1 D0.25\nG1 Y0 Z0", tmp_path)
    assert error is not None and "only in XY, XZ planes" in error


def test_xz_plane_is_the_xy_algorithm_in_z_x(tmp_path):
    """G18 compensates in (Z, X) with Y as the normal, as LinuxCNC's comp_get_current: the
    G17 program with X→Z, Y→X, Z→Y gives the same moves, permuted."""
    xy = "G20 F30\nG17 G0 X-0.5 Y-0.5 Z0\nG41 D1\nG1 X0 Y0\nY1\nG3 X-0.25 Y1.25 R0.25\nG1 X-1\n" \
         "G40\nG0 X-2"
    xz = xy.replace("G17", "G18").replace("Z", "y").replace("X", "z").replace("Y", "x") \
        .upper().replace("G18 G0", "G18\nG0")
    a, b = _blocks(xy, tmp_path), _blocks(xz, tmp_path)
    assert len(a) == len(b) > 10
    for p, q in zip(a, b):
        assert q.kind == p.kind
        assert q.end.G == pytest.approx((p.end.G[1], p.end.G[2], p.end.G[0]), abs=1e-9)


def test_waiting_moves_are_issued_at_the_end_of_a_file_without_m2(tmp_path):
    from tiarapost.gcode import GcodeSettings, iter_blocks, parse_program

    text = "G20 F30\nG0 X-1 Y0 Z0\nG41.1 D0.25\nG1 X0 Y0\nG1 X1\nG1 Y1\n"
    s = GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={})
    with_m2 = parse_program(text + "M2\n", s).blocks
    without = parse_program(text, s).blocks
    streamed = list(iter_blocks(text.splitlines(), s))
    assert [b.end for b in without] == [b.end for b in with_m2] == [b.end for b in streamed]
    assert without[-1].end.G[1] == pytest.approx(25.4)      # the last move (Y1) is there
