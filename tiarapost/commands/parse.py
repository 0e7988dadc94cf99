"""``tiarapost parse PROG``: read a part program (G-code or thesis block CSV), print its blocks."""
from __future__ import annotations

import time

from ._common import add_program_arguments, gcode_settings, print_json

HELP = "parse a part program (G-code .ngc or thesis block .csv) and print its 5-DOF blocks"


def add_arguments(parser) -> None:
    add_program_arguments(parser)
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="the block list as JSON")
    out.add_argument("--summary", action="store_true",
                     help="one line: block count, path length, lines/second")


def block_json(b) -> dict:
    """One block in the ``--json`` schema of issue 3."""
    return {"line": b.line, "start": {"G": list(b.start.G), "n": list(b.start.n)},
            "end": {"G": list(b.end.G), "n": list(b.end.n)}, "feed": b.feed_mm_s,
            "kind": b.kind, "blend": b.blend, "tolerance": b.tolerance_mm, "dwell": b.dwell_s}


def _summary(path: str, settings) -> str:
    import math
    import os

    from ..errors import ProgramErrors, UnreadableProgram
    from ..gcode import iter_blocks, load_program

    t0 = time.perf_counter()
    count, length, lines = 0, 0.0, 0
    if path.lower().endswith(".csv"):
        prog = load_program(path, settings)
        count, length = len(prog.blocks), prog.length_mm
        with open(path, "rb") as fh:
            lines = fh.read().count(b"\n")
    else:
        if not os.path.isfile(path):
            raise ProgramErrors([UnreadableProgram(path, 0, 0, "cannot read: no such file")])

        def counted(fh):
            nonlocal lines
            for line in fh:
                lines += 1
                yield line

        with open(path, encoding="utf-8", errors="replace", newline="") as fh:
            for b in iter_blocks(counted(fh), settings, path):
                count += 1
                s, e = b.start.G, b.end.G
                length += math.dist(s, e)
    dt = time.perf_counter() - t0
    rate = lines / dt if dt > 0 else float("inf")
    return f"{path}: {count} blocks, {length:.3f} mm path, {lines} lines in {dt:.3f} s ({rate:,.0f} lines/s)"


def _table(prog) -> str:
    rows = [f"{'#':>6} {'line':>6} {'kind':<6} {'end X':>10} {'end Y':>10} {'end Z':>10} "
            f"{'nx':>8} {'ny':>8} {'nz':>8} {'feed':>8} {'blend':<7} {'tol':>6} {'dwell':>6} stop"]
    for b in prog.blocks:
        G, n = b.end.G, b.end.n
        rows.append(f"{b.index:>6} {b.line:>6} {b.kind:<6} {G[0]:>10.4f} {G[1]:>10.4f} {G[2]:>10.4f} "
                    f"{n[0]:>8.5f} {n[1]:>8.5f} {n[2]:>8.5f} {b.feed_mm_s:>8.3f} {b.blend:<7} "
                    f"{b.tolerance_mm:>6.3g} {b.dwell_s:>6.3g} {b.stop or ''}")
    rows.append(f"{len(prog.blocks)} blocks, {prog.length_mm:.3f} mm path")
    return "\n".join(rows)


def run(args) -> int:
    from ..gcode import load_program
    from ..machine import load_machine_config

    settings = gcode_settings(args, load_machine_config(args.machine))
    if args.summary:
        print(_summary(args.program, settings))
        return 0
    prog = load_program(args.program, settings)
    if args.json:
        print_json({"blocks": [block_json(b) for b in prog.blocks]})
    else:
        print(_table(prog))
    return 0
