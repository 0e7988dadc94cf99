"""tiarapost verify F.mcap: exit 0 only if the stream is whole and self-consistent."""
from __future__ import annotations

import sys

HELP = "check a setpoint stream: CRCs, sample times, limits, continuity (exit 0 ok, 1 invalid)"


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap", help="setpoint stream written by compile")
    parser.add_argument("--json", action="store_true", help="print one JSON document")


def run(args) -> int:
    from ..stream import verify_stream
    from ._common import print_json
    from .info import readable

    res = verify_stream(readable(args.stream))
    if args.json:
        print_json({"file": args.stream, "ok": res.ok, "problem": res.problem,
                    "samples": res.samples, "duration_s": res.duration_s, "chunks": res.chunks,
                    "max_continuity_error_mm": res.max_continuity_error_mm, "peaks": res.peaks})
    if not res.ok:
        print(f"tiarapost verify: {res.problem}", file=sys.stderr)
        return 1
    if not args.json:
        print(f"{args.stream}: ok, {res.samples} samples, {res.duration_s:.4f} s, "
              f"{res.chunks} chunks")
    return 0
