"""Motion: the blocks of a line's moves — G0/G1 lines, G2/G3 arcs (linearised), G4 dwells,
G53 machine-coordinate moves, the G28/G30 returns and the moves that the expanding codes
(canned cycles, splines, cutter compensation) hand over as :class:`~.moves.Move` lists
(:meth:`Motion.emit_moves`).

Every pose is the *controlled point*: the programmed tip ``end`` minus the tool length
offset along the tool axis, ``end − L·n`` (tools.py). Blocks are built by
:func:`make_block`, which stores the fields into the instance ``__dict__``.

Tool axis (brief §3): n = Ry(B)·Rx(A)·(0, 0, 1) = (sin B cos A, −sin A, cos A cos B).
"""
from __future__ import annotations

import math

from ..blocks import Block, Pose
from . import expand, offsets
from .arcs import PLANES, ArcError, arc_centre, linearise
from .codes import LineError
from .moves import DWELL, RAPID

_new = object.__new__


def make_block(index, line, column, kind, start, end, feed_mm_s, blend, tolerance_mm, dwell_s,
               spindle, spindle_rpm, tool, tool_length_mm=0.0, coolant="off", css_m_min=0.0,
               overrides="feed spindle feed_hold") -> Block:
    """``Block(...)`` without the frozen-dataclass ``__init__``: item stores into the
    instance ``__dict__`` instead of ``object.__setattr__`` calls (≈ 1.5× faster, the hot
    path of a million-line file; ≈ 64 B more per block than ``Block(...)``, whose values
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
    d["tool_length_mm"] = tool_length_mm
    d["coolant"] = coolant
    d["css_m_min"] = css_m_min
    d["overrides"] = overrides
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


class Motion:
    """The motion half of :class:`~.interpreter.Interpreter` (a mixin: the state is the
    interpreter's)."""

    __slots__ = ()

    def _motion(self, motion, explicit, g53, vals, blocks, line, column):
        """The motion of one line (after the modal codes and G10/G28/G30/G92): its blocks
        appended to ``blocks``. ``explicit``: the line has a motion code (the caret of a
        feed error points at it); ``g53``: machine coordinates for this line."""
        axes = vals.keys() & _AXES
        arcwords = vals.keys() & _ARC_WORDS
        letter = "G" if explicit else (min(axes) if axes else None)
        if g53:
            if motion not in ("G0", "G1"):
                raise LineError(f"must use G0 or G1 with G53 (found {motion})", "G")
            if not self.absolute:
                raise LineError("cannot use G53 incremental (G91)", "G")
            if axes:
                b = self._machine_move(motion, vals, line, column, letter)
                if b is not None:
                    blocks.append(b)
        elif motion in ("G2", "G3"):
            if "R" in arcwords and not axes:
                raise LineError(f"all axes missing with {motion} in R format: an arc needs "
                                f"its end point (a full circle needs I J K)", "R")
            if axes or arcwords:     # I J K alone: a full circle (LinuxCNC)
                blocks.extend(self._arc(motion, vals, arcwords, line, column,
                                        letter or min(arcwords)))
            elif "P" in vals:
                raise LineError(f"P word with {motion} but no arc", "P")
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

    def _polar(self, vals, g53):
        """@ (distance) and ^ (angle, deg) → X Y words: polar coordinates of the XY plane
        about the program origin; in G91 both are increments of the current point's polar
        coordinates (LinuxCNC, interp_find.cc)."""
        if g53:
            raise LineError("cannot use polar coordinates with G53", "@" if "@" in vals else "^")
        for w in ("X", "Y"):
            if w in vals:
                raise LineError(f"cannot specify both polar coordinate and {w} word", w)
        u = self.unit
        p = offsets.to_program(self)
        x, y = p[0] / u, p[1] / u
        r, th = math.hypot(x, y), math.degrees(math.atan2(y, x))
        dr = float(vals.pop("@")) if "@" in vals else None
        dth = float(vals.pop("^")) if "^" in vals else None
        if self.absolute:
            if dth is None and r == 0.0:
                raise LineError("must specify angle in polar coordinate if at the origin", "@")
            r = r if dr is None else dr
            th = th if dth is None else dth
        else:
            r += dr or 0.0
            th += dth or 0.0
        nx, ny = r * math.cos(math.radians(th)), r * math.sin(math.radians(th))
        if self.absolute:
            vals["X"], vals["Y"] = nx, ny
        else:
            vals["X"], vals["Y"] = nx - x, ny - y

    def emit_moves(self, moves, line, column):
        """Blocks of :class:`~.moves.Move` steps (tip, mm, frame B; tool axis unchanged) in
        the state in force — the interface of the expanding codes (canned cycles …)."""
        blocks = []
        for mv in moves:
            if mv.kind == DWELL:
                blocks.append(self._block("dwell", self.pose, 0.0, mv.dwell_s, line, column))
                continue
            motion = "G0" if mv.kind == RAPID else "G1"
            spindle = self.spindle
            if mv.spindle is not None:
                self.spindle = mv.spindle
            try:
                b = self._move(motion, tuple(mv.end), self.a, self.b, line, column, "G")
            finally:
                self.spindle = spindle
            if b is not None:
                blocks.append(b)
        return blocks

    def _dwell(self, vals, line, column):
        if "P" not in vals:
            raise LineError("dwell time P word missing with G4", "G")
        p = float(vals.pop("P"))
        if p < 0:
            raise LineError("negative P word used with G4 (dwell time in seconds)", "P")
        return self._block("dwell", self.pose, 0.0, p, line, column)

    def _block(self, kind, new, feed, dwell, line, column):
        blk = make_block(self.index, line, column, kind, self.pose, new, feed, self.blend,
                         self.tolerance, dwell, self.spindle, self.rpm, self.tool,
                         self.tool_length, self.coolant, self.css, self.overrides)
        self.index += 1
        return blk

    def _target(self, vals):
        """End point (tip, mm, frame B) and tilts (deg) of a move from the axis words."""
        u = self.unit
        g = vals.get
        vx, vy, vz, va, vb = g("X"), g("Y"), g("Z"), g("A"), g("B")
        if not self.simple:
            return self._target_general(vx, vy, vz, va, vb)
        x, y, z = self.pos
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

    def _target_general(self, vx, vy, vz, va, vb):
        """:meth:`_target` with a rotated coordinate system or A/B offsets."""
        u = self.unit
        if self.absolute:
            p = list(offsets.to_program(self))
            for j, v in enumerate((vx, vy, vz, va, vb)):
                if v is not None:
                    p[j] = float(v) * (u if j < 3 else 1.0)
            return offsets.to_machine(self, p)
        dx, dy = offsets.rotate_delta(self, float(vx or 0.0) * u, float(vy or 0.0) * u)
        x, y, z = self.pos
        a = self.a + float(va or 0.0)
        b = self.b + float(vb or 0.0)
        return (x + dx, y + dy, z + float(vz or 0.0) * u), a, b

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
        return self._move(motion, end, a, b, line, column, letter, vals)

    def _move(self, motion, end, a, b, line, column, letter, vals=None):
        """A straight move of the tip to ``end`` with tilts (a, b)."""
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
            if self.feed_mode == "G93":
                feed = expand.line_feed(self, motion, end, a, b, letter)
            elif feed <= 0.0:
                self._feed_for(motion, letter or min(vals))   # raises
        self.a, self.b = a, b
        tl = self.tool_length
        G = end if not tl else (end[0] - tl * n[0], end[1] - tl * n[1], end[2] - tl * n[2])
        new = make_pose(G, n)
        blk = self._block(kind, new, feed, 0.0, line, column)
        self.pos, self.n, self.pose = end, n, new
        return blk

    def _to_controlled(self, motion, G, a, b, line, column, letter):
        """A straight move whose end is given as the controlled point (G53, G28, G30)."""
        n = tool_axis(a, b) if (a != self.a or b != self.b) else self.n
        tl = self.tool_length
        end = (G[0] + tl * n[0], G[1] + tl * n[1], G[2] + tl * n[2]) if tl else tuple(G)
        return self._move(motion, end, a, b, line, column, letter)

    def _machine_move(self, motion, vals, line, column, letter):
        """G53: the axis words are machine coordinates (frame B) of the controlled point."""
        c = list(self.controlled())
        u = self.unit
        for j, L in enumerate("XYZ"):
            if L in vals:
                c[j] = float(vals[L]) * u
        a = float(vals["A"]) if "A" in vals else self.a
        b = float(vals["B"]) if "B" in vals else self.b
        return self._to_controlled(motion, c, a, b, line, column, letter or min(vals.keys() & _AXES))

    def _arc(self, motion, vals, arcwords, line, column, letter):
        """A G2/G3 arc. In a rotated coordinate system (G10 L2 R) it is made in the frame of
        that system's axes, F = Rz(−R)·machine (where the plane's axes are the program's),
        and its chord ends are turned back: the arc's plane turns with the system, as
        LinuxCNC's canon rotates the arc's end, centre and normal."""
        (i1, i2, _), (l1, l2) = PLANES[self.plane]
        kind, feed = self._feed_for(motion, letter)
        end, a, b = self._target(vals)
        ccw = motion == "G3"
        start, end_f, turn = self.pos, end, _unrotate(self.rot)
        if turn:
            start, end_f = turn(start), turn(end)
        if "R" in arcwords:
            if arcwords - {"R"}:
                raise LineError("cannot mix R with I, J or K in one arc", "R")
            radius, centre = float(vals["R"]) * self.unit, None
        else:
            wrong = arcwords - {l1, l2}
            if wrong:
                w = sorted(wrong)[0]
                raise LineError(f"{w} word given for an arc in the {self.plane} plane "
                                f"(expected {l1} and {l2})", w)
            if not arcwords:
                raise LineError(f"{motion} arc needs I J K or R words", "G")
            c3 = self.ijk_centre(vals, self.pos)
            if turn:
                c3 = turn(c3)
            centre = (c3[i1], c3[i2])
            radius = None
        turns = 1
        if "P" in vals:
            p = float(vals.pop("P"))
            if p != int(p) or p < 1:
                raise LineError(f"P value not an integer ≥ 1 with {motion} (the number of "
                                f"turns)", "P")
            turns = int(p)
        try:
            cr = arc_centre(self.plane, ccw, start, end_f, centre, radius, self.unit != 1.0)
        except ArcError as exc:
            letter = exc.letter if exc.letter != "IJK" else (l1 if l1 in vals else l2)
            raise LineError(str(exc), letter) from None
        if self.feed_mode == "G93":
            feed = expand.arc_feed(self, motion, ccw, end_f, cr, letter, turns, start)
        fr, pts = linearise(self.plane, ccw, start, end_f, cr, self.chordal, turns)
        if turn:
            c, s = math.cos(math.radians(self.rot)), math.sin(math.radians(self.rot))
            x = pts[:, 0].copy()
            pts[:, 0] = c * x - s * pts[:, 1]
            pts[:, 1] = s * x + c * pts[:, 1]
        return self.chords(kind, pts.tolist(), fr, end, a, b, feed, line, column)

    def ijk_centre(self, vals, start):
        """The arc centre (x, y, z) mm, frame B, of the plane's two IJK words (0 when not
        given): offsets from ``start`` (G91.1; program axes, so rotated with the system) or
        program coordinates (G90.1); the normal coordinate is ``start``'s (G91.1)."""
        (i1, i2, _), (l1, l2) = PLANES[self.plane]
        o = [0.0, 0.0, 0.0]
        o[i1] = float(vals.get(l1, 0.0)) * self.unit
        o[i2] = float(vals.get(l2, 0.0)) * self.unit
        if self.ijk_absolute:
            p = list(offsets.to_program(self))
            p[i1], p[i2] = o[i1], o[i2]
            return offsets.to_machine(self, p)[0]
        dx, dy = offsets.rotate_delta(self, o[0], o[1])
        return (start[0] + dx, start[1] + dy, start[2] + o[2])

    def chords(self, kind, pts, fr, end, a, b, feed, line, column):
        """Blocks of ``kind`` along the chord ends ``pts`` (tip, mm, frame B; the last is
        replaced by ``end`` exactly), the tilts going from the current ones to (a, b)
        linearly in the fractions ``fr`` (``None``: the chord count's, k/N), each pose the
        controlled point. Arcs, splines and compensated arcs all end here."""
        a0, b0 = self.a, self.b
        rot = a != a0 or b != b0
        blocks = []
        tl = self.tool_length
        n = self.n
        last = len(pts) - 1
        for k, p in enumerate(pts):
            if rot:
                f = (k + 1) / len(pts) if fr is None else fr[k]
                n = tool_axis(a0 + (a - a0) * f, b0 + (b - b0) * f)
            p = end if k == last else tuple(p)
            if tl:
                p = (p[0] - tl * n[0], p[1] - tl * n[1], p[2] - tl * n[2])
            new = make_pose(p, n)
            blocks.append(self._block(kind, new, feed, 0.0, line, column))
            self.pose = new
        self.pos, self.n, self.a, self.b = end, n, a, b
        return blocks


def _unrotate(rot_deg: float):
    """The map machine → F = Rz(−rot)·machine of a rotated coordinate system, or ``None``."""
    if not rot_deg:
        return None
    c, s = math.cos(math.radians(rot_deg)), math.sin(math.radians(rot_deg))
    return lambda p: (c * p[0] + s * p[1], -s * p[0] + c * p[1], p[2])


_RAD = math.pi / 180.0
_sin, _cos = math.sin, math.cos
_AXES = frozenset("XYZAB")
_ARC_WORDS = frozenset("IJKR")
