"""Helpers shared by the command modules: machine option, JSON output."""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


#: the finest arc linearisation accepted (a 1e-92 mm tolerance underflowed the chord angle)
MIN_CHORDAL_TOLERANCE_MM = 1e-6


def finite(value, option: str, *, positive: bool = False, allow_inf: bool = False):
    """Check a float option (a number, a list of them, or ``None`` = not given): finite (or
    ``+inf`` with ``allow_inf``), and > 0 with ``positive``; returns it. Raises
    :class:`UsageError` naming ``option`` (argparse's ``type=float`` accepts ``nan``, ``inf``,
    ``1e999``). Every float option of the commands goes through here."""
    from ..errors import UsageError

    if value is None:
        return value
    for v in (value if isinstance(value, (list, tuple)) else [value]):
        ok = math.isfinite(v) or (allow_inf and v == math.inf)
        if not ok or (positive and not v > 0):
            need = "a number > 0" if positive else "a finite number"
            raise UsageError(f"{option} must be {need}, got {v!r}")
    return value


def add_machine_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--machine", metavar="F", default=None,
                        help="machine file (TOML); default: the bundled Tiara machine")


def add_program_arguments(parser: argparse.ArgumentParser) -> None:
    """PROG, --machine, --start and :func:`add_reading_arguments`: how a part program is read."""
    parser.add_argument("program", metavar="PROG",
                        help="part program: G-code, or .csv thesis blocks")
    add_machine_argument(parser)
    parser.add_argument("--start", nargs="+", type=float, metavar="V",
                        help="start pose X Y Z [NX NY NZ] in frame B (default: the machine file's)")
    add_reading_arguments(parser)


def add_reading_arguments(parser: argparse.ArgumentParser) -> None:
    """--chordal-tolerance, --setup, --tool-table, --tool-table-units, --subroutine-path: how a
    program is read, beyond its start (``batch`` gives them to every program)."""
    parser.add_argument("--chordal-tolerance", type=float, metavar="MM",
                        help="arc linearisation tolerance, mm (default: the machine file's)")
    parser.add_argument("--setup", metavar="FILE",
                        help="setup file (TOML [work_offsets] G54 = [x, y, z] ...) overriding "
                             "the machine file's work offsets")
    parser.add_argument("--tool-table", metavar="FILE",
                        help="LinuxCNC tool table (T1 P1 Z25.4 D6.35 ;comment) for "
                             "G43/M6/M61 tool lengths and G41/G42 diameters")
    parser.add_argument("--tool-table-units", choices=("mm", "inch"), default=None,
                        help="units of the tool table's lengths and diameters (default mm; "
                             "inch: a table from an inch LinuxCNC configuration)")
    parser.add_argument("--subroutine-path", action="append", metavar="DIR",
                        help="directory searched for o<name> call files name.ngc after the "
                             f"program's own (repeatable, or several joined by {os.pathsep!r}; "
                             "LinuxCNC's SUBROUTINE_PATH)")


def add_blocks_arguments(parser: argparse.ArgumentParser) -> None:
    """--blocks, --blocks-json FILE: per-block detail (a 1M-block program's is ≈ 200 MB of
    JSON, so ``--json`` prints a summary without it)."""
    parser.add_argument("--blocks", action="store_true",
                        help="with --json: include the per-block detail in the document")
    parser.add_argument("--blocks-json", metavar="FILE", default=None,
                        help="write the per-block detail to FILE (a JSON array, one block a "
                             "line)")


def write_blocks_json(path, rows) -> None:
    """Write ``rows`` (an iterable of JSON-ready dicts) to ``path`` as a JSON array, one row
    a line, streaming (atomically, like every output)."""
    from ..outputs import atomic_output

    with atomic_output(path, "w", "per-block JSON", encoding="utf-8") as fh:
        fh.write("[")
        for i, row in enumerate(rows):
            fh.write(",\n" if i else "\n")
            fh.write(json.dumps(_plain(row), allow_nan=False))
        fh.write("\n]\n")


def gcode_settings(args, cfg):
    """:class:`GcodeSettings` from the machine config and --start, --chordal-tolerance, --setup,
    --path-tolerance (what G64 without P blends to)."""
    from ..errors import UsageError
    from ..gcode import GcodeSettings, load_setup_file
    from ..gcode.ngc import MAX_WORD_VALUE

    over = {}
    start = finite(getattr(args, "start", None), "--start")
    finite(getattr(args, "chordal_tolerance", None), "--chordal-tolerance", positive=True)
    if start is not None:
        if len(start) not in (3, 6) or not all(math.isfinite(v) for v in start):
            raise UsageError("--start takes X Y Z or X Y Z NX NY NZ (finite numbers)")
        if not all(abs(v) < MAX_WORD_VALUE for v in start):
            raise UsageError(f"--start: |value| must be below {MAX_WORD_VALUE:.0e}, as a G-code "
                             "word's")
        over["start_G"] = start[:3]
        if len(start) == 6:
            if not any(start[3:]):
                raise UsageError("--start: the tool axis must be non-zero")
            over["start_n"] = start[3:]
    tol = getattr(args, "chordal_tolerance", None)
    if tol is not None:
        if not (math.isfinite(tol) and tol >= MIN_CHORDAL_TOLERANCE_MM):
            raise UsageError(f"--chordal-tolerance must be ≥ {MIN_CHORDAL_TOLERANCE_MM:g} mm")
        over["chordal_tolerance_mm"] = tol
    over["path_tolerance_mm"] = finite(getattr(args, "path_tolerance", None), "--path-tolerance",
                                       positive=True)
    setup = getattr(args, "setup", None)
    if setup is not None:
        offsets = dict(cfg.program.work_offsets)
        offsets.update(load_setup_file(setup))
        over["work_offsets"] = offsets
    over["tool_table"] = getattr(args, "tool_table", None)
    over["tool_table_units"] = getattr(args, "tool_table_units", None)
    dirs = [d for arg in getattr(args, "subroutine_path", None) or ()
            for d in arg.split(os.pathsep) if d]
    for d in dirs:
        if not os.path.isdir(d):
            raise UsageError(f"--subroutine-path {d}: not a directory")
    over["subroutine_path"] = tuple(dirs) or None
    try:
        return GcodeSettings.from_machine(cfg, **over)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def load_program_from_args(args, cfg):
    """(Program, source bytes) of ``args.program`` read with :func:`gcode_settings`; the blocks
    packed in arrays (≈ 170 B a block, not ≈ 670 B of Block objects: issue 14)."""
    from ..blocktable import load_program_compact

    program = load_program_compact(args.program, gcode_settings(args, cfg))
    with open(args.program, "rb") as fh:
        text = fh.read()
    return program, text


def load_machine(args):
    from ..machine import load_machine as _load

    return _load(getattr(args, "machine", None))


def _plain(obj):
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray) or (hasattr(obj, "tolist") and not isinstance(
            obj, (np.generic, str, bytes))):     # arrays, deviation.PerBlockMax
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def print_json(doc) -> None:
    """Write one JSON document to stdout (NaN/inf become null)."""
    json.dump(_plain(doc), sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")


def tty_progress(label: str):
    """``progress(done, total)`` drawing ``label: done/total (pct %)`` on stderr, only on a
    terminal (the workspace grid, the atlas, batch work)."""
    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty():
            sys.stderr.write(f"\r{label}: {done:,}/{total:,} ({100 * done // max(total, 1):3d}%)")
            if done == total:
                sys.stderr.write("\n")
            sys.stderr.flush()
    return progress


def eprint(*args) -> None:
    print(*args, file=sys.stderr)
