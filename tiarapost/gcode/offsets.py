"""Coordinate systems and offsets (LinuxCNC semantics): G54–G59.3 with the XY rotation R,
G10 L2/L20, G92/G92.1/G92.2/G92.3, G52, G28/G28.1/G30/G30.1 and the parameter table.

Frames. The interpreter's position ``pos`` is the tool tip in machine frame B (mm), ``a``/``b``
the machine tilts (deg). A program point p (mm/deg, after the units) is, as in LinuxCNC's
canon (``rotate_and_offset_pos``)::

    machine_xy = Rot(R) · (p_xy + g92_xy) + g5x_xy,   machine_zab = p_zab + g92_zab + g5x_zab

with g5x the origin of the selected coordinate system, R its rotation about Z (deg) and g92
the G92/G52 offset. The stored positions of G28/G30 and the G53 coordinates are machine
coordinates of the *controlled point* (the tip of the machine file's tool, see tools.py).

Parameters are stored in machine units (mm, deg), as LinuxCNC stores them in its machine
units: #5161–#5165 G28 and #5181–#5185 G30 (X Y Z A B), #5210 G92 on, #5211–#5215 G92,
#5220 the coordinate system (1–9), #5201 + 20·k + (0 X, 1 Y, 2 Z, 3 A, 4 B, 9 R) system k.
A coordinate system is read from the table when it is selected (as LinuxCNC does).
"""
from __future__ import annotations

import math

from .codes import LineError

CS_CODES = ("G54", "G55", "G56", "G57", "G58", "G59", "G59.1", "G59.2", "G59.3")
P_G28, P_G30, P_G92_ON, P_G92, P_CS = 5161, 5181, 5210, 5211, 5220
AXES5 = "XYZAB"
_ZERO5 = (0.0, 0.0, 0.0, 0.0, 0.0)


def cs_base(k: int) -> int:
    """Parameter number of X of coordinate system k (1 = G54 … 9 = G59.3): #5221, #5241, …"""
    return 5201 + 20 * k


def init_params(it) -> None:
    """The table at program start: G54–G59 from the settings' work offsets, G54 selected,
    G28/G30 positions = the start pose (the machine's home; LinuxCNC reads them from its
    variable file, default 0)."""
    p = it.params
    for k, code in enumerate(CS_CODES, start=1):
        off = it.settings.work_offsets.get(code)
        if off is not None:
            for j in range(3):
                p.set(cs_base(k) + j, off[j])
    start = (*it.settings.start_G, it.a, it.b)
    for base in (P_G28, P_G30):
        for j in range(5):
            p.set(base + j, start[j])
    p.set(P_CS, 1)
    p.set(P_G92_ON, 0)


def select(it, k: int) -> None:
    """Make coordinate system k (1–9) current, reading its origin and R from the table."""
    base = cs_base(k)
    g = it.params.get
    it.cs = k
    it.g5x = tuple(g(base + j) for j in range(5))
    it.rot = g(base + 9)
    it.params.set(P_CS, k)
    refresh(it)


def refresh(it) -> None:
    """The combined translation of the fast path and whether it applies (no rotation, no A/B
    offset)."""
    o, q = it.g5x, it.g92
    it.offset = (o[0] + q[0], o[1] + q[1], o[2] + q[2])
    it.simple = it.rot == 0.0 and o[3] + q[3] == 0.0 and o[4] + q[4] == 0.0


def to_machine(it, p):
    """Program point p (x, y, z, a, b; mm/deg) → machine tip (x, y, z) and tilts (a, b)."""
    o, q = it.g5x, it.g92
    x, y = p[0] + q[0], p[1] + q[1]
    if it.rot:
        c, s = math.cos(math.radians(it.rot)), math.sin(math.radians(it.rot))
        x, y = c * x - s * y, s * x + c * y
    return ((x + o[0], y + o[1], p[2] + q[2] + o[2]), p[3] + q[3] + o[3], p[4] + q[4] + o[4])


def to_program(it, pos=None, a=None, b=None):
    """Machine tip and tilts (default: the current ones) → program point (x, y, z, a, b)."""
    pos = it.pos if pos is None else pos
    a = it.a if a is None else a
    b = it.b if b is None else b
    o, q = it.g5x, it.g92
    x, y = pos[0] - o[0], pos[1] - o[1]
    if it.rot:
        c, s = math.cos(math.radians(it.rot)), math.sin(math.radians(it.rot))
        x, y = c * x + s * y, -s * x + c * y
    return (x - q[0], y - q[1], pos[2] - o[2] - q[2], a - o[3] - q[3], b - o[4] - q[4])


def rotate_delta(it, dx: float, dy: float):
    """An XY increment of program coordinates in machine axes."""
    if not it.rot:
        return dx, dy
    c, s = math.cos(math.radians(it.rot)), math.sin(math.radians(it.rot))
    return c * dx - s * dy, s * dx + c * dy


def _axis_values(it, vals) -> dict[int, float]:
    """Axis words of the line → {axis index: value in mm/deg} (popped from ``vals``)."""
    out = {}
    for j, letter in enumerate(AXES5):
        v = vals.pop(letter, None)
        if v is not None:
            out[j] = float(v) * (it.unit if j < 3 else 1.0)
    return out


def _integer_p(vals, what: str, lo: int, hi: int) -> int:
    if "P" not in vals:
        raise LineError(f"P word missing with {what}", "G")
    p = float(vals.pop("P"))
    if p != int(p) or not lo <= p <= hi:
        raise LineError(f"P value out of range ({lo}-{hi}) with {what}", "P")
    return int(p)


def g10_cs(it, vals, l_word: int) -> None:
    """G10 L2 (origin of system P in machine coordinates, R rotation) / L20 (origin such that
    the current point has the given coordinates); P0 = the current system."""
    k = _integer_p(vals, f"G10 L{l_word}", 0, 9) or it.cs
    base = cs_base(k)
    given = _axis_values(it, vals)
    g, s = it.params.get, it.params.set
    if l_word == 2:
        for j, v in given.items():
            s(base + j, v)
        if "R" in vals:
            s(base + 9, float(vals.pop("R")))
    else:
        if "R" in vals:
            raise LineError("R word with G10 L20 (rotation is set with G10 L2)", "R")
        mach = (*it.pos, it.a, it.b)
        rot, q = g(base + 9), it.g92
        if rot and ({0, 1} & given.keys()):
            # LinuxCNC: the current point's X Y in system k (its rotation), the given ones
            # replacing them, then the origin that puts the point there: both X and Y change
            c, sn = math.cos(math.radians(rot)), math.sin(math.radians(rot))
            dx, dy = mach[0] - g(base), mach[1] - g(base + 1)
            ux = given.pop(0, c * dx + sn * dy - q[0]) + q[0]
            uy = given.pop(1, -sn * dx + c * dy - q[1]) + q[1]
            s(base, mach[0] - (c * ux - sn * uy))
            s(base + 1, mach[1] - (sn * ux + c * uy))
        for j, v in given.items():
            s(base + j, mach[j] - it.g92[j] - v)
    if k == it.cs:
        select(it, k)


def g92(it, vals, code: str) -> None:
    """G92 (offset so that the current point has the given coordinates), G92.1 (clear the
    offset and its parameters), G92.2 (clear, keep the parameters), G92.3 (restore them),
    G52 (the offset itself, the local coordinate system; shares G92's registers)."""
    s = it.params.set
    if code in ("G92", "G52"):
        given = _axis_values(it, vals)
        if not given:
            raise LineError(f"all axes missing with {code}", "G")
        cur = to_program(it)
        new = list(it.g92)
        for j, v in given.items():
            new[j] = v if code == "G52" else cur[j] + it.g92[j] - v
        it.g92 = tuple(new)
        for j in range(5):
            s(P_G92 + j, new[j])
        s(P_G92_ON, 1)
    elif code == "G92.1":
        it.g92 = _ZERO5
        for j in range(5):
            s(P_G92 + j, 0.0)
        s(P_G92_ON, 0)
    elif code == "G92.2":
        it.g92 = _ZERO5
        s(P_G92_ON, 0)
    else:  # G92.3
        it.g92 = tuple(it.params.get(P_G92 + j) for j in range(5))
        s(P_G92_ON, 1)
    refresh(it)


def store_home(it, code: str) -> None:
    """G28.1 / G30.1: the current controlled point and tilts into #5161… / #5181…"""
    base = P_G28 if code == "G28.1" else P_G30
    c = it.controlled()
    for j, v in enumerate((*c, it.a, it.b)):
        it.params.set(base + j, v)


def home_target(it, code: str, axes) -> tuple:
    """Controlled point (x, y, z) and tilts of G28/G30's second move: the stored position for
    the axes ``axes`` (indices; all when empty), the current one for the others."""
    base = P_G28 if code == "G28" else P_G30
    cur = (*it.controlled(), it.a, it.b)
    g = it.params.get
    t = [g(base + j) if (not axes or j in axes) else cur[j] for j in range(5)]
    return (t[0], t[1], t[2]), t[3], t[4]
