"""tiarapost verify F.mcap [--machine F]: exit 0 only if the stream is whole, self-consistent
and physically playable (starts and ends at rest); with --machine, also made for that machine."""
from __future__ import annotations

import sys

HELP = ("check a setpoint stream: CRCs, sample times, limits, continuity, at rest at both ends "
        "(exit 0 ok, 1 invalid)")


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap", help="setpoint stream written by compile")
    parser.add_argument("--machine", metavar="F", default=None,
                        help="also check the stream against this machine file (TOML): machine "
                             "hash, servo period, limits within its dynamics, travel range "
                             "within its strokes; default: no machine check (a stream compiled "
                             "for another machine file is still verified on its own)")
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def run(args) -> int:
    from ..stream import verify_stream
    from ._common import load_machine, print_json
    from .info import readable

    machine = load_machine(args) if args.machine is not None else None
    res = verify_stream(readable(args.stream), machine=machine)
    if args.json:
        print_json({"file": args.stream, "ok": res.ok, "problem": res.problem,
                    "samples": res.samples, "duration_s": res.duration_s, "chunks": res.chunks,
                    "max_continuity_error_mm": res.max_continuity_error_mm,
                    "max_velocity_error_mm_s": res.max_velocity_error_mm_s,
                    "max_accel_step_mm_s2": res.max_accel_step_mm_s2,
                    "machine_checked": res.machine_checked, "peaks": res.peaks})
    if not res.ok:
        print(f"tiarapost verify: {res.problem}", file=sys.stderr)
        return 1
    if not args.json:
        print(f"{args.stream}: ok, {res.samples} samples, {res.duration_s:.4f} s, "
              f"{res.chunks} chunks" + (", machine file agrees" if res.machine_checked else ""))
    return 0
