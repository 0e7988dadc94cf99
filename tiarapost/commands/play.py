"""tiarapost play: move the machine (or its simulator) along a verified setpoint stream."""
from __future__ import annotations

from ._runtime import add_motion_arguments, make, on_sigint, report, setup

HELP = "play a compiled setpoint stream on the simulator or the STG-II card"


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap")
    add_motion_arguments(parser)


def run(args) -> int:
    from ..runtime.play import check_stream, refused, run_stream
    from ..runtime.servo import ServoCore

    cfg, rc, faults, rt, logger = setup(args)
    try:
        reader, why = check_stream(args.stream, cfg.hash, cfg.servo.sample_period_s)
        if reader is None:
            return report(args, refused(why), rt)
        with reader:
            chunks = reader.chunks()
            first = next(chunks, None)
            if first is None:
                return report(args, refused("the stream has no samples"), rt)
            start = args.start if args.start else first.position[0].tolist()
            backend = make(args, cfg, start, faults)
            home_offset = None
            try:
                if args.backend == "stg":
                    from ..runtime.homing import home

                    h = home(backend, cfg.servo, rc, logger=logger)
                    if not h.completed:
                        return report(args, h, rt)
                    home_offset = h.home_offset_counts
                else:
                    backend.open()
                core = ServoCore(backend, cfg.servo, rc, faults=faults, logger=logger,
                                 home_offset=home_offset)
                on_sigint(core)

                def all_chunks():
                    yield first
                    yield from chunks

                result = run_stream(all_chunks(), backend, cfg.servo, rc, core=core,
                                    opened=True, expected_samples=reader.sample_count)
            finally:
                backend.close()
        return report(args, result, rt)
    finally:
        if logger is not None:
            logger.close()
