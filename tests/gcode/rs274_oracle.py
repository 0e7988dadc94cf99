"""LinuxCNC's standalone interpreter ``rs274 -g`` as a test oracle (tests skip without it).

Two levels:

* :func:`canon` runs a program *text* and returns its motion calls as ``(kind, values)`` in
  program units, as rs274 prints them (for small unit tests of one code).
* :func:`run_file` runs a program *file* once (cached per process) and returns an
  :class:`OracleRun`: every move as a :class:`Move` in **machine coordinates, mm** — the
  tool-tip, i.e. the program point with the G92, G5x and XY-rotation offsets applied the way
  LinuxCNC's ``emccanon`` ``from_prog`` does (``R(rot)·(p + g92) + g5x``), *without* the
  tool length offset (kept apart in ``Move.tool_offset_mm``) — tilts A, B (degrees, offsets
  applied), the feed in mm/s, and for an arc its geometry (:class:`Arc`).
  :func:`compare` aligns it with tiarapost's block list and returns the differences.

Units follow ``emccanon``: a length, an offset or a feed is converted to mm with the units in
force *when rs274 prints it* (``USE_LENGTH_UNITS``), which is how LinuxCNC itself reads F before
G20/G21 on the same line. rs274 prints 4 decimals, so every comparison is at that precision
(:func:`Move.tol_mm`): half a unit of the 4th decimal of each printed term, in mm.

rs274 keeps its tool data in ``$HOME/.tool.mmap``: two at once with one HOME crash (SIGBUS), so
each run gets its own HOME. Standalone rs274 reads its tool table in inches whatever the program's units (it has no
machine-units setting); :func:`write_tool_table` writes one table in inches, which tiarapost
reads with ``tool_table_units = "inch"`` (an inch LinuxCNC configuration's table).
"""
from __future__ import annotations

import functools
import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field

import numpy as np
import pytest

RS274 = shutil.which("rs274")
needs_rs274 = pytest.mark.skipif(RS274 is None, reason="LinuxCNC's rs274 is not installed "
                                 "(Debian package linuxcnc-uspace)")
RS274_TIMEOUT_S = 60
PRINT_HALF_UNIT = 0.5e-4
"""rs274 prints 4 decimals: a printed value is within this of the true one (program units)."""
FEED_REL_TOL = 1e-6
ZERO_MOVE_MM = 1e-9
"""A block shorter than this (float noise of offset arithmetic) moves nothing."""
ANGLE_TOL_DEG = 2 * PRINT_HALF_UNIT
UNIT_MM = {"CANON_UNITS_MM": 1.0, "CANON_UNITS_INCHES": 25.4, "CANON_UNITS_CM": 10.0}
PLANE_AXES = {"CANON_PLANE_XY": (0, 1, 2), "CANON_PLANE_XZ": (2, 0, 1),
              "CANON_PLANE_YZ": (1, 2, 0)}
"""Plane → indices of (first, second, normal) axis in (X, Y, Z), as ARC_FEED orders them."""
TOOLS = range(1, 201)
"""Tools written by :func:`write_tool_table`: length 0.1·k in, diameter 0.02·k in."""

_CALL = re.compile(r"^\s*\d+ N\S* +([A-Z_0-9]+)\((.*)\)\s*$")
_NUM = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_KIND = {"STRAIGHT_TRAVERSE": "rapid", "STRAIGHT_FEED": "feed", "ARC_FEED": "arc",
         "DWELL": "dwell", "NURBS_FEED": "nurbs"}


# --------------------------------------------------------------------------- text level

def canon(text: str, tmp_path, name: str = "prog.ngc"):
    """(moves, feeds, error) of ``text`` run by ``rs274 -g``: moves ``(kind, values)`` with kind
    ``"rapid"`` | ``"feed"`` | ``"arc"`` | ``"dwell"`` | ``"nurbs"`` in program units (an arc:
    its first 6 ARC_FEED values; a dwell ``(seconds, 0, 0)``; nurbs ``None``), the feeds set
    (``SET_FEED_RATE``, units/min) and ``None`` or the message rs274 stopped on."""
    path = tmp_path / name
    path.write_text(text)
    out = subprocess.run([RS274, "-g", str(path)], capture_output=True, text=True,
                         timeout=RS274_TIMEOUT_S, cwd=tmp_path, stdin=subprocess.DEVNULL,
                         env=dict(os.environ, HOME=str(tmp_path)))
    moves, feeds = [], []
    for call, args in _calls(out.stdout):
        if call == "SET_FEED_RATE":
            feeds.append(float(args))
        kind = _KIND.get(call)
        if kind is None:
            continue
        if kind == "nurbs":
            moves.append((kind, None))
            continue
        vals = _floats(args)
        if kind == "dwell":
            moves.append((kind, (vals[0], 0.0, 0.0)))
        elif kind == "arc":
            moves.append((kind, tuple(vals[:6])))
        else:
            moves.append((kind, tuple(vals[:3])))
    return moves, feeds, _error(out.stderr)


def _calls(stdout: str):
    for raw in stdout.splitlines():
        m = _CALL.match(raw)
        if m:
            yield m.group(1), m.group(2)


def _floats(args: str) -> list[float]:
    return [float(v) for v in _NUM.findall(args)]


def _error(stderr: str) -> str | None:
    for raw in stderr.splitlines():
        s = raw.strip()
        if s and s != "executing":
            return s
    return None


# --------------------------------------------------------------------------- file level

@dataclass(frozen=True)
class Arc:
    """Geometry of an ARC_FEED, machine coordinates, mm: start and end point, centre (in the
    start's plane), unit normal of the plane, signed sweep (rad, positive = CCW about the
    normal, turns included), start and end radius, and the print precision of the start (the
    previous move's, which may have been printed in other units)."""

    start_mm: tuple
    center_mm: tuple
    normal: tuple
    sweep_rad: float
    r_start_mm: float
    r_end_mm: float
    start_tol_mm: float = 0.0
    turns: int = 1


@dataclass(frozen=True)
class Move:
    """One motion call of rs274. ``kind``: ``"rapid"`` | ``"linear"`` | ``"arc"``;
    ``end_mm`` tool tip, machine coordinates (offsets applied, tool length not); ``ab_deg``,
    ``c_deg`` tilts (offsets applied); ``feed_mm_s`` the feed in force (``None`` for rapids);
    ``tol_mm`` the print precision of ``end_mm``; ``out_line`` the line of rs274's output."""

    kind: str
    out_line: int
    end_mm: tuple
    ab_deg: tuple
    c_deg: float
    feed_mm_s: float | None
    tol_mm: float
    tool_offset_mm: tuple = (0.0, 0.0, 0.0)
    arc: Arc | None = None
    text: str = ""


@dataclass(frozen=True)
class OracleRun:
    """rs274 on one file: ``returncode`` (0 = ran to the end), ``error`` (its message or
    ``None``), the moves, the names of every canonical call made, and ``stopped_at`` = the
    first call the oracle cannot follow (``STRAIGHT_PROBE``, ``RIGID_TAP``), after which no
    move is recorded. A spline (``NURBS_FEED``: rs274 prints neither its points nor its end)
    is a move of kind ``"spline"`` with an unknown end: :func:`compare` takes tiarapost's
    blocks of its source line and checks from the next move on."""

    path: str
    returncode: int
    error: str | None
    moves: tuple
    calls: frozenset
    stopped_at: str | None = None

    @property
    def ran_to_end(self) -> bool:
        return self.returncode == 0


def write_tool_table(directory) -> str:
    """The table of :data:`TOOLS` in ``directory``, in inches (rs274's and tiarapost's)."""
    path = os.path.join(directory, "tools.tbl")
    with open(path, "w") as fh:
        for k in TOOLS:
            fh.write(f"T{k} P{k} Z{0.1 * k:.4f} D{0.02 * k:.4f} ;tool {k}\n")
    return path


@functools.lru_cache(maxsize=None)
def _workdir() -> str:
    return tempfile.mkdtemp(prefix="rs274-oracle-")


def tool_table() -> str:
    """The tool table (written once per process)."""
    return _tool_table_cached()


@functools.lru_cache(maxsize=None)
def _tool_table_cached() -> str:
    return write_tool_table(_workdir())


def prefetch(paths, workers: int = 2) -> None:
    """Run rs274 on ``paths`` ahead, ``workers`` at a time (fills :func:`run_file`'s cache)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(run_file, paths))


def run_file(path, subroutine_path=()) -> OracleRun:
    """rs274 on the file ``path`` (cached per process on the path, its size and mtime)."""
    path = os.path.abspath(str(path))
    st = os.stat(path)
    return _run_cached(path, st.st_size, st.st_mtime_ns, tuple(str(d) for d in subroutine_path))


CACHE_DIR = os.environ.get("TIARAPOST_RS274_CACHE") or os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", ".pytest_cache", "rs274-oracle")
"""rs274's raw output is kept here between runs (``.pytest_cache``, ignored by git), keyed by
the program's bytes, the rs274 binary, the tool table and the search path (a called subroutine
file is not in the key: the shipped ones do not change, test programs are new files)."""
CACHE_VERSION = "2"


def _cache_key(path: str, dirs: tuple, table: str) -> str | None:
    import hashlib

    try:
        with open(path, "rb") as fh:
            body = fh.read()
        st = os.stat(RS274)
    except OSError:
        return None
    h = hashlib.sha256(body)
    h.update(repr((CACHE_VERSION, RS274, st.st_size, st.st_mtime_ns, dirs, table)).encode())
    return h.hexdigest()


def _raw_run(path: str, dirs: tuple) -> tuple[int, str, str]:
    """(returncode, stdout, stderr) of rs274 on ``path``, from the cache when there."""
    import gzip
    import json

    rs_tbl = tool_table()
    with open(rs_tbl) as fh:
        key = _cache_key(path, dirs, fh.read())
    cached = os.path.join(CACHE_DIR, f"{key}.json.gz") if key else None
    if cached and os.path.exists(cached):
        try:
            with gzip.open(cached, "rt") as fh:
                d = json.load(fh)
            return d["rc"], d["stdout"], d["stderr"]
        except (OSError, ValueError, KeyError):
            pass
    work = tempfile.mkdtemp(dir=_workdir())
    ini = os.path.join(work, "oracle.ini")
    with open(ini, "w") as fh:
        fh.write("[RS274NGC]\nPARAMETER_FILE = oracle.var\n"
                 f"SUBROUTINE_PATH = {':'.join(dirs)}\n")
    try:
        # -b: block delete on, LinuxCNC's default (standalone rs274's is off)
        out = subprocess.run([RS274, "-i", ini, "-t", rs_tbl, "-b", "-g", path],
                             capture_output=True,
                             text=True, timeout=RS274_TIMEOUT_S, cwd=work,
                             stdin=subprocess.DEVNULL, errors="replace",
                             env=dict(os.environ, HOME=work))  # its tool data: $HOME/.tool.mmap
        rc, stdout, stderr = out.returncode, out.stdout, out.stderr
    except subprocess.TimeoutExpired:
        return -1, "", f"rs274 did not finish in {RS274_TIMEOUT_S} s"
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if cached and rc >= 0:
        try:
            os.makedirs(CACHE_DIR, exist_ok=True)
            tmp = f"{cached}.{os.getpid()}.tmp"
            with gzip.open(tmp, "wt") as fh:
                json.dump({"rc": rc, "stdout": stdout, "stderr": stderr}, fh)
            os.replace(tmp, cached)
        except OSError:
            pass
    return rc, stdout, stderr


@functools.lru_cache(maxsize=None)
def _run_cached(path: str, _size: int, _mtime: int, subroutine_path: tuple) -> OracleRun:
    rc, stdout, stderr = _raw_run(path, (os.path.dirname(path),) + subroutine_path)
    err = _error(stderr)
    if rc < 0 and err is None:
        err = f"rs274 crashed (signal {-rc})"
    elif rc > 128 and err is None:
        err = f"rs274 crashed (exit {rc})"
    moves, calls, stopped = parse_canon(stdout)
    return OracleRun(path, rc, err, tuple(moves), frozenset(calls), stopped)


def arc_geometry(start, center, end, normal, turns: int, start_tol_mm: float = 0.0) -> Arc:
    """An :class:`Arc` from its start, centre (any point on the axis), end (machine mm), plane
    normal and rs274's rotation count (sign = direction about the normal)."""
    start, end, normal = np.asarray(start, float), np.asarray(end, float), np.asarray(normal)
    cen = np.asarray(center, float)
    cen = cen + normal * float(normal @ (start - cen))
    u, w = start - cen, end - cen
    u, w = u - normal * (normal @ u), w - normal * (normal @ w)
    ang = math.atan2(float(normal @ np.cross(u, w)), float(u @ w))
    sweep = ang % (2 * math.pi) if turns > 0 else -((-ang) % (2 * math.pi))
    if abs(sweep) < 1e-12 or float(np.linalg.norm(u - w)) < 1e-12:   # a full circle
        sweep = math.copysign(2 * math.pi, turns)
    sweep += math.copysign(2 * math.pi * (abs(turns) - 1), turns)
    return Arc(tuple(start), tuple(cen), tuple(normal), sweep, float(np.linalg.norm(u)),
               float(np.linalg.norm(w)), start_tol_mm, turns)


def _rot(theta_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(theta_deg)), math.sin(math.radians(theta_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def parse_canon(stdout: str):
    """(moves, call names, stopped_at) of rs274's printed canonical calls (see module doc)."""
    unit = 1.0
    g5x = np.zeros(6)
    g92 = np.zeros(6)
    g5x_tol = g92_tol = 0.0
    rot_deg = 0.0
    tool = np.zeros(3)
    feed = 0.0
    plane = PLANE_AXES["CANON_PLANE_XY"]
    pos = np.zeros(3)          # machine mm
    pos_tol = 0.0
    ab = np.zeros(2)
    moves, calls, stopped = [], set(), None

    def to_machine(p_prog_units: np.ndarray) -> np.ndarray:
        p = p_prog_units * unit + g92[:3]
        return _rot(rot_deg) @ p + g5x[:3]

    def tol_of(p_machine: np.ndarray) -> float:
        t = PRINT_HALF_UNIT * unit + g92_tol + g5x_tol
        if rot_deg:
            t = t * math.sqrt(2.0) + float(np.linalg.norm(p_machine[:2])) * math.radians(
                PRINT_HALF_UNIT)
        return t + 1e-9

    for lineno, raw in enumerate(stdout.splitlines(), 1):
        m = _CALL.match(raw)
        if not m:
            continue
        call, args = m.groups()
        calls.add(call)
        if stopped:
            continue
        if call == "USE_LENGTH_UNITS":
            unit = UNIT_MM[args.strip()]
        elif call == "SET_G5X_OFFSET":
            v = _floats(args)[1:7]
            g5x = np.array(v[:3] + [0.0] * 3) * unit
            g5x[3:] = v[3:6]
            g5x_tol = PRINT_HALF_UNIT * unit if any(v[:3]) else 0.0
        elif call == "SET_G92_OFFSET":
            v = _floats(args)[:6]
            g92 = np.array(v, dtype=float)
            g92[:3] *= unit
            g92_tol = PRINT_HALF_UNIT * unit if any(v[:3]) else 0.0
        elif call == "SET_XY_ROTATION":
            rot_deg = float(args)
        elif call == "USE_TOOL_LENGTH_OFFSET":
            tool = np.array(_floats(args)[:3]) * unit
        elif call == "SET_FEED_RATE":
            feed = float(args) * unit / 60.0
        elif call == "SELECT_PLANE":
            plane = PLANE_AXES[args.strip()]
        elif call in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED", "ARC_FEED"):
            v = _floats(args)
            arc = None
            if call == "ARC_FEED":
                e1, e2, c1, c2, turns, e_ax = v[:6]
                a, b, c = v[6:9]
                i1, i2, i3 = plane
                end_p, cen_p = np.zeros(3), np.zeros(3)
                end_p[[i1, i2, i3]] = e1, e2, e_ax
                end = to_machine(end_p)
                normal = np.zeros(3)
                normal[i3] = 1.0
                normal = _rot(rot_deg) @ normal
                # the centre, in the start point's plane
                cen_p[[i1, i2]] = c1, c2
                if np.all(np.isfinite(pos)):
                    arc = arc_geometry(pos, to_machine(cen_p), end, normal, int(round(turns)),
                                       pos_tol)
                else:   # after a spline: the start is tiarapost's (``compare``)
                    arc = Arc(tuple(pos), tuple(to_machine(cen_p)), tuple(normal), math.nan,
                              math.nan, math.nan, pos_tol, int(round(turns)))
                kind = "arc"
            else:
                end = to_machine(np.array(v[:3]))
                a, b, c = v[3:6]
                kind = "rapid" if call == "STRAIGHT_TRAVERSE" else "linear"
            new_ab = np.array([a + g92[3] + g5x[3], b + g92[4] + g5x[4]])
            tol = tol_of(end)
            moves.append(Move(kind, lineno, tuple(end), tuple(new_ab), c + g92[5] + g5x[5],
                              None if kind == "rapid" else feed, tol, tuple(tool), arc,
                              raw.strip()))
            pos, ab, pos_tol = end, new_ab, tol
        elif call == "NURBS_FEED":
            # a spline: rs274 prints neither its points nor its end; the next move's start is
            # unknown (``compare`` takes tiarapost's)
            moves.append(Move("spline", lineno, (math.nan,) * 3, tuple(ab), 0.0, feed, 0.0,
                              tuple(tool), None, raw.strip()))
            pos = np.full(3, math.nan)
        elif call in ("STRAIGHT_PROBE", "RIGID_TAP", "SPLINE_FEED"):
            stopped = call
    return moves, calls, stopped


# --------------------------------------------------------------------------- comparison

@dataclass
class Comparison:
    """Result of :func:`compare`: ``matched`` moves, and the differences (the first few in
    ``mismatches``, as text, ``n_mismatched`` in all)."""

    matched: int = 0
    splines: int = 0
    n_mismatched: int = 0
    mismatches: list = field(default_factory=list)
    max_err_mm: float = 0.0

    MAX_KEPT = 5

    def bad(self, text: str) -> None:
        self.n_mismatched += 1
        if len(self.mismatches) < self.MAX_KEPT:
            self.mismatches.append(text)

    @property
    def ok(self) -> bool:
        return self.n_mismatched == 0


def _n_of(ab_deg) -> np.ndarray:
    from tiarapost.gcode import tool_axis

    return np.asarray(tool_axis(float(ab_deg[0]), float(ab_deg[1])))


def _same_pose(p, q, ab_p, ab_q, tol) -> bool:
    return (float(np.max(np.abs(np.subtract(p, q)))) <= tol
            and float(np.max(np.abs(np.subtract(ab_p, ab_q)))) <= ANGLE_TOL_DEG)


def compare(run: OracleRun, blocks, chordal_tolerance_mm: float = 0.001, *,
            controlled: bool = False) -> Comparison:
    """Align rs274's moves with tiarapost's blocks and compare end points (at rs274's print
    precision), tool axes and feeds (relative :data:`FEED_REL_TOL`, at least the print
    precision). A zero-length straight move (same pose as before) is dropped on both sides (a
    move that moves nothing: tiarapost emits no block). An arc is matched with the run of
    tiarapost's ``"arc"`` chords that sweeps the same angle; every chord end must lie on the arc
    (radius interpolated from start to end, as LinuxCNC's spiral) and the last one at its end.

    ``controlled=True``: the blocks carry the controlled point (programmed tip − L·n, with
    ``Block.tool_length_mm`` = L, docs/gcode.md "Tools"); their tip is compared, and L with
    rs274's tool length offset. Otherwise the blocks' poses are taken as the tips."""
    res = Comparison()
    ours = [_tip(b) if controlled else b for b in blocks if b.kind != "dwell"]
    j = 0
    prev = np.zeros(3)
    prev_tol = 0.0
    prev_ab = np.zeros(2)
    tip = "%s: rs274 output line %d `%s`; tiarapost line %s: %s"

    def skip_zero(j):
        while (j < len(ours) and ours[j].kind != "arc"
               and np.allclose(ours[j].start.G, ours[j].end.G, rtol=0, atol=ZERO_MOVE_MM)
               and np.allclose(ours[j].start.n, ours[j].end.n, rtol=0, atol=1e-12)):
            j += 1
        return j

    for mv in run.moves:
        # both ends are rounded (and offsets set in between may be): either's precision counts
        if mv.kind != "arc" and _same_pose(mv.end_mm, prev, mv.ab_deg, prev_ab,
                                           mv.tol_mm + prev_tol):
            prev, prev_ab = np.asarray(mv.end_mm), np.asarray(mv.ab_deg)
            continue
        prev_tol = mv.tol_mm
        j = skip_zero(j)
        if j >= len(ours):
            res.bad(f"rs274 output line {mv.out_line} `{mv.text}`: tiarapost has no more blocks")
            break
        if mv.kind == "spline":
            # rs274 prints no spline geometry: take tiarapost's blocks of that source line
            line = ours[j].line
            while j < len(ours) and ours[j].line == line and ours[j].kind != "rapid":
                j += 1
            res.splines += 1
            prev, prev_ab = np.asarray(ours[j - 1].end.G), np.asarray(mv.ab_deg)
            continue
        if mv.kind == "arc":
            if not np.all(np.isfinite(mv.arc.start_mm)):
                from dataclasses import replace as _replace

                mv = _replace(mv, arc=arc_geometry(ours[j].start.G, mv.arc.center_mm, mv.end_mm,
                                                   mv.arc.normal, mv.arc.turns,
                                                   mv.arc.start_tol_mm))
            j, last, err = _match_arc(mv, ours, j, chordal_tolerance_mm)
            if err:
                res.bad(tip % ("arc", mv.out_line, mv.text, ours[last].line, err))
                prev, prev_ab = np.asarray(mv.end_mm), np.asarray(mv.ab_deg)
                continue
            blk = ours[last]
        else:
            blk = ours[j]
            j += 1
            if blk.kind != mv.kind:
                res.bad(tip % ("kind", mv.out_line, mv.text, blk.line,
                               f"a {blk.kind} block, rs274 a {mv.kind} move"))
        errs = _check_end(mv, blk, res)
        if errs:
            res.bad(tip % ("end", mv.out_line, mv.text, blk.line, "; ".join(errs)))
        else:
            res.matched += 1
        prev, prev_ab = np.asarray(mv.end_mm), np.asarray(mv.ab_deg)
    j = skip_zero(j)
    if j < len(ours) and res.ok and run.stopped_at is None:
        res.bad(f"tiarapost has {len(ours) - j} more blocks than rs274 has moves, the first "
                f"from line {ours[j].line} ending at {_fmt(ours[j].end.G)}")
    return res


def _tip(blk):
    """``blk`` with its poses moved from the controlled point to the programmed tip."""
    from types import SimpleNamespace

    from tiarapost.blocks import Pose

    length = getattr(blk, "tool_length_mm", 0.0)
    if not length:
        return blk

    def tip(p):
        return Pose(tuple(g + length * k for g, k in zip(p.G, p.n)), p.n)

    return SimpleNamespace(kind=blk.kind, line=blk.line, start=tip(blk.start), end=tip(blk.end),
                           feed_mm_s=blk.feed_mm_s, tool_length_mm=length)


def _fmt(v, nd: int = 5) -> str:
    return "(" + ", ".join(f"{float(x):.{nd}f}" for x in v) + ")"


def _check_end(mv: Move, blk, res: Comparison) -> list[str]:
    errs = []
    d = float(np.max(np.abs(np.subtract(blk.end.G, mv.end_mm))))
    res.max_err_mm = max(res.max_err_mm, d)
    if d > mv.tol_mm:
        errs.append(f"end {_fmt(blk.end.G)} != rs274 "
                    f"{_fmt(mv.end_mm)} (|d| {d:.2e} mm > {mv.tol_mm:.1e})")
    if abs(mv.c_deg) > ANGLE_TOL_DEG:
        errs.append(f"rs274 moves C to {mv.c_deg} deg, tiarapost accepted it")
    dn = float(np.max(np.abs(np.subtract(blk.end.n, _n_of(mv.ab_deg)))))
    if dn > math.radians(ANGLE_TOL_DEG) * 2:
        errs.append(f"tool axis {_fmt(blk.end.n, 6)} != n(A, B) of rs274 "
                    f"A{mv.ab_deg[0]:.4f} B{mv.ab_deg[1]:.4f}")
    length = getattr(blk, "tool_length_mm", 0.0)
    if length and abs(length - mv.tool_offset_mm[2]) > mv.tol_mm:
        errs.append(f"tool length {length:.5f} mm != rs274's offset {mv.tool_offset_mm[2]:.5f}")
    if mv.feed_mm_s is not None:
        f_tol = max(FEED_REL_TOL * mv.feed_mm_s, PRINT_HALF_UNIT * 25.4 / 60.0)
        if abs(blk.feed_mm_s - mv.feed_mm_s) > f_tol:
            errs.append(f"feed {blk.feed_mm_s:.6g} mm/s != rs274 {mv.feed_mm_s:.6g} mm/s")
    return errs


def _match_arc(mv: Move, ours, j: int, chordal_tolerance_mm: float):
    """(next j, index of the last chord, error or None): consume tiarapost's ``"arc"`` chords
    from ``j`` until their summed signed angle about the centre reaches the arc's sweep."""
    arc = mv.arc
    c, nrm = np.asarray(arc.center_mm), np.asarray(arc.normal)
    s = np.asarray(arc.start_mm)
    e = np.asarray(mv.end_mm)
    total = abs(arc.sweep_rad)
    radius = max(arc.r_start_mm, arc.r_end_mm, 1e-9)
    t = max(mv.tol_mm, arc.start_tol_mm)
    ang_tol = 4 * t / radius + 1e-9  # start, end and centre are rounded
    r_tol = 5 * t + 1e-9  # a chord end vs the printed start, end and centre
    # between the ends the fraction of the sweep is known to ang_tol / total only
    frac_tol = ang_tol / total if total else 1.0
    dr_tol = abs(arc.r_end_mm - arc.r_start_mm) * frac_tol
    dax_tol = abs(float(nrm @ e) - float(nrm @ s)) * frac_tol
    acc, k = 0.0, j
    if ours[k].kind != "arc":
        return j + 1, j, f"a {ours[k].kind} block, rs274 an arc"
    line = ours[k].line

    def chord_angle(blk) -> float:
        u = np.subtract(blk.start.G, c)
        w = np.subtract(blk.end.G, c)
        u, w = u - nrm * (nrm @ u), w - nrm * (nrm @ w)
        return math.atan2(float(nrm @ np.cross(u, w)), float(u @ w))

    while k < len(ours) and ours[k].kind == "arc" and ours[k].line == line:
        if k > j and abs(abs(acc + chord_angle(ours[k])) - total) >= abs(abs(acc) - total):
            break  # the next chord takes the sweep further from rs274's: the arc ended
        acc += chord_angle(ours[k])
        frac = min(abs(acc) / total, 1.0) if total else 1.0
        r_exp = arc.r_start_mm + (arc.r_end_mm - arc.r_start_mm) * frac
        w = np.subtract(ours[k].end.G, c)
        r = float(np.linalg.norm(w - nrm * (nrm @ w)))
        ax_exp = float(nrm @ s) + (float(nrm @ e) - float(nrm @ s)) * frac
        ax = float(nrm @ np.asarray(ours[k].end.G))
        if abs(r - r_exp) > r_tol + dr_tol or abs(ax - ax_exp) > r_tol + dax_tol:
            return k + 1, k, (f"chord end {_fmt(ours[k].end.G)} is off the arc (radius "
                              f"{r:.5f} mm, expected {r_exp:.5f}; axial {ax:.5f}, expected "
                              f"{ax_exp:.5f})")
        k += 1
    if abs(acc - arc.sweep_rad) > ang_tol:
        return k, k - 1, (f"its chords sweep {math.degrees(acc):.4f} deg, rs274's arc "
                          f"{math.degrees(arc.sweep_rad):.4f} deg")
    return k, k - 1, None


# --------------------------------------------------------------------------- tiarapost's side

UNSUPPORTED_WORDS = re.compile(r"not supported|unsupported|not programmable|cannot|can't|"
                               r"hexapod|refused|not available|no probe|lathe|threading|"
                               r"probing|on this machine", re.IGNORECASE)
"""A rejection whose message says one of these names a feature tiarapost does not do (as
opposed to calling a program rs274 runs malformed)."""


@dataclass(frozen=True)
class Ours:
    """tiarapost on one file: ``blocks`` (``None`` if rejected), the first error message, and
    whether that message names an unsupported feature (:data:`UNSUPPORTED_WORDS`)."""

    blocks: tuple | None
    error: str | None
    unsupported: bool
    chordal_tolerance_mm: float


def oracle_settings(subroutine_path=()):
    """tiarapost's settings matching rs274's start: at machine (0, 0, 0), tool axis +Z, no work
    offsets, the inch tool table of :func:`tool_table`, as rs274 reads it."""
    from tiarapost.gcode import GcodeSettings

    return GcodeSettings(start_G=(0.0, 0.0, 0.0), start_n=(0.0, 0.0, 1.0), work_offsets={},
                         tool_table=tool_table(), tool_table_units="inch",
                         subroutine_path=tuple(str(d) for d in subroutine_path))


def run_ours(path, subroutine_path=()) -> Ours:
    """tiarapost's ``parse_program`` on ``path`` with :func:`oracle_settings`."""
    from tiarapost.errors import TiaraError
    from tiarapost.gcode import parse_program

    path = os.path.abspath(str(path))
    settings = oracle_settings((os.path.dirname(path),) + tuple(subroutine_path))
    try:
        prog = parse_program(path, settings)
    except TiaraError as exc:
        first = (getattr(exc, "errors", None) or [exc])[0]
        msg = (f"{os.path.basename(path)}:{getattr(first, 'line', 0)}:"
               f"{getattr(first, 'column', 0)}: {getattr(first, 'message', str(first))}")
        src = (getattr(first, "source_line", "") or "").strip()
        if src:
            msg += f"  [{src[:80]}]"
        return Ours(None, msg, bool(UNSUPPORTED_WORDS.search(getattr(first, "message", str(first)))),
                    settings.chordal_tolerance_mm)
    return Ours(prog.blocks, None, False, settings.chordal_tolerance_mm)


# --------------------------------------------------------------------------- the corpus

SHIPPED_ROOTS = ("/usr/share/linuxcnc/ncfiles", "/usr/share/doc/linuxcnc/examples")
"""Where Debian's linuxcnc-uspace puts LinuxCNC's sample programs."""
HERE = os.path.dirname(os.path.abspath(__file__))
OWN_PROGRAMS = os.path.join(HERE, "ngc")
EXAMPLES = os.path.normpath(os.path.join(HERE, "..", "..", "examples"))
_LATHE = re.compile(r"\bG\s*0*(?:7|8|7[0-6])\b(?![.\d])", re.IGNORECASE)
_COMMENT = re.compile(r"\([^)]*\)|;.*")


_TOOL_DIRECTION = ("a tool length change followed by moves that do not name Z: tiarapost's tool "
                   "points along +n, LinuxCNC's along -Z, so the programmed tip moves the other "
                   "way (docs/gcode.md, Tools)")
BY_DESIGN = {
    "ncfiles/skeleton.ngc": _TOOL_DIRECTION + " (T1 M06 G43 H1, then G0 X1 Y1; standalone rs274 "
                            "also keeps the tip after an M6 on the G43 line)",
    "ncfiles/gmoccapy_2_tools_with_cutter_radius_compensation.ngc":
        _TOOL_DIRECTION + " (T3 M6, G43, then G0 X50 Y50)",
}
"""Shipped files whose difference from rs274 is by design (key: path under /usr/share/linuxcnc
or /usr/share/doc/linuxcnc/examples), with the reason."""


def by_design(path: str) -> str | None:
    """Why ``path`` differs from rs274 by design, or ``None``."""
    for key, why in BY_DESIGN.items():
        if path.endswith("/" + key):
            return why
    return None


def shipped_files() -> list[str]:
    """Every ``.ngc`` / ``.nc`` file under :data:`SHIPPED_ROOTS`, sorted."""
    out = []
    for root in SHIPPED_ROOTS:
        for d, _dirs, files in os.walk(root):
            out += [os.path.join(d, f) for f in files if f.lower().endswith((".ngc", ".nc"))]
    return sorted(out)


def own_files() -> list[str]:
    """tiarapost's examples and the oracle's own programs (``tests/gcode/ngc``)."""
    out = []
    for d in (EXAMPLES, OWN_PROGRAMS):
        if os.path.isdir(d):
            out += sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".ngc"))
    return out


def excluded(path: str, run: OracleRun) -> str | None:
    """Why a shipped file is not a mill program rs274 runs to the end (``None``: it is)."""
    if not run.ran_to_end:
        return f"rs274 stops: {run.error or f'exit {run.returncode}'}"
    if "lathe" in path.lower():
        return "lathe program"
    if "STRAIGHT_PROBE" in run.calls:
        return "probing (G38.x)"
    with open(path, errors="replace") as fh:
        if any(_LATHE.search(_COMMENT.sub("", line)) for line in fh):
            return "lathe program (G7/G8, G70-G76)"
    if not run.moves and run.stopped_at is None:
        return "no motion (a subroutine, macro or setup file)"
    return None
