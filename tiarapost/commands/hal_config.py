"""tiarapost hal-config -o DIR [--simulate]: the LinuxCNC HAL + INI files for the machine file
(docs/linuxcnc.md)."""
from __future__ import annotations

HELP = ("write the LinuxCNC HAL + INI configuration (servo thread, six pid, streamer, safety "
        "chain, Appendix B I/O) for the machine file; --simulate: six simulated HAL axes")


def add_arguments(parser) -> None:
    from ._common import add_machine_argument

    parser.add_argument("-o", "--output", metavar="DIR", required=True,
                        help="directory to write tiara.hal + tiara.ini (or tiara-sim.*) into")
    parser.add_argument("--simulate", action="store_true",
                        help="the simulation variant: six axes built from HAL components "
                             "(the simulator's drives), runs without hardware")
    parser.add_argument("--no-feed-forward", action="store_true",
                        help="FF1 = 0: pure eq (4.1), as in the thesis")
    add_machine_argument(parser)


def run(args) -> int:
    import os
    from dataclasses import replace

    from ..errors import UsageError
    from ..runtime import RuntimeConfig
    from ..runtime.hal.config import write_config
    from ._common import load_machine

    if not os.path.isdir(args.output):
        raise UsageError(f"cannot write into {args.output}: no such directory")
    machine = load_machine(args)
    rc = RuntimeConfig(stroke_mm=tuple(float(s) for s in machine.stroke))
    if args.no_feed_forward:
        rc = replace(rc, velocity_ff=(0.0,) * 6)
    for path in write_config(args.output, machine, rc, simulate=args.simulate):
        print(f"wrote {path}")
    return 0
