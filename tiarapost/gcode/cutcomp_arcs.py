"""The arc half of cutter radius compensation (:mod:`tiarapost.gcode.cutcomp`): LinuxCNC 2.9's
``convert_arc_comp1/2`` (the entry arc; an arc after a line or an arc, with its convex or
concave corner), ``find_turn`` and the tool-inside-arc test. :class:`ArcComp` is a mixin of
:class:`~tiarapost.gcode.cutcomp.CutterComp`, whose state and queue it uses (coordinates are
the plane's: first, second, normal)."""
from __future__ import annotations

import math

from .codes import LineError

TOLERANCE_CONCAVE_CORNER = 0.05
"""Angle (rad) below which a corner counts as straight (LinuxCNC's)."""
_HALF_PI = math.pi / 2


def find_turn(x1, y1, cx, cy, turn, x2, y2) -> float:
    """Signed sweep (rad) of an arc from (x1, y1) to (x2, y2) about (cx, cy), ``turn`` > 0
    counter-clockwise (LinuxCNC's ``find_turn``)."""
    if turn == 0:
        return 0.0
    alpha = math.atan2(y1 - cy, x1 - cx)
    beta = math.atan2(y2 - cy, x2 - cx)
    if turn > 0:
        if beta <= alpha:
            beta += 2 * math.pi
        return beta - alpha + (turn - 1) * 2 * math.pi
    if alpha <= beta:
        alpha += 2 * math.pi
    return beta - alpha + (turn + 1) * 2 * math.pi


def _inside(side, turn) -> bool:
    """LinuxCNC's TOOL_INSIDE_ARC."""
    return (side == "left" and turn > 0) or (side == "right" and turn < 0)


class ArcComp:
    """``_arc1`` / ``_arc2`` of :class:`~tiarapost.gcode.cutcomp.CutterComp`."""

    __slots__ = ()

    def _arc1(self, turn, end, centre, tag):
        side, r = self.side, self.radius
        cx, cy, _ = self._cur
        ex, ey, ez = end
        ccx, ccy = centre
        if math.hypot(ex - cx, ey - cy) <= r:
            raise LineError(f"radius of cutter compensation entry arc is not greater than the "
                            f"tool radius ({r:.4f} mm)", "G")
        if _inside(side, turn):
            gamma = math.atan2(ccy - ey, ccx - ex)
        else:
            gamma = math.atan2(ey - ccy, ex - ccx)
        self.first = False
        self._prog = (ex, ey, ez)
        ex, ey = ex + r * math.cos(gamma), ey + r * math.sin(gamma)
        b_len = math.hypot(cy - ey, cx - ex) / 2.0
        ab = math.atan2(ccy - ey, ccx - ex)
        a = math.atan2(cy - ey, cx - ex) - ab
        if abs(math.cos(a)) < 1e-6:
            raise LineError("tool radius not less than arc radius with comp (entry arc)", "G")
        c_len = b_len / math.cos(a)
        ncx, ncy = ex + c_len * math.cos(ab), ey + c_len * math.sin(ab)
        sweep = find_turn(cx, cy, ncx, ncy, turn, ex, ey)
        self._queue.append(["arc", "arc", [ex, ey, ez], (ncx, ncy, turn, sweep), tag])
        self._cur = (ex, ey, ez)
        return []

    def _arc2(self, turn, end, centre, tag):
        side, r, small = self.side, self.radius, TOLERANCE_CONCAVE_CORNER
        opx, opy, _ = self._prog
        cx, cy, cz = self._cur
        ex, ey, ez = end
        ccx, ccy = centre
        out = []
        arc_radius = math.hypot(ccx - ex, ccy - ey)
        theta = math.atan2(cy - opy, cx - opx)
        theta = theta - _HALF_PI if side == "left" else theta + _HALF_PI
        delta = math.atan2(ccy - opy, ccx - opx)
        alpha = delta - _HALF_PI if turn > 0 else delta + _HALF_PI
        beta = theta - alpha if side == "left" else alpha - theta
        if beta > 1.5 * math.pi:
            beta -= 2 * math.pi
        elif beta < -_HALF_PI:
            beta += 2 * math.pi
        inside = _inside(side, turn)
        if inside:
            gamma = math.atan2(ccy - ey, ccx - ex)
        else:
            gamma = math.atan2(ey - ccy, ex - ccx)
            delta += math.pi
        nex, ney = ex + r * math.cos(gamma), ey + r * math.sin(gamma)
        front = self._front()
        if beta < -small or beta > math.pi + small or \
                (abs(beta - math.pi) < small and not inside):            # concave
            if front is None or front[0] != "arc":                      # line -> arc
                cyy = arc_radius * math.sin(beta - _HALF_PI)
                if inside:
                    dist = arc_radius - r
                    l = (cyy + r) / dist
                    if l > 1.0 or l < -1.0:
                        raise LineError("arc move in concave corner cannot be reached by the "
                                        "tool without gouging", "G")
                    ang = theta + math.asin(l) if turn > 0 else theta - math.asin(l)
                else:
                    dist = arc_radius + r
                    l = (cyy - r) / dist
                    if l > 1.0 or l < -1.0:
                        raise LineError("arc move in concave corner cannot be reached by the "
                                        "tool without gouging", "G")
                    ang = theta + math.pi - math.asin(l) if turn > 0 else \
                        theta + math.pi + math.asin(l)
                mx, my = ccx + dist * math.cos(ang), ccy + dist * math.sin(ang)
            else:                                                       # arc -> arc
                pcx, pcy, pturn, _ = front[3]
                oldrad = math.hypot(pcy - front[2][1], pcx - front[2][0])
                newrad = arc_radius - r if inside else arc_radius + r
                arc_cc = math.hypot(pcy - ccy, pcx - ccx)
                if oldrad == 0 or arc_cc == 0:
                    raise LineError("arc to arc motion is invalid because the arcs have the "
                                    "same center", "G")
                a = (oldrad ** 2 + arc_cc ** 2 - newrad ** 2) / (2 * oldrad * arc_cc)
                if a > 1.0 or a < -1.0:
                    raise LineError("arc to arc motion makes a corner the compensated tool "
                                    "can't fit in without gouging", "G")
                pull = math.acos(a)
                cc_dir = math.atan2(ccy - pcy, ccx - pcx)
                if _inside(side, pturn):
                    d = cc_dir + pull if turn > 0 else cc_dir - pull
                else:
                    d = cc_dir - pull if turn > 0 else cc_dir + pull
                mx, my = pcx + oldrad * math.cos(d), pcy + oldrad * math.sin(d)
            out += self._move_endpoint_and_flush(mx, my)
        elif beta > small:                                              # convex: 2 arcs
            mx, my = opx + r * math.cos(delta), opy + r * math.sin(delta)
            out += self._dequeue()
            self._queue.append(["arc", "arc", [mx, my, cz],
                                (opx, opy, -1 if side == "left" else 1, 0.0), tag])
            out += self._dequeue()
            self._endpoint = (mx, my)
        else:                                                           # tangent: one arc
            out += self._dequeue()
            self._endpoint = (cx, cy)
        sweep = find_turn(opx, opy, ccx, ccy, turn, ex, ey)
        self._queue.append(["arc", "arc", [nex, ney, ez], (ccx, ccy, turn, sweep), tag])
        self._prog = (ex, ey, ez)
        self._cur = (nex, ney, ez)
        return out
