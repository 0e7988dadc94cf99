"""tiarapost verify F.mcap [--machine F]: exit 0 only if the stream is whole, self-consistent
and physically playable (starts and ends at rest); with --machine, also made for that machine.
A ``play --log`` run log is checked as a log: every CRC, rows whole and in order, the outcome
record present (and, with --machine, written for that machine)."""
from __future__ import annotations

import sys

HELP = ("check a setpoint stream: CRCs, sample times, limits, continuity, at rest at both ends "
        "(exit 0 ok, 1 invalid)")


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap",
                        help="setpoint stream written by compile, or a run log of play --log")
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

    from ..runtime.logread import is_run_log

    machine = load_machine(args) if args.machine is not None else None
    path = readable(args.stream)
    if is_run_log(path):
        return _run_log(args, path, machine)
    res = verify_stream(path, machine=machine)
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


def _run_log(args, path, machine) -> int:
    from ..errors import StreamError
    from ..runtime.logread import check_run_log, read_run_log
    from ._common import print_json

    try:
        data = read_run_log(path)
        problem = check_run_log(data)
    except StreamError as exc:
        data, problem = None, str(exc)
    if problem is None and machine is not None:
        logged = data.run.get("machine_hash")
        if logged != machine.hash:
            problem = (f"{path}: run log of machine {logged}, not {machine.hash} "
                       f"({machine.config.path})")
    if args.json:
        print_json({"file": path, "kind": "run log", "ok": problem is None, "problem": problem,
                    "rows": data.rows if data else None,
                    "duration_s": data.duration_s if data else None,
                    "machine_checked": machine is not None and problem is None})
    if problem is not None:
        print(f"tiarapost verify: {problem}", file=sys.stderr)
        return 1
    if not args.json:
        print(f"{path}: ok, run log of {data.rows} servo rows over {data.duration_s:.3f} s, "
              "every CRC and the outcome record present"
              + (", machine file agrees" if machine is not None else ""))
    return 0
