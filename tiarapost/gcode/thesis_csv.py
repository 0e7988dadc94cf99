"""The thesis' own block format (§5.5 ``Wr_Tp``, §5.6) as CSV, so its experiments replay exactly.

One row per linear block; ``#`` starts a comment line; the first other line is the header::

    start_x,start_y,start_z,start_nx,start_ny,start_nz,end_x,end_y,end_z,end_nx,end_ny,end_nz,feed_mm_s,move,dwell_s
    0,-100,2064,0,0,1,-33.333,-66.667,2064,0,0,1,20,single,0.05

``move`` is ``single`` (exact stop, §5.3) or ``blended`` (§5.4); an optional column
``tolerance_mm`` gives the blend path tolerance. A ``dwell_s`` > 0 becomes a dwell block after
the move (the thesis' dwell "between successive blocks"). Every block must start where the
previous one ended (within ``CONTINUITY_TOLERANCE_MM``); n is normalised (its norm must be
within ``UNIT_TOLERANCE`` of 1). The file's first start pose is used as given.
"""
from __future__ import annotations

import csv
import hashlib
import io
import math

from ..blocks import Block, Pose
from ..errors import ProgramError, ProgramErrors, UnreadableProgram
from .program import MAX_ERRORS, Program

COLUMNS = ("start_x", "start_y", "start_z", "start_nx", "start_ny", "start_nz",
           "end_x", "end_y", "end_z", "end_nx", "end_ny", "end_nz", "feed_mm_s", "move", "dwell_s")
OPTIONAL = ("tolerance_mm",)
MOVES = {"single": "exact", "blended": "blended"}
CONTINUITY_TOLERANCE_MM = 1e-6
UNIT_TOLERANCE = 1e-3


class _RowError(Exception):
    def __init__(self, column: str, message: str):
        super().__init__(message)
        self.column, self.message = column, message


def _number(row, key):
    raw = row.get(key)
    try:
        v = float(raw)
    except (TypeError, ValueError):
        raise _RowError(key, f"{key}: expected a number, got {raw!r}") from None
    if not math.isfinite(v):
        raise _RowError(key, f"{key}: must be finite")
    return v


def _unit(row, prefix):
    n = [_number(row, f"{prefix}_n{c}") for c in "xyz"]
    norm = math.sqrt(sum(c * c for c in n))
    if abs(norm - 1.0) > UNIT_TOLERANCE:
        raise _RowError(f"{prefix}_nx", f"{prefix} n = {n} is not a unit vector (|n| = {norm:.6g})")
    return tuple(c / norm for c in n)


def read_thesis_csv(path, settings=None, *, name: str | None = None) -> Program:
    """Read a thesis block CSV into a :class:`Program`. Raises :class:`ProgramErrors`."""
    shown = name or str(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise ProgramErrors([UnreadableProgram(shown, 0, 0, f"cannot read: {exc.strerror or exc}")]) from None
    text = data.decode("utf-8", errors="replace")
    lines = text.split("\n")
    errors: list[ProgramError] = []
    blocks: list[Block] = []
    header = None
    prev_end = None
    for lineno, raw in enumerate(lines, 1):
        line = raw.rstrip("\r")
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = next(csv.reader(io.StringIO(line)), [])
        cells = [c.strip() for c in cells]
        starts, pos = [], 0
        for c in line.split(","):
            starts.append(pos + len(c) - len(c.lstrip()) + 1)
            pos += len(c) + 1
        if header is None:
            missing = [c for c in COLUMNS if c not in cells]
            unknown = [c for c in cells if c not in COLUMNS + OPTIONAL]
            if missing or unknown:
                what = f"missing column(s) {missing}" if missing else f"unknown column(s) {unknown}"
                errors.append(ProgramError(shown, lineno, 1, f"bad header: {what}; expected "
                                           f"{','.join(COLUMNS)}[,tolerance_mm]", line))
                break
            header = cells
            continue
        try:
            if len(cells) != len(header):
                raise _RowError(header[0], f"expected {len(header)} fields, found {len(cells)}")
            row = dict(zip(header, cells))
            G0 = tuple(_number(row, f"start_{c}") for c in "xyz")
            G1 = tuple(_number(row, f"end_{c}") for c in "xyz")
            n0, n1 = _unit(row, "start"), _unit(row, "end")
            feed = _number(row, "feed_mm_s")
            if feed <= 0:
                raise _RowError("feed_mm_s", "feed_mm_s must be > 0")
            move = row["move"].lower()
            if move not in MOVES:
                raise _RowError("move", f"move must be 'single' or 'blended', got {row['move']!r}")
            dwell = _number(row, "dwell_s")
            if dwell < 0:
                raise _RowError("dwell_s", "dwell_s must be >= 0")
            tol = _number(row, "tolerance_mm") if row.get("tolerance_mm") else 0.0
            if tol < 0:
                raise _RowError("tolerance_mm", "tolerance_mm must be >= 0")
            if prev_end is not None and max(abs(a - b) for a, b in zip(G0, prev_end)) > CONTINUITY_TOLERANCE_MM:
                raise _RowError("start_x", f"block starts at {G0}, but the previous block ended "
                                           f"at {prev_end}")
        except _RowError as exc:
            col = starts[header.index(exc.column)] if exc.column in header and \
                header.index(exc.column) < len(starts) else 1
            errors.append(ProgramError(shown, lineno, col, exc.message, line))
            if len(errors) >= MAX_ERRORS:
                break
            continue
        start, end = Pose(G0, n0), Pose(G1, n1)
        blocks.append(Block(len(blocks), lineno, 1, "linear", start, end, feed, MOVES[move], tol))
        if dwell > 0:
            blocks.append(Block(len(blocks), lineno, 1, "dwell", end, end, 0.0, MOVES[move], tol,
                                dwell))
        prev_end = G1
    if header is None and not errors:
        errors.append(ProgramError(shown, 1, 1, "empty block file: expected the header "
                                   + ",".join(COLUMNS)))
    if errors:
        raise ProgramErrors(errors)
    return Program(tuple(blocks), shown, hashlib.sha256(data).hexdigest())
