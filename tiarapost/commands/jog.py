"""tiarapost jog: move all six axes at once — absolute, incremental or continuous (§4.9)."""
from __future__ import annotations

from ._runtime import add_motion_arguments, drive, make, run_motion

HELP = "jog the six slides: absolute, incremental or continuous"
SIM_START_MM = (100.0,) * 6


def add_arguments(parser) -> None:
    add_motion_arguments(parser)
    g = parser.add_mutually_exclusive_group(required=True)
    g.add_argument("--absolute", nargs=6, type=float, metavar="MM", help="target positions")
    g.add_argument("--incremental", nargs=6, type=float, metavar="MM", help="moves")
    g.add_argument("--continuous", nargs=6, type=float, metavar="MM_S", help="velocities")
    parser.add_argument("--speed", type=float, default=10.0, metavar="MM_S",
                        help="peak speed of absolute/incremental jogs (default 10)")
    parser.add_argument("--duration", type=float, default=1.0, metavar="S",
                        help="how long a continuous jog runs (default 1 s)")


def run(args) -> int:
    from ..runtime.jog import jog

    mode = "absolute" if args.absolute else ("incremental" if args.incremental else "continuous")
    values = args.absolute or args.incremental or args.continuous

    def body(machine, rc, faults, logger):
        backend = make(args, machine, args.start or SIM_START_MM, faults)
        return drive(backend, lambda stop: jog(
            backend, machine.servo, mode, values, rc, speed_mm_s=args.speed,
            duration_s=args.duration, faults=faults, logger=logger, on_core=stop.attach))

    return run_motion(args, body)
