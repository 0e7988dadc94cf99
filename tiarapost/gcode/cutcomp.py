"""Cutter radius compensation G40/G41/G42/G41.1/G42.1 in the XY (G17) and XZ (G18) planes,
as LinuxCNC 2.9 does it (``convert_straight_comp1/2``, ``convert_arc_comp1/2`` of
``interp_convert.cc``, the move queue of ``interp_queue.cc``), checked against ``rs274`` in
tests/gcode/test_cutcomp.py.

The tool centre runs one tool radius to the left (G41) or right (G42) of the programmed
path, seen along the motion (in G18 in the Z-X plane seen from +Y: the same algorithm on
(Z, X, Y), as LinuxCNC; G19 is its error "allowed only in XY, XZ planes"):

* **Entry** (the first move after G41/G42): a line from the current point to the point one
  radius beside the programmed end, perpendicular to the line from the start to that end
  (it must be longer than the radius: "length of cutter compensation entry move is not
  greater than the tool radius"); an entry arc keeps the programmed centre and ends one
  radius off the programmed end.
* **Corners**: each compensated move waits in a queue until the next one is known. At a
  convex corner (the tool outside) an arc of the tool radius about the programmed corner
  is inserted (for G0, a straight rapid instead); at a concave corner the queued moves'
  end is moved back to where the two offset paths meet (line–line, line–arc, arc–line,
  arc–arc intersections). Corners within ``TOLERANCE_CONCAVE_CORNER`` = 0.05 rad of
  straight need neither. A concave corner the tool cannot reach — the queued move would
  reverse or an arc would grow — is LinuxCNC's error "… in concave corner cannot be reached
  by the tool without gouging"; an arc with the tool inside that is not larger than the
  tool radius is "tool radius not less than arc radius with comp".
* Moves without XY motion (Z only) are queued as well, and their XY follows the corner.
* **G40** flushes the queue at the current compensated point; the next move goes from there
  to its programmed end and must be straight ("the move just after exiting cutter
  compensation mode must be straight, not an arc").
* The radius: G41/G42 ``D`` = a tool number (default: the tool in the spindle) whose
  diameter comes from the tool table (through a callable), G41.1/G42.1 ``D`` = the
  diameter; half of it is the radius; a negative diameter swaps the sides; radius 0 = no
  compensation (the moves pass through).

The compensated moves come out as :class:`CompMove` s in the order LinuxCNC issues them:
lines (``"rapid"``/``"feed"``) and arcs (``"arc"``: centre, ccw) with the caller's ``tag``
(the line and feed state of the block that made them); a ``"dwell"`` (or any other kind)
given to :meth:`CutterComp.other` keeps its place in the queue.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .arcs import PLANES
from .codes import LineError
from .cutcomp_arcs import _HALF_PI, TOLERANCE_CONCAVE_CORNER, ArcComp, _inside, find_turn

__all__ = ["CompMove", "CutterComp", "TOLERANCE_CONCAVE_CORNER", "find_turn"]

_ARC_RADIUS_MISMATCH_MM = 0.01


class CompMove(NamedTuple):
    """``kind`` ``"rapid"`` | ``"feed"`` | ``"arc"`` | other (a queued non-move); ``end``
    (x, y, z) mm frame B (non-moves: the position they happen at); ``centre`` (x, y) and
    ``ccw`` for arcs; ``tag`` what the caller gave with the move."""

    kind: str
    end: tuple
    centre: tuple | None = None
    ccw: bool = False
    tag: object = None


class CutterComp(ArcComp):
    """The compensation state: side (``None`` = off), radius, plane, the programmed and the
    compensated (current) point, LinuxCNC's move queue and its start point.

    Points given and returned are (x, y, z) mm, frame B; inside they are the plane's (first,
    second, normal) coordinates, as LinuxCNC's ``comp_get_current``: (X, Y, Z) under G17,
    (Z, X, Y) under G18 (G19 is refused, as LinuxCNC). An arc centre is in the plane's
    (first, second) coordinates either way."""

    def __init__(self, pos):
        self.side: str | None = None
        self.radius = 0.0
        self.plane = "G17"
        self._axes = PLANES["G17"][0]
        self.first = True
        self.arc_not_allowed = False
        self._prog = tuple(pos)
        self._cur = tuple(pos)
        self._queue: list[list] = []
        self._endpoint: tuple | None = None

    def _in(self, p) -> tuple:
        """(x, y, z) → the plane's (first, second, normal)."""
        i1, i2, i3 = self._axes
        return (p[i1], p[i2], p[i3])

    def _out(self, q) -> tuple:
        """The plane's (first, second, normal) → (x, y, z)."""
        p = [0.0, 0.0, 0.0]
        for i, v in zip(self._axes, q):
            p[i] = v
        return tuple(p)

    def _outs(self, moves: list) -> list:
        return [m._replace(end=self._out(m.end)) for m in moves]

    @property
    def programmed(self) -> tuple:
        """The programmed point (x, y, z) mm (LinuxCNC's ``program_x``)."""
        return self._out(self._prog)

    @programmed.setter
    def programmed(self, pos) -> None:
        self._prog = self._in(pos)

    @property
    def queued(self) -> bool:
        """Moves wait in the queue (their end may still change)."""
        return bool(self._queue)

    @property
    def active(self) -> bool:
        """Compensation on with a radius > 0 (moves go through :meth:`straight` / :meth:`arc`)."""
        return self.side is not None and self.radius > 0.0

    # -- G40 / G41 / G42 ---------------------------------------------------------------------
    def on(self, code: str, d: float | None, pos, tool_diameter, tool_in_spindle: int,
           plane: str = "G17", has_table: bool = True):
        """G41/G42 (``d`` a tool number or ``None``) or G41.1/G42.1 (``d`` the diameter) in
        ``plane`` (G17 or G18); ``tool_diameter(n)`` → diameter of tool n in mm, or ``None``
        if not in the table; ``has_table``: a tool table was given (the error says so when
        not)."""
        if self.side is not None:
            raise LineError("cannot turn cutter radius compensation on when it is already on",
                            "G")
        if plane not in ("G17", "G18"):
            raise LineError(f"cutter radius compensation allowed only in XY, XZ planes "
                            f"({code} under {plane}; LinuxCNC's rule)", "G")
        side = "left" if code.startswith("G41") else "right"
        if code in ("G41", "G42"):
            if d is None:
                tool = tool_in_spindle
            else:
                if d != int(d) or d < 0:
                    raise LineError("cutter compensation tool number (D) must be a "
                                    "non-negative integer", "D")
                tool = int(d)
            dia = 0.0 if tool == 0 else tool_diameter(tool)
            if dia is None:
                raise LineError(f"tool {tool} not found in the tool table (D word of {code})"
                                + ("" if has_table else ": no tool table given (--tool-table "
                                   "FILE), so the tool has no diameter"),
                                "D" if d is not None else "G")
        else:
            if d is None:
                raise LineError(f"{code} with no D word (the tool diameter)", "G")
            dia = d
        radius = dia / 2.0
        if radius < 0:
            radius = -radius
            side = "right" if side == "left" else "left"
        self.side, self.radius, self.first = side, radius, True
        self.plane, self._axes = plane, PLANES[plane][0]
        self._prog = self._cur = self._in(pos)

    def off(self):
        """G40: flush at the compensated point. Returns (moves, position to continue from)."""
        out = []
        if self.active:
            out = self._move_endpoint_and_flush(self._cur[0], self._cur[1])
            out += self._dequeue()
            self.arc_not_allowed = True
        elif self._queue:
            out = self._dequeue()
        self.side, self.first = None, True
        return self._outs(out)

    def flush(self):
        """Issue what is queued as it is (program end)."""
        return self._outs(self._dequeue())

    def other(self, kind: str, tag=None):
        """A non-move (dwell …) in program order: queued behind a pending move, else issued."""
        if self._queue:
            self._queue.append(["other", kind, list(self._cur), None, tag])
            return []
        return self._outs([CompMove(kind, self._cur, None, False, tag)])

    # -- moves ---------------------------------------------------------------------------------
    def straight(self, kind: str, end, tag=None):
        """A G0 (``kind`` ``"rapid"``) or G1 (``"feed"``) move to the programmed ``end``
        (x, y, z) mm. Returns the moves that are final now."""
        self.arc_not_allowed = False
        end = self._in(end)
        px, py, pz = end
        if not self.active:
            self._prog = self._cur = end
            return self._outs([CompMove(kind, end, None, False, tag)])
        if self.first:
            return self._outs(self._straight1(kind, px, py, pz, tag))
        return self._outs(self._straight2(kind, px, py, pz, tag))

    def arc(self, ccw: bool, end, centre, tag=None):
        """A G2/G3 move to the programmed ``end`` (x, y, z) about the programmed ``centre``
        (first, second) of the plane (already checked against the arc rules). Returns the
        final moves."""
        if self.arc_not_allowed:
            raise LineError("the move just after exiting cutter compensation mode must be "
                            "straight, not an arc", "G")
        end = self._in(end)
        if not self.active:
            self._prog = self._cur = end
            return self._outs([CompMove("arc", end, tuple(centre), ccw, tag)])
        turn = 1 if ccw else -1
        arc_radius = math.hypot(centre[0] - end[0], centre[1] - end[1])
        if _inside(self.side, turn) and arc_radius <= self.radius:
            raise LineError(f"tool radius not less than arc radius with comp (tool radius "
                            f"{self.radius:.4f} mm, arc radius {arc_radius:.4f} mm)", "G")
        if self.first:
            return self._outs(self._arc1(turn, end, centre, tag))
        return self._outs(self._arc2(turn, end, centre, tag))

    # -- LinuxCNC's convert_straight_comp1/2 ----------------------------------------------------
    def _straight1(self, kind, px, py, pz, tag):
        cx, cy, _ = self._cur
        r = self.radius
        if math.hypot(px - cx, py - cy) <= r:
            raise LineError(f"length of cutter compensation entry move is not greater than the "
                            f"tool radius ({r:.4f} mm)", "G")
        alpha = math.atan2(py - cy, px - cx) + (_HALF_PI if self.side == "left" else -_HALF_PI)
        ex, ey = px + r * math.cos(alpha), py + r * math.sin(alpha)
        self._endpoint = (cx, cy)
        self._queue.append(["line", kind, [ex, ey, pz], (math.cos(alpha), math.sin(alpha)), tag])
        self.first = False
        self._cur = (ex, ey, pz)
        self._prog = (px, py, pz)
        return []

    def _straight2(self, kind, px, py, pz, tag):
        cx, cy, cz = self._cur
        opx, opy, opz = self._prog
        out = []
        if px == opx and py == opy:        # no XY motion: queued, its XY follows the corner
            self._queue.append(["line", kind, [cx, cy, pz], (0.0, 0.0), tag])
            self._cur = (cx, cy, pz)
            self._prog = (px, py, pz)
            return out
        side, r, small = self.side, self.radius, TOLERANCE_CONCAVE_CORNER
        theta = math.atan2(cy - opy, cx - opx)
        alpha = math.atan2(py - opy, px - opx)
        if side == "left":
            if theta < alpha:
                theta += 2 * math.pi
            beta = theta - alpha - _HALF_PI
            gamma = _HALF_PI
        else:
            if alpha < theta:
                alpha += 2 * math.pi
            beta = alpha - theta - _HALF_PI
            gamma = -_HALF_PI
        ex, ey = px + r * math.cos(alpha + gamma), py + r * math.sin(alpha + gamma)
        mx, my = opx + r * math.cos(alpha + gamma), opy + r * math.sin(alpha + gamma)
        front = self._front()
        if beta < -small or beta > math.pi + small:
            concave = True
        elif beta > math.pi - small and front is not None and front[0] == "arc" and \
                ((side == "right" and front[3][2] > 0) or (side == "left" and front[3][2] < 0)):
            concave = True                  # the "h" shape: stay above and right
        else:
            concave = False
        if not concave and beta > small:    # convex: an arc (G1) or a rapid (G0) round it
            out += self._move_endpoint_and_flush(cx, cy)
            if kind == "feed":
                self._queue.append(["arc", "arc", [mx, my, cz],
                                    (opx, opy, -1 if side == "left" else 1, 0.0), tag])
            else:
                self._queue.append(["line", kind, [mx, my, cz], (0.0, 0.0), tag])
            out += self._dequeue()
            self._endpoint = (mx, my)
        elif concave:
            if front is None or front[0] != "arc":      # line -> line
                half = (beta + math.pi) / 2.0
                if half == 0.0:
                    raise LineError("zero degree inside corner is invalid for cutter "
                                    "compensation", "G")
                retreat = r / math.tan(half)
                mx = cx + retreat * math.cos(theta + gamma)
                my = cy + retreat * math.sin(theta + gamma)
            else:                                       # arc -> line
                pcx, pcy, pturn, _ = front[3]
                pex, pey = front[2][0], front[2][1]
                oldrad = math.hypot(pcy - pey, pcx - pex)
                base = math.atan2(py - opy, px - opx)
                th = base + _HALF_PI if pturn > 0 else base - _HALF_PI
                phi = math.atan2(pcy - opy, pcx - opx)
                inside = _inside(side, pturn)
                uncomp = oldrad + r if inside else oldrad - r
                d = uncomp * math.cos(th - phi)
                l = (d - r if inside else d + r) / oldrad
                if l > 1.0 or l < -1.0:
                    raise LineError("arc to straight motion makes a corner the compensated "
                                    "tool can't fit in without gouging", "G")
                if inside:
                    ang = (-math.acos(l) if pturn > 0 else math.acos(l)) + th + math.pi
                else:
                    ang = (math.acos(l) if pturn > 0 else -math.acos(l)) + th + math.pi
                mx, my = pcx + oldrad * math.cos(ang), pcy + oldrad * math.sin(ang)
            out += self._move_endpoint_and_flush(mx, my)
        else:                                           # straight on (or tangent arc -> line)
            out += self._dequeue()
            self._endpoint = (cx, cy)
        self._queue.append(["line", kind, [ex, ey, pz], (px - opx, py - opy), tag])
        self._cur = (ex, ey, pz)
        self._prog = (px, py, pz)
        return out

    # -- LinuxCNC's queue ------------------------------------------------------------------------
    def _front(self):
        for q in self._queue:
            if q[0] in ("line", "arc"):
                return q
        return None

    def _dequeue(self):
        self._endpoint = None
        out = []
        last = None
        for typ, kind, end, data, tag in self._queue:
            if typ == "arc":
                out.append(CompMove("arc", tuple(end), (data[0], data[1]), data[2] > 0, tag))
                last = tuple(end)
            elif typ == "line":
                out.append(CompMove(kind, tuple(end), None, False, tag))
                last = tuple(end)
            else:
                out.append(CompMove(kind, last if last is not None else tuple(end), None,
                                    False, tag))
        self._queue.clear()
        return out

    def _move_endpoint_and_flush(self, x, y):
        if not self._queue:
            return []
        ep = self._endpoint
        for q in self._queue:
            typ, kind, end, data = q[0], q[1], q[2], q[3]
            if typ == "arc":
                pcx, pcy, pturn, sweep = data
                r1 = math.hypot(end[0] - pcx, end[1] - pcy)
                r2 = math.hypot(x - pcx, y - pcy)
                if abs(r1 - r2) > _ARC_RADIUS_MISMATCH_MM:
                    raise LineError(f"cutter compensation made an arc with mismatched radii "
                                    f"r1 {r1:.4f} r2 {r2:.4f} (a corner the tool cannot "
                                    f"follow)", "G")
                if sweep and ep is not None:
                    new = find_turn(ep[0], ep[1], pcx, pcy, pturn, x, y)
                    if abs(new) > abs(sweep) + 0.001:
                        raise LineError("arc move in concave corner cannot be reached by the "
                                        "tool without gouging", "G")
            elif typ == "line":
                dx, dy = data
                if ep is not None and dx * (x - ep[0]) + dy * (y - ep[1]) < 0:
                    what = "straight traverse" if kind == "rapid" else "straight feed"
                    raise LineError(f"{what} in concave corner cannot be reached by the tool "
                                    f"without gouging", "G")
            else:
                continue
            end[0], end[1] = x, y
        out = self._dequeue()
        self._endpoint = (x, y)
        return out
