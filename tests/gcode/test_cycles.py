"""Canned cycles (tiarapost.gcode.cycles) against LinuxCNC's rs274."""
from __future__ import annotations

import re

import pytest

from tiarapost.gcode.codes import LineError
from tiarapost.gcode.cycles import CYCLES, CycleContext, CycleState, run_cycle
from tiarapost.gcode.moves import Move

from .rs274_canon import canon, needs_rs274

_WORD = re.compile(r"([A-Z])\s*([-+]?[0-9.]+)")


def drive(text):
    """A minimal driver of the cycle module: G0 moves, G17–G19, G20/G21, G90/G91, G98/G99,
    F, M3/M4/M5, G80 and the cycles; returns the moves as (kind, end) in program units."""
    pos, ctx, state, motion = (0.0, 0.0, 0.0), CycleContext((0.0, 0.0, 0.0)), CycleState(), None
    out = []
    for line in text.upper().splitlines():
        words = _WORD.findall(line)
        gs = [v for k, v in words if k == "G"]
        ms = [v for k, v in words if k == "M"]
        vals = {k: float(v) for k, v in words if k not in "GMNS"}
        f = vals.pop("F", None)
        if f is not None:
            ctx = CycleContext(pos, ctx.plane, ctx.absolute, ctx.retract_r, ctx.unit, ctx.offset,
                               ctx.spindle, f / 60.0)
        for m in ms:
            if m in ("3", "4", "5"):
                ctx = _with(ctx, spindle={"3": "cw", "4": "ccw", "5": "off"}[m])
        for g in gs:
            code = "G" + g
            if code in ("G17", "G18", "G19"):
                ctx = _with(ctx, plane=code)
            elif code in ("G20", "G21"):
                ctx = _with(ctx, unit=25.4 if code == "G20" else 1.0)
            elif code in ("G90", "G91"):
                ctx = _with(ctx, absolute=code == "G90")
            elif code in ("G98", "G99"):
                ctx = _with(ctx, retract_r=code == "G99")
            elif code in ("G0", "G80") or code in CYCLES or code == "G88":
                motion = code
        if motion in ("G0", "G80"):
            state = state.cleared()
            if motion == "G0" and vals:
                p = list(pos)
                for k, v in vals.items():
                    i = "XYZ".index(k)
                    p[i] = v * ctx.unit if ctx.absolute else p[i] + v * ctx.unit
                pos = tuple(p)
                out.append(("rapid", pos))
        elif motion is not None and (vals or any(("G" + g) == motion for g in gs)):
            moves, state = run_cycle(motion, vals, _with(ctx, pos=pos), state)
            for mv in moves:
                out.append((mv.kind, mv.end if mv.kind != "dwell" else (mv.dwell_s, 0.0, 0.0)))
                if mv.kind != "dwell":
                    pos = mv.end
    return [(k, tuple(c / ctx.unit if k != "dwell" else c for c in p)) for k, p in out]


def _with(ctx, **kw):
    d = {f: getattr(ctx, f) for f in ctx.__dataclass_fields__}
    d.update(kw)
    return CycleContext(**d)


def _motion(moves):
    """Drop zero-length moves and zero dwells (tiarapost makes no block of them)."""
    out, here = [], None
    for kind, p in moves:
        if kind == "dwell" and p[0] == 0.0:
            continue
        if kind in ("rapid", "feed") and here is not None and \
                max(abs(a - b) for a, b in zip(p, here)) < 1e-9:
            continue
        out.append((kind, p))
        if kind != "dwell":
            here = p
    return out


PROGRAMS = {
    "g81_g98_g99": "G21 G17 G90 F100\nG0 X0 Y0 Z10\nG98 G81 X1 Y2 Z-3 R2\nX5\nG99 X7 Y1\n"
                   "Y3 R3\nG80\n",
    "g83_pecks": "G21 F100\nG0 X0 Y0 Z10\nG98 G83 X1 Y1 Z-2 R1 Q1\nG99 G83 X10 Y10 Z-5 R1 Q1.5\n"
                 "X12\n",
    "g73_inch": "G20 F100\nG0 X0 Y0 Z1\nG99 G73 X1 Y1 Z-0.2 R0.1 Q0.1\nG98 X2 Q0.07\n",
    "g91_repeats": "G21 F100\nG0 X0 Y0 Z1\nG91 G81 X2 Y0 Z-3 R2 L2\nG90 G0 Z20\n"
                   "G91 G81 X2 Z-3 R-8 L3\nY1.5\n",
    "g91_after_g99": "G21 F100\nG0 X0 Y0 Z10\nG99 G81 X10 Y10 Z-5 R1\nG91 G81 X2 Y0 Z-3 R-8\n",
    "below_r": "G21 F100\nG0 X0 Y0 Z-1\nG98 G81 X1 Y1 Z-3 R2\nG81 X4 R4\n",
    "initial_level": "G21 F100\nG0 X0 Y0 Z10\nG99 G81 X1 Y1 Z-2 R1\nX2 R3\nG98 X3 R2\nG0 X0\n"
                     "G81 X4 Z-1 R2\n",
    "g82_g85_g89": "G21 F100\nG0 X0 Y0 Z10\nG98 G82 X1 Y1 Z-2 R1 P2\nG89 X3 Z-3 P1 R2\n"
                   "G99 G85 X5 Z-4 R1\nG98 X6\n",
    "g84_g86_g87": "G21 F100 S100 M3\nG0 X0 Y0 Z10\nG98 G84 X1 Y1 Z-2 R1\nG86 X2 Z-2 P0.5 R1\n"
                   "G87 X1 Y1 Z-2 R1 I0.5 J0.2 K-1\nG91 G87 X1 Y1 Z-3 R-9 I0.5 J0.2 K1\n",
    "g74": "G21 F100 S100 M4\nG0 X0 Y0 Z10\nG99 G74 X1 Y1 Z-2 R1\n",
    "g18_g19": "G21 F100 G18\nG0 X0 Y10 Z0\nG98 G81 X1 Z2 Y-2 R1\nG91 G81 X1 Z1 Y-2 R-1 L2\n"
               "G90 G19 G0 X10 Y0 Z0\nG99 G81 Y1 Z2 X-2 R1\nG83 Y3 X-4 R1 Q1.5\n",
    "g87_planes": "G21 F100 S100 M3 G18\nG0 X0 Y10 Z0\nG98 G87 X1 Z1 Y-2 R1 I0.5 J-1 K0.2\n"
                  "G19 G0 X10 Y0 Z0\nG98 G87 Y1 Z1 X-2 R1 I-1 J0.5 K0.2\n",
}


@needs_rs274
@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_matches_rs274(name, tmp_path):
    text = PROGRAMS[name]
    ref, _, error = canon(text + "M2\n", tmp_path)
    assert error is None, error
    ours = _motion(drive(text))
    ref = _motion(ref)
    assert [k for k, _ in ours] == [k for k, _ in ref]
    for (k, a), (_, b) in zip(ours, ref):
        assert max(abs(x - y) for x, y in zip(a, b)) < 1e-4, (k, a, b)


ERRORS = [
    ("G81 X1 R1", "Z value unspecified in xy plane canned cycle"),
    ("G81 X1 Z1", "R clearance plane unspecified"),
    ("G81 X1 Z2 R1", "R less than Z in canned cycle in xy plane"),
    ("G82 X1 Z-1 R1", "dwell time P word missing with G82"),
    ("G83 X1 Z-1 R1", "Q word missing with G83"),
    ("G73 X1 Z-1 R1 Q-2", "negative or zero Q value used"),
    ("G81 X1 Z-1 R1 L0", "cannot do zero repeats"),
    ("G81 X1 Z-1 R1 L-1", "negative L word used"),
    ("G81 X1 Z-1 R1 L1.5", "non-integer value for integer"),
    ("G87 X1 Z-1 R1 I1 J1", "K word missing with G87"),
    ("M5 G86 X1 Z-1 R1 P1", "spindle not turning in G86"),
    ("M4 G84 X1 Z-1 R1", "spindle turning counterclockwise in G84"),
    ("G74 X1 Z-1 R1", "spindle turning clockwise in G74"),
    ("G81 X1 Z-1 R1 Q1", "Q word with no canned cycle that uses it"),
    ("G85 X1 Z-1 R1 P1", "P word with no canned cycle that uses it"),
]


@pytest.mark.parametrize("line,message", ERRORS)
def test_errors(line, message):
    with pytest.raises(LineError) as exc:
        drive("G21 F100 S100 M3\nG0 X0 Y0 Z10\n" + line)
    assert message.lower() in exc.value.message.lower()


@needs_rs274
@pytest.mark.parametrize("line,message", ERRORS[:13])
def test_rs274_rejects_the_same(line, message, tmp_path):
    _, _, error = canon("G21 F100 S100 M3\nG0 X0 Y0 Z10\n" + line + "\nM2\n", tmp_path)
    assert error is not None


def test_refusals():
    ctx = CycleContext((0.0, 0.0, 10.0), feed_mm_s=1.0, spindle="cw")
    with pytest.raises(LineError, match="G88"):
        run_cycle("G88", {"Z": -1, "R": 1, "P": 1}, ctx, CycleState())
    with pytest.raises(LineError, match="inverse time"):
        run_cycle("G81", {"Z": -1, "R": 1}, _with(ctx, inverse_time=True), CycleState())
    with pytest.raises(LineError, match="cutter compensation"):
        run_cycle("G81", {"Z": -1, "R": 1}, _with(ctx, cutter_comp=True), CycleState())
    with pytest.raises(LineError, match="zero feed"):
        run_cycle("G81", {"Z": -1, "R": 1}, _with(ctx, feed_mm_s=0.0), CycleState())
    with pytest.raises(LineError, match="rotary"):
        run_cycle("G81", {"Z": -1, "R": 1, "A": 5}, ctx, CycleState())


def test_offsets_and_units_map_to_frame_b():
    """Work offset and inch units: the same moves, translated and scaled."""
    ctx = CycleContext((25.4 + 100.0, 200.0, 2000.0 + 254.0), unit=25.4,
                       offset=(100.0, 200.0, 2000.0), feed_mm_s=1.0, retract_r=False)
    moves, state = run_cycle("G81", {"X": 2, "Y": 1, "Z": -1, "R": 0.5}, ctx, CycleState())
    assert moves == [Move("rapid", (100.0 + 50.8, 225.4, 2254.0)),
                     Move("rapid", (150.8, 225.4, 2000.0 + 12.7)),
                     Move("feed", (150.8, 225.4, 2000.0 - 25.4)),
                     Move("rapid", (150.8, 225.4, 2254.0))]
    assert state.initial_mm == 2254.0 and state.motion == "G81"


def test_spindle_states_of_g84_and_g86():
    ctx = CycleContext((0.0, 0.0, 10.0), feed_mm_s=1.0, spindle="cw")
    moves, _ = run_cycle("G84", {"Z": -1, "R": 1}, ctx, CycleState(p=0.5))
    assert [(m.kind, m.spindle) for m in moves[-3:]] == [("feed", None), ("dwell", "ccw"),
                                                         ("feed", "ccw")]
    moves, _ = run_cycle("G86", {"Z": -1, "R": 1, "P": 0.25}, ctx, CycleState())
    assert [(m.kind, m.spindle, m.dwell_s) for m in moves[-3:]] == [
        ("feed", None, 0.0), ("dwell", None, 0.25), ("rapid", "off", 0.0)]


# -- through the interpreter (parse_program) ---------------------------------------------------

def _blocks(text, **kw):
    from tiarapost.gcode import GcodeSettings, parse_program

    s = GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={}, **kw)
    return parse_program(text, s).blocks


@needs_rs274
@pytest.mark.parametrize("name", sorted(PROGRAMS))
def test_interpreter_matches_rs274(name, tmp_path):
    """The wired interpreter: block end points (mm) = rs274's moves, dwells included."""
    text = PROGRAMS[name]
    ref, _, error = canon(text + "M2\n", tmp_path)
    assert error is None
    unit = 25.4 if "G20" in text else 1.0
    ours = [("dwell", (b.dwell_s, 0.0, 0.0)) if b.kind == "dwell" else
            ("rapid" if b.kind == "rapid" else "feed", tuple(v / unit for v in b.end.G))
            for b in _blocks(text + "M2\n")]
    ref = _motion(ref)
    assert [k for k, _ in ours] == [k for k, _ in ref]
    for (k, a), (_, b) in zip(ours, ref):
        assert max(abs(x - y) for x, y in zip(a, b)) < 1e-4, (k, a, b)


def test_interpreter_cycle_blocks_are_exact_stop_and_carry_the_spindle():
    blocks = _blocks("G21 F600 S1000 M3 G64 P0.1\nG0 X0 Y0 Z10\nG98 G86 X1 Y1 Z-2 R1 P0.5\n"
                     "G80\nG1 X5\nM2\n")
    cycle = [b for b in blocks if b.line == 3]
    assert {b.blend for b in cycle} == {"exact"}
    assert [(b.kind, b.spindle) for b in cycle][-3:] == [("linear", "cw"), ("dwell", "cw"),
                                                         ("rapid", "off")]
    assert blocks[-1].blend == "blended" and blocks[-1].spindle == "cw"


def test_interpreter_reports_cycle_errors_at_the_line():
    from tiarapost.errors import ProgramErrors
    from tiarapost.gcode import GcodeSettings, parse_program

    with pytest.raises(ProgramErrors) as exc:
        parse_program("G21 F100\nG0 Z10\nG81 X1 Z-1\nM2\n", GcodeSettings())
    err = exc.value.errors[0]
    assert err.line == 3 and "R clearance plane unspecified" in err.message
    with pytest.raises(ProgramErrors) as exc:
        parse_program("G21 F100 S100 M3\nG0 Z10\nG88 X1 Z-1 R1 P1\nM2\n", GcodeSettings())
    assert "G88" in exc.value.errors[0].message
