"""Canned cycles G73, G74, G81–G89 with G98/G99 and L repeats, expanded into moves.

The semantics are LinuxCNC 2.9's (``interp_cycles.cc``, ``CYCLE_MACRO`` of
``interp_internal.hh``), checked against its ``rs274`` in tests/gcode/test_cycles.py:

* The cycle works in the selected plane: G17 (X, Y; drilling along Z), G18 (Z, X; along Y),
  G19 (Y, Z; along X). ``R`` and the normal-axis word (``Z`` in G17) are sticky while the
  same cycle stays in force; the normal-axis word must be given the first time, ``R`` too.
* **Initial level** (LinuxCNC's ``cycle_il``): the normal coordinate when the first cycle
  block after a non-cycle motion ran; later cycle blocks keep it until a non-cycle motion
  (G0–G3, G80, …) clears it. ``old`` = the initial level.
* Absolute (G90): X Y R Z are coordinates. Incremental (G91): X Y are increments added on
  *every* repeat, R is relative to the initial level and Z to R.
* When the initial level is below R, a rapid along the normal axis to R comes first.
* Clear level: R (G99) or the initial level (G98).
* Each of the L repeats: move to the hole — on the first repeat from a current level above
  R a rapid in the plane at that level, then down to R; otherwise a rapid to the hole at
  the clear level (in one move, which may be diagonal), then down to R if the clear level
  is above it — then the cycle body.
* Bodies: G81 feed to the bottom, rapid to clear; G82 + dwell P; G73 pecks of Q with a
  rapid back of 0.010 in (0.254 mm) after each; G83 pecks, each followed by a rapid to R and
  back down to 0.010 in above the last depth; G85 feed to bottom, feed to R, rapid to clear;
  G86 feed, dwell P, spindle stop, rapid out, spindle restart; G89 feed, dwell P, feed to
  clear; G84 (G74) feed to the bottom, spindle reversed, dwell P (sticky), feed to clear,
  spindle restored — the spindle must turn cw (ccw); G87 back boring with I J (offsets in
  the plane, always incremental) and K (the top of the counterbore).
* Polar words (G17): ``@`` radius and ``^`` angle (deg) of the hole about the program
  origin; under G91 they step the hole's polar coordinates on every repeat (a bolt circle:
  ``G91 G81 R.1 Z-.5 ^60 L6``), as LinuxCNC's ``CYCLE_MACRO``.
* The cycle moves are exact-stop moves (LinuxCNC switches to exact path for the cycle).

Refused: G88 (the operator retracts the spindle by hand at a program stop; an offline
program cannot), a cycle under G93 inverse time or with cutter compensation on, A/B words
in a cycle block (the rotary axes may not move in a cycle), as LinuxCNC.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .codes import LineError
from .moves import DWELL, FEED, RAPID, Move

CYCLES = ("G73", "G74", "G81", "G82", "G83", "G84", "G85", "G86", "G87", "G89")
"""The canned cycles expanded here (G88 is refused, see :data:`REFUSED`)."""
REFUSED = {"G88": "G88 (boring, the operator retracts the spindle by hand at a program stop) "
                  "cannot be run by an offline program"}
MAX_CYCLE_MOVES = 1_000_000
"""A cycle block that would expand into more moves than this (L repeats × pecks) is refused
(resource bound: a million moves is a long program already)."""
G83_RAPID_DELTA_INCH = 0.010
"""LinuxCNC's peck clearance of G73/G83 (``G83_RAPID_DELTA``), inches (0.254 mm)."""

# plane -> (first, second, normal) axis indices, the offset letters of G87 in the plane and
# the letter of the normal axis / of G87's counterbore top (as LinuxCNC's cycle_xy/zx/yz)
_PLANE = {
    "G17": ((0, 1, 2), ("I", "J"), "K", "Z", "xy"),
    "G18": ((2, 0, 1), ("K", "I"), "J", "Y", "xz"),
    "G19": ((1, 2, 0), ("J", "K"), "I", "X", "yz"),
}
_AXES = "XYZ"


@dataclass(frozen=True)
class CycleState:
    """What LinuxCNC keeps between cycle blocks (``cycle_il``, ``cycle_r``, ``cycle_cc`` …).

    ``motion`` the cycle in force (``None`` after a non-cycle motion); ``initial_mm`` the
    initial level, mm along the normal axis in frame B (``None``: not yet taken); ``r``,
    ``z`` the last R and normal-axis words (program units, as written: increments under
    G91); ``p`` ``q`` ``i`` ``j`` ``k`` the last P Q I J K of the cycles that use them.
    """

    motion: str | None = None
    initial_mm: float | None = None
    r: float = 0.0
    z: float = 0.0
    p: float = 0.0
    q: float = 0.0
    i: float = 0.0
    j: float = 0.0
    k: float = 0.0

    def cleared(self) -> "CycleState":
        """The state after a non-cycle motion (G0–G3, G80, …): no cycle, no initial level
        (the sticky P and Q values stay, as in LinuxCNC)."""
        if self.motion is None and self.initial_mm is None:
            return self
        return replace(self, motion=None, initial_mm=None)


@dataclass(frozen=True)
class CycleContext:
    """The modal state a cycle reads: ``pos`` (3,) mm frame B; ``plane``; ``absolute``
    (G90); ``retract_r`` (G99, the default of LinuxCNC's interpreter; else G98); ``unit``
    mm per program unit; ``offset`` (3,) the program origin in frame B, mm; ``spindle``
    ``"cw"`` | ``"ccw"`` | ``"off"``; ``feed_mm_s``; ``inverse_time`` (G93); ``cutter_comp``
    (G41/G42 on)."""

    pos: tuple
    plane: str = "G17"
    absolute: bool = True
    retract_r: bool = True
    unit: float = 1.0
    offset: tuple = (0.0, 0.0, 0.0)
    spindle: str = "off"
    feed_mm_s: float = 0.0
    inverse_time: bool = False
    cutter_comp: bool = False


def _num(words, letter):
    v = words.get(letter)
    return None if v is None else float(v)


def run_cycle(code: str, words: dict, ctx: CycleContext, state: CycleState):
    """Expand one canned-cycle block.

    Parameters
    ----------
    code : str
        ``"G81"`` … (one of :data:`CYCLES`; :data:`REFUSED` raise).
    words : dict
        The block's words, letter → number (program units): X Y Z R L P Q I J K.
    ctx, state : CycleContext, CycleState

    Returns
    -------
    moves, state : list[Move], CycleState
        The moves (the last one ends where the cycle leaves the tool) and the new state.

    Raises :class:`LineError` with LinuxCNC's wording and the word to point at.
    """
    if code in REFUSED:
        raise LineError(REFUSED[code], "G")
    if code not in CYCLES:
        raise LineError(f"{code} is not a canned cycle", "G")
    if ctx.feed_mm_s <= 0.0:
        raise LineError("cannot feed with zero feed rate (canned cycle: no F word in force)", "G")
    if ctx.inverse_time:
        raise LineError("cannot use inverse time feed (G93) with canned cycles", "G")
    if ctx.cutter_comp:
        raise LineError("cannot use canned cycles with cutter compensation on", "G")
    if code != "G87":
        for letter in "IJK":
            if letter in words:
                raise LineError(f"{letter} word with no G2, G3 or G87 to use it", letter)
    for letter in "AB":
        if letter in words:
            raise LineError(f"cannot put an {letter} in a canned cycle (the rotary axes may not "
                            f"move during a canned cycle)", letter)
    (ia, ib, ic), (la, lb), lmid, lnorm, pname = _PLANE[ctx.plane]
    continuing = state.motion == code
    R = _num(words, "R")
    if R is None:
        if not continuing:
            raise LineError("R clearance plane unspecified in canned cycle", "G")
        R = state.r
    L = _num(words, "L")
    if L is None:
        repeats = 1
    else:
        if L < 0:
            raise LineError("negative L word used", "L")
        if L != int(L):
            raise LineError("non-integer value for integer: L (canned-cycle repeats)", "L")
        if L == 0:
            raise LineError("cannot do zero repeats of canned cycle (L0)", "L")
        repeats = int(L)
    Z = _num(words, lnorm)
    if Z is None:
        if not continuing:
            raise LineError(f"{lnorm} value unspecified in {pname} plane canned cycle", "G")
        Z = state.z
    u, off, pos = ctx.unit, ctx.offset, ctx.pos
    # the normal axis in program units (work coordinates), as LinuxCNC computes it
    offn = off[ic]
    current_cc = (pos[ic] - offn) / u
    if state.initial_mm is not None:
        initial_mm = state.initial_mm
    else:
        initial_mm = pos[ic]
    old_cc = (initial_mm - offn) / u
    wa, wb = _num(words, _AXES[ia]), _num(words, _AXES[ib])
    w_r, w_th = _num(words, "@"), _num(words, "^")
    polar = w_r is not None or w_th is not None
    if polar:
        if ctx.plane != "G17":
            raise LineError("polar coordinates (@ ^) in a canned cycle: only in the XY plane",
                            "@" if w_r is not None else "^")
        if wa is not None or wb is not None:
            raise LineError("cannot specify both polar coordinate and X or Y word",
                            "X" if wa is not None else "Y")
    d_r = d_th = 0.0
    if ctx.absolute:
        inc_a = inc_b = 0.0
        r, cc = R, Z
        aa = wa * u + off[ia] if wa is not None else pos[ia]
        bb = wb * u + off[ib] if wb is not None else pos[ib]
        if polar:                 # about the program origin, program units (LinuxCNC)
            px, py = (pos[0] - off[0]) / u, (pos[1] - off[1]) / u
            rad = w_r if w_r is not None else math.hypot(py, px)
            th = math.radians(w_th) if w_th is not None else math.atan2(py, px)
            aa, bb = rad * math.cos(th) * u + off[0], rad * math.sin(th) * u + off[1]
    else:
        inc_a = wa * u if wa is not None else 0.0
        inc_b = wb * u if wb is not None else 0.0
        d_r = w_r or 0.0
        d_th = math.radians(w_th) if w_th else 0.0
        r = R + old_cc
        cc = r + Z
        aa, bb = pos[ia], pos[ib]
    if r < cc:
        raise LineError(f"R less than {lnorm} in canned cycle in {pname} plane (R = {r:g}, "
                        f"{lnorm} = {cc:g} in program coordinates)", "R" if "R" in words else "G")

    new = dict(motion=code, initial_mm=initial_mm, r=R, z=Z)
    body = _bodies(code, words, ctx, state, new, u, r, cc, lmid, (la, lb))
    per_repeat = 8
    words_used = f"L{repeats}"
    if code in ("G73", "G83"):
        per_repeat += 3 * max(0.0, (r - cc) / new["q"])
        words_used += f" Q{new['q']:g}"
    if repeats * per_repeat > MAX_CYCLE_MOVES:
        raise LineError(f"{code} would make about {repeats * per_repeat:.3g} moves "
                        f"({words_used}; at most {MAX_CYCLE_MOVES} per block)",
                        "L" if repeats > 1 else "Q")
    moves: list[Move] = []
    here = list(pos)

    def to(kind, a, b, c, spindle=None):
        p = [0.0, 0.0, 0.0]
        p[ia], p[ib], p[ic] = a, b, c * u + offn
        here[:] = p
        moves.append(Move(kind, tuple(p), 0.0, spindle))

    def dwell(seconds, spindle=None):
        if seconds > 0.0:
            moves.append(Move(DWELL, tuple(here), seconds, spindle))

    if old_cc < r:        # below the R plane: straight up to it first
        to(RAPID, pos[ia], pos[ib], r)
        old_cc = current_cc = r
    clear_cc = r if ctx.retract_r else old_cc
    for rep in range(repeats):
        aa += inc_a
        bb += inc_b
        if d_r or d_th:           # G91 @ ^: the polar coordinates of the hole step each repeat
            px, py = (aa - off[0]) / u, (bb - off[1]) / u
            if px == 0.0 and py == 0.0:
                raise LineError("incremental motion with polar coordinates is indeterminate "
                                "when at the origin", "@" if d_r else "^")
            rad, th = math.hypot(py, px) + d_r, math.atan2(py, px)
            if d_th:
                th += d_th
            aa, bb = rad * math.cos(th) * u + off[0], rad * math.sin(th) * u + off[1]
        if rep == 0 and current_cc > r:
            to(RAPID, aa, bb, current_cc)
            to(RAPID, aa, bb, r)
        else:
            to(RAPID, aa, bb, clear_cc)
            if clear_cc > r:
                to(RAPID, aa, bb, r)
        body(to, dwell, aa, bb, clear_cc)
    return moves, replace(state, **new)


def _bodies(code, words, ctx, state, new, u, r, cc, lmid, offset_letters):
    """The body of one repeat of ``code``: a function (to, dwell, aa, bb, clear)."""
    inch = abs(u - 25.4) < 1e-9
    delta = G83_RAPID_DELTA_INCH if inch else G83_RAPID_DELTA_INCH * 25.4
    continuing = state.motion == code
    sp = ctx.spindle
    for letter in ("P", "Q"):
        if letter in words and letter not in _USES[code]:
            raise LineError(f"{letter} word with no canned cycle that uses it ({code} takes "
                            f"{' '.join(sorted(_USES[code])) or 'neither P nor Q'})", letter)

    def sticky(letter, name):
        v = _num(words, letter)
        if v is None:
            if not continuing and name in ("p", "q") and code not in ("G74", "G84"):
                what = "dwell time P" if letter == "P" else "Q"
                raise LineError(f"{what} word missing with {code}", "G")
            v = getattr(state, name)
        if letter == "P" and v < 0:
            raise LineError(f"negative P word used with {code} (dwell time in seconds)", "P")
        if letter == "Q" and v <= 0:
            raise LineError("negative or zero Q value used", "Q")
        new[name] = v
        return v

    if code == "G81":
        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            to(RAPID, a, b, clear)
    elif code == "G82":
        p = sticky("P", "p")

        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            dwell(p)
            to(RAPID, a, b, clear)
    elif code in ("G73", "G83"):
        q = sticky("Q", "q")
        g83 = code == "G83"

        def body(to, dwell, a, b, clear):
            depth = r - q
            while depth > cc:
                to(FEED, a, b, depth)
                if g83:
                    to(RAPID, a, b, r)
                to(RAPID, a, b, depth + delta)
                depth = depth - q
            to(FEED, a, b, cc)
            to(RAPID, a, b, clear)
    elif code in ("G74", "G84"):
        want, back = ("cw", "ccw") if code == "G84" else ("ccw", "cw")
        if sp == "off":
            raise LineError(f"spindle not turning in {code}", "G")
        if sp != want:
            raise LineError(f"spindle turning {'counterclockwise' if sp == 'ccw' else 'clockwise'} "
                            f"in {code}", "G")
        p = state.p       # LinuxCNC 2.9: G74/G84 take no P word; they dwell the sticky one

        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            dwell(p, back)
            to(FEED, a, b, clear, back)
    elif code == "G85":
        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            to(FEED, a, b, r)
            to(RAPID, a, b, clear)
    elif code == "G86":
        if sp == "off":
            raise LineError("spindle not turning in G86", "G")
        p = sticky("P", "p")

        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            dwell(p)
            to(RAPID, a, b, clear, "off")
    elif code == "G89":
        p = sticky("P", "p")

        def body(to, dwell, a, b, clear):
            to(FEED, a, b, cc)
            dwell(p)
            to(FEED, a, b, clear)
    else:  # G87
        if sp == "off":
            raise LineError("spindle not turning in G87", "G")
        l1, l2 = offset_letters
        vals = {}
        for letter, name in ((l1, l1.lower()), (l2, l2.lower()), (lmid, lmid.lower())):
            v = _num(words, letter)
            if v is None:
                if not continuing:
                    raise LineError(f"{letter} word missing with G87", "G")
                v = getattr(state, name)
            new[name] = v
            vals[letter] = v
        o1, o2 = vals[l1] * u, vals[l2] * u
        mid = vals[lmid] + cc if not ctx.absolute else vals[lmid]

        def body(to, dwell, a, b, clear):
            to(RAPID, a + o1, b + o2, r)
            to(RAPID, a + o1, b + o2, cc, "off")
            to(RAPID, a, b, cc, "off")
            to(FEED, a, b, mid)
            to(FEED, a, b, cc)
            to(RAPID, a + o1, b + o2, cc, "off")
            to(RAPID, a + o1, b + o2, clear, "off")
            to(RAPID, a, b, clear, "off")
    return body


_USES = {"G73": {"Q"}, "G74": set(), "G81": set(), "G82": {"P"}, "G83": {"Q"}, "G84": set(),
         "G85": set(), "G86": {"P"}, "G87": set(), "G89": {"P"}}
