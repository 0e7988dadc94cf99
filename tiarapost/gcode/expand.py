"""The interpreter's side of the codes that expand into several moves or change how moves are
made: canned cycles (cycles.py), splines (splines.py), cutter radius compensation
(cutcomp.py) and the feed modes G93/G94 (feedmode.py). Functions over the interpreter ``it``
(as modal.py, offsets.py and tools.py), called from :meth:`Interpreter.execute`.

State added to the interpreter: ``cycle`` (:class:`CycleState`), ``spline``
(:class:`SplineState`), ``comp`` (:class:`CutterComp`), ``comp_emitted`` (tip and tilts of
the last compensated move issued), ``feed_mode`` (``"G93"``/``"G94"``), ``f_line`` (the line
of the last F word, for G93), ``retract_r`` (G99) and ``ext`` (G93 or cutter compensation
in force: the fast paths are off).
"""
from __future__ import annotations

import math

from . import feedmode
from .arcs import PLANES, linearise
from .codes import LineError
from .cutcomp import CutterComp
from .cycles import CYCLES, REFUSED as CYCLES_REFUSED, CycleContext, CycleState, run_cycle
from .splines import SplineContext, SplineState, g5, g5_1, g5_2, g5_3

CYCLE_CODES = frozenset(CYCLES) | frozenset(CYCLES_REFUSED)
SPLINE_CODES = frozenset(("G5", "G5.1", "G5.2", "G5.3"))
MOTIONS = CYCLE_CODES | SPLINE_CODES
"""Motion codes dispatched here (the others: the interpreter, through the compensation when
it is on)."""
_CYCLE_WORDS = frozenset("XYZABRLPQIJK@^")
_SPLINE_WORDS = frozenset("XYZABCIJPQL")
_ARCS = ("G2", "G3")
_AXES = frozenset("XYZAB")
_ARC_AXES = frozenset("XYZABIJK")
_CYCLE_AXES = frozenset("XYZ@^")
_COMP_REFUSED = {
    "plane": "cannot change planes with cutter radius compensation on",
    "coordinate system": "cannot change coordinate systems with cutter radius compensation on",
    "tool length offset": "cannot change tool offset with cutter radius compensation on",
}
_COMP_NONMODAL = {"G28": "cannot use G28 or G30 with cutter radius compensation on",
                  "G30": "cannot use G28 or G30 with cutter radius compensation on",
                  "G53": "cannot use G53 with cutter radius compensation on",
                  "G92": "cannot change axis offsets with cutter radius compensation on",
                  "G52": "cannot change axis offsets with cutter radius compensation on",
                  "G92.1": "cannot change axis offsets with cutter radius compensation on",
                  "G92.2": "cannot change axis offsets with cutter radius compensation on",
                  "G92.3": "cannot change axis offsets with cutter radius compensation on"}


def init(it) -> None:
    """The state at program start: no cycle, no open NURBS block, compensation off, G94,
    G99 (LinuxCNC's interpreter default)."""
    it.cycle = CycleState()
    it.spline = SplineState()
    it.comp = CutterComp(it.pos)
    it.comp_emitted = (it.pos, it.a, it.b)
    it.feed_mode = "G94"
    it.f_line = -1
    it.retract_r = True
    it.ext = False


def _update(it) -> None:
    it.ext = it.feed_mode == "G93" or it.comp.side is not None or it.comp.arc_not_allowed


# -- before the F word ---------------------------------------------------------------------
def before_feed(it, codes, mc) -> None:
    """The codes that act before F: G93/G94 (set the mode and the feed rate to 0, as
    LinuxCNC), and the changes LinuxCNC refuses while cutter compensation is on (planes,
    coordinate systems, offsets, tool length, tools, G28/G30, G53; not units: the queue is
    in mm)."""
    if it.comp.side is not None:
        for group, message in _COMP_REFUSED.items():
            if group in codes:
                raise LineError(message, "G")
        c = codes.get("non-modal")
        if c in _COMP_NONMODAL:
            raise LineError(_COMP_NONMODAL[c], "G")
        if mc and "tool change" in mc:
            raise LineError("cannot change tools with cutter radius compensation on", "M")
    elif mc and mc.get("tool change") == "M6" and it.comp.programmed != it.comp_emitted[0] \
            and it.pos == it.comp.programmed:
        # after G40 the current point is the programmed one; a tool change resynchronises
        # LinuxCNC's interpreter with the machine: the compensated point where the tool is
        it.pos = it.comp_emitted[0]
        it.comp.programmed = it.pos
    c = codes.get("feed rate mode")
    if c:
        it.feed_mode = c
        it.feed = 0.0
        _update(it)


def f_word(it, f: float) -> None:
    """An F word: mm/s under G94, 1/min under G93 (for its own line only)."""
    it.feed = feedmode.f_value(it.feed_mode, f, it.unit)
    it.f_line = it.line


# -- after the modal codes ------------------------------------------------------------------
def modal(it, codes, vals, line, column):
    """G98/G99, G40/G41/G42/G41.1/G42.1; a non-cycle motion code ends the cycle's initial
    level. Returns the blocks G40 issues."""
    c = codes.get("return mode")
    if c:
        it.retract_r = c == "G99"
    m = codes.get("motion")
    if m and m not in CYCLE_CODES:
        it.cycle = it.cycle.cleared()
    if m and m != "G5.2" and it.spline.points and m != "G5.3":
        raise LineError(f"{m} while a G5.2 NURBS block is open: close it with G5.3 first", "G")
    c = codes.get("cutter compensation")
    if not c:
        return []
    if c == "G40":
        was_on = it.comp.side is not None
        out = _issue(it, it.comp.off())
        if was_on:      # LinuxCNC: the current point is the programmed one after G40 (a
            _restore_programmed(it)         # move without X Y goes back to it), until M6
        _update(it)
        return out
    if it.rot and it.plane != "G17":
        raise LineError(f"{c} under {it.plane} in a rotated coordinate system (G10 L2 R) is not "
                        f"supported (the compensation works in the machine's X-Z plane)", "G")
    d = float(vals.pop("D")) if "D" in vals else None

    def diameter(n):
        t = it.tools.get(n) if it.tools else None
        return None if t is None else t.diameter_mm

    if c in ("G41.1", "G42.1") and d is not None:
        d *= it.unit
    it.comp.on(c, d, it.pos, diameter, it.tool, it.plane,
               has_table=it.settings.tool_table is not None)
    it.comp_emitted = (it.pos, it.a, it.b)
    _update(it)
    return []


# -- motion ------------------------------------------------------------------------------------
def motion(it, codes, motion_code, vals, line, column):
    # (called by Interpreter.execute when ``it.ext`` or ``motion_code in MOTIONS``)
    """A motion of this module (cycles, splines) or any motion under cutter compensation.
    Pops the words it uses from ``vals``. Returns the blocks."""
    explicit = "motion" in codes
    if motion_code in CYCLE_CODES:           # (before the interpreter's polar conversion:
        if not (vals.keys() & _CYCLE_AXES) and not explicit:    # @ ^ step each repeat)
            return []
        return _cycle(it, motion_code, vals, line, column)
    if "@" in vals or "^" in vals:
        it._polar(vals, False)
    if motion_code in SPLINE_CODES:
        return _spline(it, motion_code, vals, explicit, line, column)
    if motion_code in ("G0", "G1") and (vals.keys() & _AXES) or \
            motion_code in _ARCS and (vals.keys() & _ARC_AXES):   # I J K alone: full circle
        return _compensated(it, motion_code, vals, line, column)
    return []


def _cycle(it, code, vals, line, column):
    if not it.simple:
        raise LineError("canned cycles in a rotated coordinate system (G10 L2 R) or with A/B "
                        "offsets are not supported", "G")
    words = {k: vals.pop(k) for k in list(vals) if k in _CYCLE_WORDS}
    ctx = CycleContext(it.pos, it.plane, it.absolute, it.retract_r, it.unit, it.offset,
                       it.spindle, it.feed, it.feed_mode == "G93", it.comp.side is not None)
    moves, it.cycle = run_cycle(code, words, ctx, it.cycle)
    blend, tol = it.blend, it.tolerance
    it.blend, it.tolerance = "exact", 0.0           # LinuxCNC: exact path during the cycle
    try:
        return it.emit_moves(moves, line, column)
    finally:
        it.blend, it.tolerance = blend, tol


def _spline(it, code, vals, explicit, line, column):
    words = {k: vals.pop(k) for k in list(vals) if k in _SPLINE_WORDS}
    if not words and not explicit:
        return []
    if not it.simple:
        raise LineError("splines in a rotated coordinate system (G10 L2 R) or with A/B offsets "
                        "are not supported", "G")
    if it.comp.side is not None:
        raise LineError("cannot convert a spline with cutter radius compensation on", "G")
    ctx = SplineContext(it.pos, it.plane, it.absolute, it.unit, it.offset, it.chordal)
    if code == "G5.2":
        if it.feed_mode == "G94" and it.feed <= 0.0:
            raise LineError("cannot make a NURBS with 0 feedrate", "G")
        it.spline = g5_2(words, ctx, it.spline)
        return []
    if code == "G5":
        pts, state = g5(words, ctx, it.spline)
    elif code == "G5.1":
        pts, state = g5_1(words, ctx, it.spline)
    else:
        pts, state = g5_3(ctx, it.spline)
    start = it.pos
    length = sum(math.dist(p, q) for p, q in zip([start, *pts[:-1].tolist()], pts.tolist()))
    feed = feedmode.move_feed_mm_s(it.feed_mode, it.feed, it.f_line == it.line,
                                   length / it.unit, it.unit, code, "G")
    end = tuple(pts[-1])
    blocks = it.chords("arc", pts.tolist(), None, end, it.a, it.b, feed, line, column)
    it.spline = state
    if code == "G5.3":
        it.motion = "G80"                 # LinuxCNC: no motion mode after G5.3
    return blocks


# -- G93 -----------------------------------------------------------------------------------------
def line_feed(it, motion_code, end, a, b, letter) -> float:
    """The feed (mm/s) of a G1 under G93."""
    length = feedmode.line_length(it.pos, end, (it.a, it.b), (a, b), it.unit)
    return feedmode.move_feed_mm_s("G93", it.feed, it.f_line == it.line, length, it.unit,
                                   motion_code, letter or "G")


def arc_feed(it, motion_code, ccw, end, centre_radii, letter, turns: int = 1,
             start=None) -> float:
    """The feed (mm/s) of a G2/G3 from ``start`` (default the current point) under G93
    (LinuxCNC's helical length, ``turns`` − 1 full turns added as G2/G3 P does)."""
    from .arcs import start_and_sweep

    (_i1, _i2, i3), _ = PLANES[it.plane]
    r1 = centre_radii[2]
    s = it.pos if start is None else start
    sweep = abs(start_and_sweep(it.plane, ccw, s, end, centre_radii, turns)[1])
    length = feedmode.arc_length(sweep, r1, end[i3] - s[i3], it.unit)
    return feedmode.move_feed_mm_s("G93", it.feed, it.f_line == it.line, length, it.unit,
                                   motion_code, letter or "G")


# -- cutter compensation ---------------------------------------------------------------------
def _tag(it, motion_code, line, column, a, b, feed):
    return (line, column, motion_code, a, b, feed, it.blend, it.tolerance, it.spindle, it.rpm)


def _compensated(it, motion_code, vals, line, column):
    comp = it.comp
    if comp.side is None and not comp.arc_not_allowed:
        return []
    end, a, b = it._target(vals)
    for k in "XYZAB":
        vals.pop(k, None)
    if motion_code == "G0":
        feed = it.rapid
    elif it.feed_mode == "G93":
        feed = line_feed(it, motion_code, end, a, b, "G") if motion_code == "G1" else None
    else:
        feed = feedmode.move_feed_mm_s("G94", it.feed, False, 0.0, it.unit, motion_code, "G")
    if motion_code in _ARCS:
        from .arcs import ArcError, arc_centre

        (i1, i2, _), (l1, l2) = PLANES[it.plane]
        if "P" in vals:
            raise LineError(f"{motion_code} P (several turns) with cutter radius compensation is "
                            f"not supported", "P")
        start = comp.programmed if comp.active else it.pos
        ccw = motion_code == "G3"
        try:
            if "R" in vals:
                radius, centre = float(vals.pop("R")) * it.unit, None
            else:
                c3 = it.ijk_centre(vals, start)
                vals.pop(l1, None)
                vals.pop(l2, None)
                centre, radius = (c3[i1], c3[i2]), None
            cr = arc_centre(it.plane, ccw, start, end, centre, radius, it.unit != 1.0)
        except ArcError as exc:
            raise LineError(str(exc), "G") from None
        if feed is None:                                  # G93 arc
            feed = arc_feed(it, motion_code, ccw, end, cr, "G", 1, start)
        moves = comp.arc(ccw, end, (cr[0], cr[1]), _tag(it, motion_code, line, column, a, b,
                                                          feed))
    else:
        kind = "rapid" if motion_code == "G0" else "feed"
        moves = comp.straight(kind, end, _tag(it, motion_code, line, column, a, b, feed))
    out = _issue(it, moves)
    _restore_programmed(it, a, b)
    _update(it)
    return out


def dwell(it, vals, line, column):
    """G4: its block, or under cutter compensation queued behind the pending move (LinuxCNC's
    order: the dwell comes after that move, whose end the next move may still change)."""
    if not it.comp.queued:
        return [it._dwell(vals, line, column)]
    blk = it._dwell(vals, line, column)          # checks P; its block is made again below
    it.index -= 1
    return _issue(it, it.comp.other("dwell", (line, column, "G4", None, None, 0.0, it.blend,
                                              it.tolerance, it.spindle, it.rpm, blk.dwell_s)))


def stop(it):
    """A stop code (M0 M1 M2 M30 M60): an open G5.2 block is an error; the queued
    compensated moves are issued (LinuxCNC issues them at the program end)."""
    if it.spline.points:
        raise LineError("program stop with a G5.2 NURBS block open: close it with G5.3", "M")
    if not it.comp.queued:
        return []
    out = _issue(it, it.comp.flush())
    _restore_programmed(it)
    return out


def end_of_program(it):
    """The file ended without M2/M30/%: the compensated moves still waiting are issued
    (LinuxCNC stops with "file ended with no percent sign or program end" and drops them)."""
    if not it.comp.queued:
        return []
    out = _issue(it, it.comp.flush())
    _restore_programmed(it)
    return out


def _restore_programmed(it, a=None, b=None) -> None:
    """Back to the programmed point after issuing: targets and increments use it
    (LinuxCNC's ``program_x``; after G40 ``current_x`` becomes it as well)."""
    it.pos = it.comp.programmed
    if a is not None:
        it.a, it.b = a, b


def _issue(it, moves):
    """Blocks of the compensated moves, each with the state of the line that made it."""
    if not moves:
        return []
    saved = (it.a, it.b, it.blend, it.tolerance, it.spindle, it.rpm, it.feed, it.feed_mode)
    it.pos, it.a, it.b = it.comp_emitted
    it.feed_mode = "G94"                  # the feed of each move is already in its tag
    plane = it.comp.plane
    (i1, i2, _), _ = PLANES[plane]
    blocks = []
    try:
        for mv in moves:
            line, column, code, a, b, feed, blend, tol, spindle, rpm, *rest = mv.tag
            it.blend, it.tolerance, it.spindle, it.rpm = blend, tol, spindle, rpm
            if a is None:
                a, b = it.a, it.b
            if mv.kind == "dwell":
                blocks.append(it._block("dwell", it.pose, 0.0, rest[0], line, column))
            elif mv.kind == "arc":
                s, e, (c1, c2) = it.pos, mv.end, mv.centre
                r1 = math.hypot(s[i1] - c1, s[i2] - c2)
                r2 = math.hypot(e[i1] - c1, e[i2] - c2)
                fr, pts = linearise(plane, mv.ccw, s, e, (c1, c2, r1, r2), it.chordal)
                blocks += it.chords("arc", pts.tolist(), fr, e, a, b, feed, line, column)
            else:
                it.feed = feed
                blk = it._move("G0" if mv.kind == "rapid" else "G1", mv.end, a, b, line,
                               column, "G", None)
                if blk is not None:
                    blocks.append(blk)
    finally:
        it.comp_emitted = (it.pos, it.a, it.b)
        it.a, it.b, it.blend, it.tolerance, it.spindle, it.rpm, it.feed, it.feed_mode = saved
    return blocks
