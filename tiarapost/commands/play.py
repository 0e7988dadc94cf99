"""tiarapost play: move the machine (or its simulator) along a verified setpoint stream."""
from __future__ import annotations

from ._runtime import PlayProgress, add_motion_arguments, drive, make, run_motion

HELP = "play a compiled setpoint stream on the simulator, the STG-II card or LinuxCNC's HAL"
#: play --backend stg homes first, so jogging beforehand cannot help: --approach can
STG_FAR_HINT = ("the stream does not start at home: add --approach to move there after "
                "homing (play homes first, so a jog beforehand does not help)")
#: on the simulator the carriages start where --start puts them
SIM_FAR_HINT = "omit --start to start the simulator at the stream's first setpoint"


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap")
    add_motion_arguments(parser)
    parser.add_argument("--home-speed", type=float, default=None, metavar="MM_S",
                        help="stg: speed of the homing that precedes the run (default 5)")
    parser.add_argument("--approach", action="store_true",
                        help="stg: after homing, move (absolute jog, all axes, every watchdog "
                             "on) to the stream's first setpoint; without it the stream must "
                             "start at home")
    parser.add_argument("--approach-speed", type=float, default=10.0, metavar="MM_S",
                        help="peak slide speed of --approach (default 10)")
    from ._linuxcnc import add_hal_arguments

    add_hal_arguments(parser)


def run(args) -> int:
    from .info import readable

    readable(args.stream)   # unreadable input: exit 2 before anything is opened or logged
    return run_motion(args, lambda machine, rc, faults, logger:
                      _play(args, machine, rc, faults, logger))


def _play(args, machine, rc, faults, logger):
    """Verify, then play from the same open file: what moves is what was verified."""
    from dataclasses import replace

    from ..runtime.play import check_stream, refused, run_stream

    if args.home_speed:
        rc = replace(rc, home_speed_mm_s=args.home_speed)
    reader, why = check_stream(args.stream, machine)
    if reader is None:
        return refused(why)
    with reader:
        chunks = reader.chunks()
        first = next(chunks, None)
        if first is None:
            return refused("the stream has no samples")

        def every_chunk():
            yield first
            yield from chunks

        def all_chunks(stop=None):
            shown = PlayProgress(reader.sample_count, machine.servo.sample_period_s, stop,
                                 quiet=args.quiet or args.json)
            return shown.wrap(every_chunk())

        if args.backend == "linuxcnc":   # written whole to HAL's rows file before any motion
            from ._linuxcnc import play as play_linuxcnc

            return play_linuxcnc(args, machine, rc, faults, logger, first, every_chunk(),
                                 reader.sample_count)
        if args.backend == "stg":
            start = args.start or (5.0,) * 6   # emulator only: inside the pre-home zone
        else:
            start = args.start if args.start else first.position[0].tolist()
        backend = make(args, machine, start, faults, homed=args.backend != "stg")

        def work(stop):
            if args.backend == "stg":
                return _home_then_play(args, machine, rc, logger, backend, stop, first,
                                       all_chunks(stop), reader.sample_count)
            return run_stream(all_chunks(stop), backend, machine.servo, rc, faults=faults,
                              logger=logger, expected_samples=reader.sample_count,
                              on_core=stop.attach, far_hint=SIM_FAR_HINT)

        return drive(backend, work)


def _home_then_play(args, machine, rc, logger, backend, stop, first, chunks, expected):
    """The card's counters are zeroed by its init: home first, in the same process, and keep
    the machine armed through the approach into the run (the brakes never take the load)."""
    from ..runtime.homing import home
    from ..runtime.jog import approach
    from ..runtime.play import run_stream

    h = home(backend, machine.servo, rc, logger=logger, keep_armed=True, on_core=stop.attach)
    if not h.completed:
        return h
    core = h.core
    if args.approach:
        a = approach(core, first.position[0], rc, speed_mm_s=args.approach_speed)
        if not a.completed:
            return a
    return run_stream(chunks, backend, machine.servo, rc, core=core, opened=True, armed=True,
                      expected_samples=expected, far_hint=STG_FAR_HINT)
