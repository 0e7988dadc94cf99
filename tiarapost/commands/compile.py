"""tiarapost compile: part program → verified six-axis setpoint stream (MCAP)."""
from __future__ import annotations

from typing import Iterator

import sys
import time

from ..limits import DEFAULT_MAX_DURATION_S, block_times_s
from ..outputs import check_output
from ._common import (add_blocks_arguments, add_program_arguments, eprint, finite,
                      load_machine, load_program_from_args, print_json, write_blocks_json)

HELP = "compile a part program into a 0.3 ms six-axis setpoint stream (MCAP)"
#: warn before the work when the projected stream (a lower bound) is larger than this
SIZE_WARNING_BYTES = 2e9
#: the progress line is redrawn at most this often (s)
PROGRESS_INTERVAL_S = 0.2


def add_arguments(p):
    add_program_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="output stream")
    p.add_argument("--interpolation", choices=("cartesian", "joint"), default="cartesian",
                   help="cartesian (default): IK at every sample, the tool follows the path; "
                        "joint: the thesis' joint-space interpolation between block ends")
    p.add_argument("--path-tolerance", type=float, metavar="MM",
                   help="cartesian mode: the corner tolerance of G64 without P (and G64 P0); "
                   "default: the machine file's [program] path_tolerance")
    p.add_argument("--thesis-short-moves", action="store_true",
                   help="joint mode: the thesis' short-move rules verbatim (may break limits)")
    p.add_argument("--force", action="store_true",
                   help="write the stream even if the program is infeasible, for inspection "
                        "only (info, plot, Foxglove): it is marked infeasible in its metadata "
                        "and verify and play refuse it")
    p.add_argument("--time-bound", action="store_true",
                   help="also compute a lower bound on program time (toppra, no jerk limit, "
                        "same path) and report program time against it")
    p.add_argument("--max-duration", type=float, metavar="S",
                   default=DEFAULT_MAX_DURATION_S,
                   help="refuse a program whose time (a lower bound from its blocks, motion and "
                        f"dwells) passes S seconds (default {DEFAULT_MAX_DURATION_S:g} = 24 h; "
                        "inf: none)")
    p.add_argument("--json", action="store_true",
                   help="a summary as one JSON document (counts, duration, peaks, deviation, "
                        "feasibility, warnings); per-block detail with --blocks")
    add_blocks_arguments(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress line")


class Progress:
    """A one-line progress bar on a terminal (stderr); silent otherwise or with ``quiet``.

    The fraction done is the projected program time of the blocks already written (the
    writer reports the last block of each chunk) over the whole program's: it grows with the
    work and reaches 100 % only when the last sample is written, however far the real sample
    count passes the projected one (a lower bound). Shown with the samples written, the
    projected total, the rate and the time left at that rate.
    """

    def __init__(self, blocks, projected_samples: int, *, quiet: bool = False, stream=None):
        import numpy as np

        self.stream = stream or sys.stderr
        self.on = not quiet and self.stream.isatty()
        self.projected = int(projected_samples)
        cum = np.cumsum(block_times_s(blocks)) if self.on else np.zeros(0)
        self.cum = cum / cum[-1] if len(cum) and cum[-1] > 0 else cum
        self.t0 = time.monotonic()
        self.last = -1.0
        self.frac = 0.0

    def fraction(self, block: int | None) -> float:
        """Share of the program (by projected time) up to and including ``block``, < 1."""
        if block is None or not len(self.cum):
            return self.frac
        # the last block of a chunk is still in progress: count the blocks before it
        f = float(self.cum[block - 1]) if 0 < block <= len(self.cum) else 0.0
        self.frac = max(self.frac, min(f, 0.999))
        return self.frac

    def __call__(self, done: int, block: int | None = None) -> None:
        if not self.on:
            return
        frac = self.fraction(block)
        now = time.monotonic()
        if now - self.last < PROGRESS_INTERVAL_S:
            return
        self.last = now
        self._draw(done, frac, now - self.t0)

    def _draw(self, done: int, frac: float, elapsed: float) -> None:
        rate = done / elapsed if elapsed > 0 else 0.0
        left = elapsed * (1 - frac) / frac if 0 < frac < 1 else 0.0
        bar = "#" * int(30 * frac)
        self.stream.write(f"\rcompile [{bar:<30}] {100 * frac:5.1f}%  {done:,} samples "
                          f"(≥ {self.projected:,} projected)  {rate / 1e3:,.0f}k/s  "
                          f"{_hms(left)} left ")
        self.stream.flush()

    def close(self, done: int | None = None) -> None:
        """End the line; ``done``: the final sample count (drawn at 100 %)."""
        if self.on:
            if done is not None:
                self._draw(done, 1.0, time.monotonic() - self.t0)
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else \
        f"{s // 60}:{s % 60:02d}"


def run(args) -> int:
    from ..compiler import CompileOptions, compile_program
    from ..errors import InfeasibleError
    from ..limits import project

    from .. import worker

    worker.start()              # it imports while the program is parsed (tiarapost.worker)
    finite(args.max_duration, "--max-duration", positive=True, allow_inf=True)
    out = check_output(args.output, "stream")   # milliseconds, before minutes of work
    if args.blocks_json:
        check_output(args.blocks_json, "per-block JSON")
    machine = load_machine(args)
    program, text = load_program_from_args(args, machine.config)
    options = CompileOptions(interpolation=args.interpolation, force=args.force,
                             path_tolerance_mm=args.path_tolerance,
                             thesis_short_moves=args.thesis_short_moves,
                             max_duration_s=args.max_duration)
    projection = project(program.blocks, machine.servo.sample_period_s, options.max_duration_s)
    if projection.bytes > SIZE_WARNING_BYTES:
        eprint(f"warning: the stream will be at least {projection.bytes / 1e9:.1f} GB "
               f"({projection.samples:,} samples, {projection.duration_s / 3600:.2f} h of "
               f"program time) in {out}'s directory")
    progress = Progress(program.blocks, projection.samples, quiet=args.quiet)
    done = None
    try:
        # the check runs beside the interpolation (compile_program); an infeasible program
        # stops it and leaves nothing at the output
        result = compile_program(machine, program.blocks, out, program_name=program.name,
                                 program_text=text, options=options, progress=progress,
                                 projection=projection)
        done = result.samples
    except InfeasibleError as exc:
        report = exc.report
        if not hasattr(report, "table"):     # not the check's verdict
            raise
        progress.close(None)
        progress = None
        from ..check.placement import placement_of

        placement = placement_of(machine, report)
        if args.json:
            print_json({"compiled": False, "report": report.to_dict(all_blocks=args.blocks),
                        "placement": placement and placement.to_dict()})
        else:
            print(report.table())
            if placement:
                print(placement.text())
            eprint(f"{program.name}: infeasible; nothing written (--force writes it for "
                   "inspection only)")
        return 1
    finally:
        if progress is not None:
            progress.close(done)
    check = result.check
    doc, per_block = summary(result, check, projection)
    if args.time_bound:
        doc["time_bound"] = _time_bound(machine, program.blocks, options, result.duration_s)
    for w in doc["warnings"]:
        eprint(f"warning: {w}")
    if args.blocks_json:
        write_blocks_json(args.blocks_json, per_block)
    if args.json:
        if args.blocks:
            doc["blocks"] = list(per_block)
        print_json({"compiled": True, **doc})
        return 0
    if args.blocks_json:
        print(f"wrote {args.blocks_json}")
    dev = doc["deviation"]
    print(f"{out}: {result.samples:,} samples, {result.duration_s:.3f} s of motion, "
          f"{result.bytes / 1e6:.2f} MB, compiled in {result.elapsed_s:.2f} s "
          f"({doc['realtime_factor'] or 0:.0f}x real time)")
    grid = dev.get("grid_tip_mm") or 0.0
    print(f"interpolation {result.interpolation}; path deviation max {dev['max_mm']:.4g} mm "
          f"(block {dev['block']}, line {dev['line']}"
          + (f"; the stream's position grid adds ≤ {grid:.2g} mm" if grid else "") + ")")
    print("axis    peak |v| mm/s   peak |a| mm/s²   peak |j| mm/s³")
    for a in range(6):
        print(f"{a:>4} {result.peak_vel_mm_s[a]:>15.2f} {result.peak_accel_mm_s2[a]:>16.1f} "
              f"{result.peak_jerk_mm_s3[a]:>16.0f}")
    if args.time_bound:
        tb = doc["time_bound"]
        print(f"program time {tb['program_time_s']:.3f} s; lower bound (toppra, no jerk limit) "
              f"{tb['lower_bound_s']:.3f} s; ratio {tb['ratio']:.3f}")
    if not result.feasible:
        eprint(f"WARNING: {result.stream.path}: written because of --force from an infeasible "
               "program: for inspection (info, plot, Foxglove) only; verify and play refuse it")
    return 0


def summary(result, check, projection) -> tuple[dict, "Iterator[dict]"]:
    """(The ``compile --json`` summary, an iterator of per-block rows for --blocks).

    ``check``: the :class:`~tiarapost.compiler.CheckSummary` of the feasibility report. The
    summary has counts, duration, size, peaks, the deviation (without its per-block list),
    warnings and the feasibility summary; a per-block row is the block's feeds and move time
    with its largest deviation (``deviation_max_mm``)."""
    doc = result.to_dict()
    blocks = doc.pop("blocks", None) or []
    dev = dict(doc.get("deviation") or {})
    per_dev = dev.pop("per_block_max_mm", None)
    per_dev = () if per_dev is None else per_dev
    doc["deviation"] = dev
    doc["warnings"] = [str(w) for w in getattr(result, "warnings", ()) or ()]
    doc["blocks_total"] = check.blocks_total
    doc["bytes_per_sample"] = result.bytes / result.samples if result.samples else None
    doc["projected"] = projection.to_dict()
    doc["feasibility"] = check.feasibility

    def rows():
        for row in blocks:
            i = row.get("index")
            d = per_dev[i] if isinstance(i, int) and 0 <= i < len(per_dev) else None
            yield {**row, "deviation_max_mm": d}

    return doc, rows()


def _time_bound(machine, blocks, options, program_time_s: float) -> dict:
    from ..interp import InterpLimits
    from ..interp.bound import lower_bound_s

    tol = options.path_tolerance_mm or machine.program.path_tolerance_mm
    bound = lower_bound_s(machine, blocks, InterpLimits.from_machine(machine.config), tol)
    return {"program_time_s": program_time_s, "lower_bound_s": bound,
            "ratio": program_time_s / bound if bound and bound > 0 else None}
