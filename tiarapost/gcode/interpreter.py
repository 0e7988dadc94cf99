"""The modal interpreter: the words of one line → 5-DOF blocks (LinuxCNC semantics).

State kept between lines (all lengths in mm, frame B): position, tilt angles A/B (degrees),
motion mode, plane, units, distance modes, work offset, path-control mode, feed, spindle, tool.
Per line the words are executed in LinuxCNC's order: F, S, T, M6, M3/M4/M5, G4, plane, units,
work offset, path control, distance modes, motion, then the stop codes.

Tool axis (brief §3): n = Ry(B)·Rx(A)·(0, 0, 1) = (sin B cos A, −sin A, cos A cos B).
"""
from __future__ import annotations

import math

from ..blocks import Block, Pose
from .arcs import MM_PER_INCH, PLANES, ArcError, arc_centre, linearise
from .codes import SPINDLE, SUPPORTED_LETTERS, LineError, gcodes, mcodes

_new = object.__new__


def make_block(index, line, column, kind, start, end, feed_mm_s, blend, tolerance_mm, dwell_s,
               spindle, spindle_rpm, tool) -> Block:
    """``Block(...)`` without the frozen-dataclass ``__init__``: fourteen item stores into the
    instance ``__dict__`` instead of fourteen ``object.__setattr__`` calls (≈ 1.5× faster, the
    hot path of a million-line file; ≈ 64 B more per block than ``Block(...)``, whose values
    stay inline). Equal to the ``Block`` built the ordinary way (tested)."""
    b = _new(Block)
    d = b.__dict__
    d["index"] = index
    d["line"] = line
    d["column"] = column
    d["kind"] = kind
    d["start"] = start
    d["end"] = end
    d["feed_mm_s"] = feed_mm_s
    d["blend"] = blend
    d["tolerance_mm"] = tolerance_mm
    d["dwell_s"] = dwell_s
    d["spindle"] = spindle
    d["spindle_rpm"] = spindle_rpm
    d["tool"] = tool
    d["stop"] = None
    return b


def make_pose(G, n) -> Pose:
    """``Pose(G, n)`` the same way as :func:`make_block`."""
    p = _new(Pose)
    d = p.__dict__
    d["G"] = G
    d["n"] = n
    return p


def tool_axis(a_deg: float, b_deg: float) -> tuple[float, float, float]:
    """n = Ry(B)·Rx(A)·(0,0,1) = (sin B cos A, −sin A, cos A cos B) for tilts in degrees."""
    a, b = a_deg * _RAD, b_deg * _RAD
    ca = _cos(a)
    return (_sin(b) * ca, 0.0 - _sin(a), ca * _cos(b))


def tilts_of(n) -> tuple[float, float]:
    """Inverse of :func:`tool_axis`: (A, B) in degrees of a unit vector n."""
    a = -math.degrees(math.asin(max(-1.0, min(1.0, n[1]))))
    b = math.degrees(math.atan2(n[0], n[2]))
    return a, b


class Interpreter:
    """Modal state machine; :meth:`execute` turns one line's words into blocks."""

    __slots__ = ("settings", "pos", "a", "b", "n", "pose", "motion", "plane", "unit", "absolute",
                 "ijk_absolute", "offset", "blend", "tolerance", "feed", "spindle", "rpm", "tool",
                 "selected_tool", "index", "rapid", "chordal")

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
        self.offset = settings.work_offsets.get("G54", (0.0, 0.0, 0.0))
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
        if gs is None and ms is None and vals.keys() <= FAST_LETTERS and \
                (self.motion == "G1" or self.motion == "G0"):
            blk = self.fast(vals, line, column)
            return ((blk,) if blk is not None else ()), None
        if not vals.keys() <= SUPPORTED_LETTERS:
            bad = sorted(vals.keys() - SUPPORTED_LETTERS)[0]
            raise LineError(f"{bad} word not supported", bad)
        codes = gcodes(gs) if gs else {}
        stop = None
        if ms:
            mc = mcodes(ms)
            stop = mc.get("stopping")
        else:
            mc = None
        if "N" in vals:
            del vals["N"]
        if "F" in vals:
            f = float(vals.pop("F"))
            if f < 0:
                raise LineError("negative F word used", "F")
            f_word = f
        else:
            f_word = None
        if "S" in vals:
            s = float(vals.pop("S"))
            if s < 0:
                raise LineError("negative spindle speed used (S)", "S")
            self.rpm = s
        if "T" in vals:
            t = float(vals.pop("T"))
            if t < 0 or t != int(t):
                raise LineError("T word must be a non-negative integer tool number", "T")
            self.selected_tool = int(t)
        if "C" in vals and abs(float(vals.pop("C"))) > _ANGLE_ZERO_DEG:
            raise LineError("non-zero C word: the spin of the tool about its axis n is not "
                            "programmable on this machine (use A and B tilts; C must be 0)", "C")
        blocks = []
        if mc:
            if "tool change" in mc:
                self.tool = self.selected_tool
            sp = mc.get("spindle")
            if sp is not None:
                self.spindle = SPINDLE[sp]
        if codes:
            if "non-modal" in codes:  # G4
                blocks.append(self._dwell(vals, line, column))
            self._modal(codes, vals)
        if f_word is not None:
            self.feed = f_word * self.unit / 60.0
        motion = codes.get("motion", self.motion) if codes else self.motion
        axes = vals.keys() & _AXES
        arcwords = vals.keys() & _ARC_WORDS
        if "P" in vals:
            raise LineError("P word with no G4 or G64 to use it", "P")
        letter = "G" if codes and "motion" in codes else (min(axes) if axes else None)
        if motion in ("G2", "G3"):
            if arcwords and not axes:
                raise LineError(f"all axes missing with {motion}: an arc needs its end point "
                                f"(for a full circle give the start point)", min(arcwords))
            if axes:
                blocks.extend(self._arc(motion, vals, arcwords, line, column, letter))
        else:
            if arcwords:
                w = sorted(arcwords)[0]
                raise LineError(f"{w} word with no G2 or G3 to use it", w)
            if axes:
                if motion == "G80":
                    raise LineError("cannot use axis values with G80 (no motion mode in force); "
                                    "expected G0, G1, G2 or G3", sorted(axes)[0])
                b = self._line(motion, vals, line, column, letter)
                if b is not None:
                    blocks.append(b)
        return blocks, stop

    def fast(self, vals, line, column):
        """A line of only distinct X Y Z A B F words (no G/M) in G0/G1. Returns the new block
        or ``None``: :meth:`fast_rows` on one row in absolute mode (the same move as
        :meth:`_line`, tested), else the F word and :meth:`_line`."""
        g = vals.get
        row = (" " * (column - 1), g("X", ""), g("Y", ""), g("Z", ""), g("A", ""), g("B", ""),
               g("F", ""), "")
        out = []
        if self.fast_rows((row,), 0, line - 1, out):
            return out[0] if out else None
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
        while the state is absolute G0/G1, appending their blocks to ``out``.

        Returns the index of the first row not executed: one with ``other`` (not a fast row),
        or ``start`` when the modal state is not absolute G0/G1. The bulk of a CAM program
        runs here, the state in local variables. A bad row raises :class:`LineError` with
        ``.row`` = its index, the state being that before the row."""
        motion = self.motion
        if not self.absolute or (motion != "G1" and motion != "G0"):
            return start
        rapid = motion == "G0"
        kind = "rapid" if rapid else "linear"
        pos, n, pose, a0, b0 = self.pos, self.n, self.pose, self.a, self.b
        index, feed, u = self.index, self.feed, self.unit
        ox, oy, oz = self.offset
        blend, tol, spindle, rpm, tool = self.blend, self.tolerance, self.spindle, self.rpm, self.tool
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
                d["G"] = end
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
        c = codes.get("coordinate system")
        if c:
            self.offset = self.settings.work_offsets.get(c, (0.0, 0.0, 0.0))
        c = codes.get("path control")
        if c:
            self.blend = "blended" if c == "G64" else "exact"
            if c == "G64":
                p = float(vals.pop("P")) if "P" in vals else 0.0
                if p < 0:
                    raise LineError("negative P word used with G64 (path tolerance)", "P")
                self.tolerance = p * self.unit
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

    # -- moves ------------------------------------------------------------------------------
    def _dwell(self, vals, line, column):
        if "P" not in vals:
            raise LineError("dwell time P word missing with G4", "G")
        p = float(vals.pop("P"))
        if p < 0:
            raise LineError("negative P word used with G4 (dwell time in seconds)", "P")
        blk = make_block(self.index, line, column, "dwell", self.pose, self.pose, 0.0, self.blend,
                    self.tolerance, p, self.spindle, self.rpm, self.tool)
        self.index += 1
        return blk

    def _target(self, vals):
        """End point (mm, frame B) and tilts (deg) of a move from the axis words."""
        x, y, z = self.pos
        u = self.unit
        g = vals.get
        vx, vy, vz, va, vb = g("X"), g("Y"), g("Z"), g("A"), g("B")
        if self.absolute:
            ox, oy, oz = self.offset
            if vx is not None:
                x = float(vx) * u + ox
            if vy is not None:
                y = float(vy) * u + oy
            if vz is not None:
                z = float(vz) * u + oz
            a = self.a if va is None else float(va)
            b = self.b if vb is None else float(vb)
        else:
            if vx is not None:
                x += float(vx) * u
            if vy is not None:
                y += float(vy) * u
            if vz is not None:
                z += float(vz) * u
            a = self.a if va is None else self.a + float(va)
            b = self.b if vb is None else self.b + float(vb)
        return (x, y, z), a, b

    def _feed_for(self, motion, letter):
        """(kind, feed mm/s) of a move; G1/G2/G3 need a feed in force (LinuxCNC, grbl error 22)."""
        if motion == "G0":
            return "rapid", self.rapid
        if self.feed <= 0.0:
            raise LineError(f"cannot do {motion} with zero feed rate: no F word in force "
                            f"(feed rate has not yet been set)", letter)
        return ("linear" if motion == "G1" else "arc"), self.feed

    def _line(self, motion, vals, line, column, letter):
        """A straight G0/G1 move (``None`` if it moves nothing); the hot path, kept tight."""
        end, a, b = self._target(vals)
        if a != self.a or b != self.b:
            ar, br = a * _RAD, b * _RAD
            ca = _cos(ar)
            n = (_sin(br) * ca, 0.0 - _sin(ar), ca * _cos(br))   # == tool_axis(a, b)
        else:
            n = self.n
            if end == self.pos:
                return None  # a zero-length move: nothing to do
        if motion == "G0":
            kind, feed = "rapid", self.rapid
        else:
            kind, feed = "linear", self.feed
            if feed <= 0.0:
                self._feed_for(motion, letter or min(vals))   # raises
        self.a, self.b = a, b
        new = make_pose(end, n)
        blk = make_block(self.index, line, column, kind, self.pose, new, feed, self.blend,
                         self.tolerance, 0.0, self.spindle, self.rpm, self.tool)
        self.index += 1
        self.pos, self.n, self.pose = end, n, new
        return blk

    def _arc(self, motion, vals, arcwords, line, column, letter):
        (i1, i2, _), (l1, l2) = PLANES[self.plane]
        kind, feed = self._feed_for(motion, letter)
        end, a, b = self._target(vals)
        ccw = motion == "G3"
        if "R" in arcwords:
            if arcwords - {"R"}:
                raise LineError("cannot mix R with I, J or K in one arc", "R")
            radius, offsets = float(vals["R"]) * self.unit, None
        else:
            wrong = arcwords - {l1, l2}
            if wrong:
                w = sorted(wrong)[0]
                raise LineError(f"{w} word given for an arc in the {self.plane} plane "
                                f"(expected {l1} and {l2})", w)
            if not arcwords:
                raise LineError(f"{motion} arc needs I J K or R words", "G")
            o1, o2 = (float(vals.get(l1, 0.0)) * self.unit, float(vals.get(l2, 0.0)) * self.unit)
            if self.ijk_absolute:
                off = self.offset
                offsets = (o1 + off[i1], o2 + off[i2])
            else:
                offsets = (self.pos[i1] + o1, self.pos[i2] + o2)
            radius = None
        try:
            cr = arc_centre(self.plane, ccw, self.pos, end, offsets, radius, self.unit != 1.0)
        except ArcError as exc:
            letter = exc.letter if exc.letter != "IJK" else (l1 if l1 in vals else l2)
            raise LineError(str(exc), letter) from None
        fr, pts = linearise(self.plane, ccw, self.pos, end, cr, self.chordal)
        a0, b0 = self.a, self.b
        rot = a != a0 or b != b0
        blocks = []
        start = self.pose
        for k, p in enumerate(pts.tolist()):
            if rot:
                n = tool_axis(a0 + (a - a0) * fr[k], b0 + (b - b0) * fr[k])
            else:
                n = self.n
            p = end if k == len(fr) - 1 else tuple(p)
            new = make_pose(p, n)
            blocks.append(make_block(self.index, line, column, kind, start, new, feed, self.blend,
                                self.tolerance, 0.0, self.spindle, self.rpm, self.tool))
            self.index += 1
            start = new
        self.pos, self.n, self.pose, self.a, self.b = end, start.n, start, a, b
        return blocks


_ANGLE_ZERO_DEG = 1e-9
"""A C word smaller than this (degrees) counts as zero."""
_RAD = math.pi / 180.0
_sin, _cos = math.sin, math.cos
_AXES = frozenset("XYZAB")
FAST_LETTERS = frozenset("XYZABF")
_ARC_WORDS = frozenset("IJKR")
