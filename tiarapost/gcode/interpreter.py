"""The modal interpreter: the words of one line → 5-DOF blocks (LinuxCNC semantics).

State kept between lines (lengths mm, frame B): the programmed tool tip ``pos``, tilts A/B
(deg), motion mode, plane, units, distance modes, coordinate systems and offsets
(offsets.py), path control, feed, spindle, coolant, overrides, tools and the tool length
offset (tools.py), the parameter table ``params`` and the notes ``messages``.

Per line the words run in LinuxCNC's order of execution: feed mode, F, G96/G97 and S, T,
M6/M61, M3/M4/M5, M7/M8/M9, M48–M53, M100–M199, G4, plane, units (so F is read in the units
before a G20/G21 of its line), cutter compensation, tool length offset, coordinate system,
path control, distance modes, return mode, G10/G28/G30/G52/G92, motion (modified by G53),
then the stop codes.

Tool axis (brief §3): n = Ry(B)·Rx(A)·(0, 0, 1) = (sin B cos A, −sin A, cos A cos B).
"""
from __future__ import annotations

import math

from ..blocks import Block, Pose
from . import expand, modal, offsets, tools
from .arcs import MM_PER_INCH
from .codes import SUPPORTED_LETTERS, LineError, gcodes, mcodes
from .motion import Motion, make_block, make_pose, tilts_of, tool_axis
from .params import Parameters
from .settings import TOOL_TABLE_UNITS_MM

__all__ = ["Interpreter", "LineError", "make_block", "make_pose", "tilts_of", "tool_axis"]

_new = object.__new__

class Interpreter(Motion):
    """Modal state machine; :meth:`execute` turns one line's words into blocks."""

    __slots__ = ("settings", "pos", "a", "b", "n", "pose", "motion", "plane", "unit", "absolute",
                 "ijk_absolute", "offset", "blend", "tolerance", "feed", "spindle", "rpm", "tool",
                 "selected_tool", "index", "rapid", "chordal", "params", "messages", "cs", "g5x",
                 "rot", "g92", "simple", "tools", "tool_length", "tlo_mode", "warned_no_table",
                 "coolant", "css", "css_mode", "overrides", "line", "cycle", "spline", "comp",
                 "comp_emitted", "feed_mode", "f_line", "retract_r", "ext", "saved_state",
                 "autorestore")

    def __init__(self, settings):
        self.settings = settings
        self.pos = settings.start_G
        self.a, self.b = tilts_of(settings.start_n)
        self.n = settings.start_n
        self.pose = Pose(self.pos, self.n)
        self.motion = "G0"
        self.plane = "G17"
        self.unit = 1.0
        self.absolute = True
        self.ijk_absolute = False
        self.blend = "exact"
        self.tolerance = 0.0
        self.feed = 0.0
        self.spindle = "off"
        self.rpm = 0.0
        self.tool = 0
        self.selected_tool = 0
        self.index = 0
        self.rapid = settings.rapid_feed_mm_s
        self.chordal = settings.chordal_tolerance_mm
        self.messages: list[tuple[int, str]] = []
        self.line = 0
        self.tools = (tools.load_tool_table(settings.tool_table,
                                            TOOL_TABLE_UNITS_MM[settings.tool_table_units])
                      if settings.tool_table is not None else None)
        self.tool_length = 0.0
        self.tlo_mode = "G49"
        self.warned_no_table = False
        self.coolant = "off"
        self.css = 0.0
        self.css_mode = False
        self.saved_state = None
        self.autorestore: dict[int, dict] = {}
        """Call level → the modal state its M73 saved (modal.py)."""
        self.overrides = "feed spindle feed_hold"
        self.params = Parameters()
        self.params.live = self._live
        self.g92 = (0.0,) * 5
        self.rot = 0.0
        offsets.init_params(self)
        offsets.select(self, 1)
        expand.init(self)

    # -- services for the code modules ----------------------------------------------------
    def note(self, text: str) -> None:
        """A note for the user about the current line (drained by the language layer)."""
        self.messages.append((self.line, text))

    def controlled(self) -> tuple:
        """The controlled point: the current pose's G (programmed tip − L·n)."""
        return self.pose.G

    def set_tool_length(self, length_mm: float) -> None:
        """A new tool length offset: the machine does not move, the programmed tip does."""
        if length_mm == self.tool_length:
            return
        G, n = self.pose.G, self.n
        self.pos = (G[0] + length_mm * n[0], G[1] + length_mm * n[1], G[2] + length_mm * n[2])
        self.tool_length = length_mm

    def named_state(self, name: str):
        """LinuxCNC's predefined globals of the modal state (``#<_metric>`` …; modal.py)."""
        return modal.named_state(self, name)

    def _live(self, k: int):
        """Read-only parameters: #5400 tool, #5401–#5409 its offsets, #5410 its diameter,
        #5420–#5428 the current point (program units and coordinates)."""
        if 5420 <= k <= 5428:
            if k >= 5425:
                return 0.0
            v = offsets.to_program(self)[k - 5420]
            return v / self.unit if k < 5423 else v
        if 5400 <= k <= 5410:
            if k == 5400:
                return float(self.tool)
            if k == 5403:
                return self.tool_length / self.unit
            if k == 5410:
                t = self.tools.get(self.tool) if self.tools else None
                return (t.diameter_mm if t else 0.0) / self.unit
            return 0.0
        return None

    # -- one line -------------------------------------------------------------------------
    def execute(self, words, line: int, column: int):
        """Execute one line. Returns (blocks, stop): the new blocks (list) and the stop code
        of the line (``None``/``"M0"``/``"M1"``/``"M2"``/``"M30"``). Raises :class:`LineError`."""
        vals = {}
        gs = ms = None
        for letter, v in words:
            if letter == "G":
                if gs is None:
                    gs = [v]
                else:
                    gs.append(v)
            elif letter == "M":
                if ms is None:
                    ms = [v]
                else:
                    ms.append(v)
            elif letter in vals:
                raise LineError(f"multiple {letter} words on one line (a word may appear "
                                f"only once in a block)", letter, 1)
            else:
                vals[letter] = v
        if ms is None and not self.ext and vals.keys() <= FAST_LETTERS:
            if gs is None:
                if self.motion == "G1" or self.motion == "G0":
                    blk = self.fast(vals, line, column)
                    return ((blk,) if blk is not None else ()), None
            elif len(gs) == 1 and gs[0] in _FAST_G:      # "G1 X… Y…": a CAM line
                motion = _FAST_G[gs[0]]
                f = vals.get("F")
                if motion == "G0" or (self.feed > 0.0 if f is None else float(f) > 0.0):
                    self.motion = motion                 # (no feed error: its caret is on G)
                    blk = self.fast(vals, line, column)
                    return ((blk,) if blk is not None else ()), None
        if not vals.keys() <= SUPPORTED_LETTERS:
            bad = sorted(vals.keys() - SUPPORTED_LETTERS)[0]
            raise LineError(f"{bad} word not supported", bad)
        self.line = line
        codes = gcodes(gs) if gs else _NONE
        mc = mcodes(ms) if ms else _NONE
        vals.pop("N", None)
        if "C" in vals and abs(float(vals.pop("C"))) > _ANGLE_ZERO_DEG:
            raise LineError("non-zero C word refused: a hexapod has 5 DOF here, the spin of "
                            "the tool about its axis n is not programmable (C must be 0)", "C")
        expand.before_feed(self, codes, mc)  # G93/G94 (before F), cutter-comp refusals
        if "F" in vals:                      # before G20/G21 of the line (LinuxCNC)
            f = float(vals.pop("F"))
            if f < 0:
                raise LineError("negative F word used", "F")
            expand.f_word(self, f)
        modal.spindle_speed(self, codes.get("spindle speed mode"), vals)
        if "T" in vals:
            tools.select_tool(self, vals)
        if mc:
            modal.m_codes(self, mc, vals)
        blocks = []
        nonmodal = codes.get("non-modal")
        if nonmodal == "G4":
            blocks.extend(expand.dwell(self, vals, line, column))
        if codes:
            self._modal(codes, vals)
            blocks.extend(expand.modal(self, codes, vals, line, column))
        motion = codes.get("motion", self.motion)
        if nonmodal in _AXIS_NONMODAL:
            if "motion" in codes and vals.keys() & _AXES:
                raise LineError(f"cannot use two G codes that both use axis values: "
                                f"{nonmodal} and {codes['motion']}", "G", 1)
            blocks.extend(self._nonmodal(nonmodal, vals, line, column))
        elif nonmodal in ("G28.1", "G30.1"):
            offsets.store_home(self, nonmodal)
        elif nonmodal in ("G92.1", "G92.2", "G92.3"):
            offsets.g92(self, vals, nonmodal)
        if self.ext or motion in expand.MOTIONS:       # cycles, splines, cutter compensation
            blocks.extend(expand.motion(self, codes, motion, vals, line, column))
        if "@" in vals or "^" in vals:
            self._polar(vals, nonmodal == "G53")
        self._unused(vals, motion)
        self._motion(motion, "motion" in codes, nonmodal == "G53", vals, blocks, line, column)
        stop = mc.get("stopping") if mc else None
        if stop:
            blocks.extend(expand.stop(self))
        return blocks, stop

    def _unused(self, vals, motion):
        """Words no code of the line used (LinuxCNC's "X word with no … to use it")."""
        for w, users in _WORD_USERS.items():
            if w in vals:
                if w in "RP" and motion in ("G2", "G3"):
                    continue
                raise LineError(f"{w} word with no {users} to use it", w)

    def fast(self, vals, line, column):
        """A line of only distinct X Y Z A B F words (and at most a G0/G1) in G0/G1: its F
        word, then :meth:`_line`. Returns the new block or ``None``."""
        vf = vals.pop("F", None)
        if vf is not None:
            f = float(vf)
            if f < 0:
                raise LineError("negative F word used", "F")
            self.feed = f * self.unit / 60.0
            if not vals:
                return None
        return self._line(self.motion, vals, line, column, None)

    def fast_rows(self, rows, start, base, out):
        """Execute the fast rows ``rows[start:]`` (``syntax.row_regex``: ``(lead, X, Y, Z, A,
        B, F, other)`` number texts, "" when absent; row k is source line ``base + k + 1``)
        while the state is absolute G0/G1 without rotation or A/B offsets, appending their
        blocks to ``out``.

        Returns the index of the first row not executed: one with ``other`` (not a fast row),
        or ``start`` when the modal state is not one of those. The bulk of a CAM program
        runs here, the state in local variables. A bad row raises :class:`LineError` with
        ``.row`` = its index, the state being that before the row."""
        motion = self.motion
        if not self.absolute or not self.simple or self.ext or \
                (motion != "G1" and motion != "G0") or \
                (start < len(rows) and rows[start][7]):
            return start
        rapid = motion == "G0"
        kind = "rapid" if rapid else "linear"
        pos, n, pose, a0, b0 = self.pos, self.n, self.pose, self.a, self.b
        index, feed, u = self.index, self.feed, self.unit
        ox, oy, oz = self.offset
        tl = self.tool_length
        blend, tol, spindle, rpm, tool = self.blend, self.tolerance, self.spindle, self.rpm, self.tool
        coolant, css, ovr = self.coolant, self.css, self.overrides
        append = out.append
        i = start
        try:
            for i in range(start, len(rows)):
                lead, x, y, z, a, b, f, other = rows[i]
                if other:
                    break
                if f:
                    fv = float(f)
                    if fv < 0:
                        raise LineError("negative F word used", "F")
                    feed = fv * u / 60.0
                if not (x or y or z or a or b):
                    continue
                end = (float(x) * u + ox if x else pos[0],
                       float(y) * u + oy if y else pos[1],
                       float(z) * u + oz if z else pos[2])
                av = float(a) if a else a0
                bv = float(b) if b else b0
                if av != a0 or bv != b0:
                    ar, br = av * _RAD, bv * _RAD
                    ca = _cos(ar)
                    nn = (_sin(br) * ca, 0.0 - _sin(ar), ca * _cos(br))   # == tool_axis(av, bv)
                else:
                    if end == pos:
                        continue
                    nn = n
                if rapid:
                    fd = self.rapid
                else:
                    fd = feed
                    if feed <= 0.0:
                        self.feed = feed
                        self._feed_for("G1", min(L for L, v in zip("XYZAB", (x, y, z, a, b)) if v))
                new = _new(Pose)
                d = new.__dict__
                d["G"] = end if not tl else (end[0] - tl * nn[0], end[1] - tl * nn[1],
                                             end[2] - tl * nn[2])
                d["n"] = nn
                blk = _new(Block)          # == make_block(...), inlined
                d = blk.__dict__
                d["index"] = index
                d["line"] = base + i + 1
                d["column"] = len(lead) + 1
                d["kind"] = kind
                d["start"] = pose
                d["end"] = new
                d["feed_mm_s"] = fd
                d["blend"] = blend
                d["tolerance_mm"] = tol
                d["dwell_s"] = 0.0
                d["spindle"] = spindle
                d["spindle_rpm"] = rpm
                d["tool"] = tool
                d["tool_length_mm"] = tl
                d["coolant"] = coolant
                d["css_m_min"] = css
                d["overrides"] = ovr
                d["stop"] = None
                append(blk)
                index += 1
                pos, n, pose, a0, b0 = end, nn, new, av, bv
            else:
                i = len(rows)
        except LineError as exc:
            exc.row = i
            raise
        finally:
            self.pos, self.n, self.pose, self.a, self.b = pos, n, pose, a0, b0
            self.index, self.feed = index, feed
        return i

    # -- codes ------------------------------------------------------------------------------
    def _modal(self, codes, vals):
        c = codes.get("plane")
        if c:
            self.plane = c
        c = codes.get("units")
        if c:
            self.unit = MM_PER_INCH if c == "G20" else 1.0
        c = codes.get("cutter compensation")   # G40 (G41/G42: cutcomp.py, not yet)
        c = codes.get("tool length offset")
        if c:
            tools.length_offset(self, c, vals)
        c = codes.get("coordinate system")
        if c:
            offsets.select(self, offsets.CS_CODES.index(c) + 1)
        c = codes.get("path control")
        if c:
            self.blend = "blended" if c == "G64" else "exact"
            if c == "G64":
                p = float(vals.pop("P")) * self.unit if "P" in vals else \
                    self.settings.path_tolerance_mm
                if p < 0:
                    raise LineError("negative P word used with G64 (path tolerance)", "P")
                if "Q" in vals:
                    vals.pop("Q")
                    self.note("G64 Q (LinuxCNC's naive CAM tolerance) ignored: the blocks are "
                              "blended within P")
                self.tolerance = p
            else:
                self.tolerance = 0.0
        c = codes.get("distance mode")
        if c:
            self.absolute = c == "G90"
        c = codes.get("arc distance mode")
        if c:
            self.ijk_absolute = c == "G90.1"
        c = codes.get("motion")
        if c:
            self.motion = c

    def _nonmodal(self, code, vals, line, column):
        """G10, G28, G30, G52, G92: the codes that take the line's axis words."""
        if code == "G10":
            if "L" not in vals:
                raise LineError("line with G10 does not have L1, L10, L11, L2 or L20", "G")
            lw = float(vals.pop("L"))
            if lw in (2.0, 20.0):
                offsets.g10_cs(self, vals, int(lw))
            elif lw in (1.0, 10.0, 11.0):
                tools.g10_tool(self, vals, int(lw))
            else:
                raise LineError("line with G10 does not have L1, L10, L11, L2 or L20", "L")
            return ()
        if code in ("G92", "G52"):
            offsets.g92(self, vals, code)
            return ()
        # G28 / G30: a rapid to the intermediate point (if axes given), then to the home
        axes = vals.keys() & _AXES
        blocks = []
        given = {"XYZAB".index(L) for L in axes}
        if axes:
            b = self._line("G0", vals, line, column, "G")
            if b is not None:
                blocks.append(b)
            for L in axes:
                del vals[L]
        G, a, b = offsets.home_target(self, code, given)
        b = self._to_controlled("G0", G, a, b, line, column, "G")
        if b is not None:
            blocks.append(b)
        return blocks

    # -- moves ------------------------------------------------------------------------------


_NONE: dict = {}
_ANGLE_ZERO_DEG = 1e-9
"""A C word smaller than this (degrees) counts as zero."""
_RAD = math.pi / 180.0
_sin, _cos = math.sin, math.cos
_AXES = frozenset("XYZAB")
FAST_LETTERS = frozenset("XYZABF")
_FAST_G = {"0": "G0", "1": "G1", "00": "G0", "01": "G1", 0.0: "G0", 1.0: "G1"}
"""G numbers of a line that :meth:`Interpreter.execute` runs by :meth:`Interpreter.fast`."""
_ARC_WORDS = frozenset("IJKR")
_AXIS_NONMODAL = ("G10", "G28", "G30", "G52", "G92")
_WORD_USERS = {"P": "G2, G3, G4, G10, G64, M50–M53 or M100–M199", "L": "G10",
               "H": "G43 or G43.2", "D": "G96", "Q": "G64, M61 or M100–M199",
               "R": "G2, G3 or G10 L2"}
