"""tiarapost compile: part program → verified six-axis setpoint stream (MCAP)."""
from __future__ import annotations

import sys

from ..limits import DEFAULT_MAX_DURATION_S
from ..outputs import check_output
from ._common import (add_program_arguments, eprint, finite, load_machine,
                      load_program_from_args, print_json)

HELP = "compile a part program into a 0.3 ms six-axis setpoint stream (MCAP)"


def add_arguments(p):
    add_program_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="output stream")
    p.add_argument("--interpolation", choices=("cartesian", "joint"), default="cartesian",
                   help="cartesian (default): IK at every sample, the tool follows the path; "
                        "joint: the thesis' joint-space interpolation between block ends")
    p.add_argument("--path-tolerance", type=float, metavar="MM",
                   help="cartesian path tolerance (default: the machine file's)")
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
    p.add_argument("--json", action="store_true", help="summary as one JSON document")


class _Progress:
    """A one-line progress bar on a terminal (stderr); silent otherwise."""

    def __init__(self, total_samples: int):
        self.total = max(int(total_samples), 1)
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int) -> None:
        if self.tty:
            frac = min(done / self.total, 1.0)
            bar = "#" * int(30 * frac)
            sys.stderr.write(f"\rcompile [{bar:<30}] {100 * frac:5.1f}%  {done:,} samples")
            sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def run(args) -> int:
    from ..check import check_program
    from ..compiler import CompileOptions, compile_program
    from ..limits import project

    finite(args.path_tolerance, "--path-tolerance", positive=True)
    finite(args.max_duration, "--max-duration", positive=True, allow_inf=True)
    out = check_output(args.output, "stream")   # milliseconds, before minutes of work
    machine = load_machine(args)
    program, text = load_program_from_args(args, machine.config)
    options = CompileOptions(interpolation=args.interpolation, force=args.force,
                             path_tolerance_mm=args.path_tolerance,
                             thesis_short_moves=args.thesis_short_moves,
                             max_duration_s=args.max_duration)
    projection = project(program.blocks, machine.servo.sample_period_s, options.max_duration_s)
    report = check_program(machine, program.blocks)
    if not report.feasible and not args.force:
        if args.json:
            print_json({"compiled": False, "report": report.to_dict()})
        else:
            eprint(report.table())
            eprint(f"{program.name}: infeasible; nothing written (--force writes it for "
                   "inspection only)")
        return 1
    progress = _Progress(projection.samples)
    try:
        result = compile_program(machine, program.blocks, out, program_name=program.name,
                                 program_text=text, options=options, progress=progress,
                                 report=report, projection=projection)
    finally:
        progress.close()
    doc = {**result.to_dict(), "projected": projection.to_dict()}
    if args.time_bound:
        doc["time_bound"] = _time_bound(machine, program.blocks, options, result.duration_s)
    if args.json:
        print_json({"compiled": True, **doc})
        return 0
    dev = doc["deviation"]
    eprint(f"{out}: {result.samples:,} samples, {result.duration_s:.3f} s of motion, "
           f"{result.bytes / 1e6:.2f} MB, compiled in {result.elapsed_s:.2f} s "
           f"({doc['realtime_factor'] or 0:.0f}x real time)")
    eprint(f"interpolation {result.interpolation}; path deviation max {dev['max_mm']:.4g} mm "
           f"(block {dev['block']}, line {dev['line']})")
    eprint("axis    peak |v| mm/s   peak |a| mm/s²   peak |j| mm/s³")
    for a in range(6):
        eprint(f"{a:>4} {result.peak_vel_mm_s[a]:>15.2f} {result.peak_accel_mm_s2[a]:>16.1f} "
               f"{result.peak_jerk_mm_s3[a]:>16.0f}")
    if args.time_bound:
        tb = doc["time_bound"]
        eprint(f"program time {tb['program_time_s']:.3f} s; lower bound (toppra, no jerk limit) "
               f"{tb['lower_bound_s']:.3f} s; ratio {tb['ratio']:.3f}")
    if not result.feasible:
        eprint(f"WARNING: {result.stream.path}: written because of --force from an infeasible "
               "program: for inspection (info, plot, Foxglove) only; verify and play refuse it")
    return 0


def _time_bound(machine, blocks, options, program_time_s: float) -> dict:
    from ..interp import InterpLimits
    from ..interp.bound import lower_bound_s

    tol = options.path_tolerance_mm or machine.program.path_tolerance_mm
    bound = lower_bound_s(machine, blocks, InterpLimits.from_machine(machine.config), tol)
    return {"program_time_s": program_time_s, "lower_bound_s": bound,
            "ratio": program_time_s / bound if bound and bound > 0 else None}
