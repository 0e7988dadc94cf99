"""tiarapost home: closed-loop homing, one axis at a time, from the pre-home zone (§4.7.2)."""
from __future__ import annotations

from ._runtime import add_motion_arguments, drive, make, run_motion

HELP = "home the six axes (closed loop, one at a time, from the pre-home zone)"
#: sim default: every carriage 20 mm from home, inside the 40 mm pre-home zone
SIM_START_MM = (20.0,) * 6


def add_arguments(parser) -> None:
    add_motion_arguments(parser)
    parser.add_argument("--mode", choices=("closed_loop", "open_loop", "to_center"),
                        default="closed_loop",
                        help="only closed_loop runs; open_loop (H_OL) and to_center "
                             "(H_TO_CENTER) are refused as unsafe (§4.7.1)")
    parser.add_argument("--speed", type=float, default=None, metavar="MM_S",
                        help="homing speed (default 5 mm/s)")


def run(args) -> int:
    from dataclasses import replace

    from ..errors import RuntimeFault
    from ..runtime.homing import home

    if args.mode != "closed_loop":   # refused before anything is opened
        raise RuntimeFault(f"{args.mode} homing refused: only closed-loop homing is safe "
                           "(§4.7.1)")

    def body(machine, rc, faults, logger):
        if args.speed:
            rc = replace(rc, home_speed_mm_s=args.speed)
        backend = make(args, machine, args.start or SIM_START_MM, faults, homed=False)
        return drive(backend, lambda stop: home(backend, machine.servo, rc, faults=faults,
                                                logger=logger, on_core=stop.attach))

    return run_motion(args, body)
