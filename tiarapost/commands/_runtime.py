"""Shared options and plumbing of the motion commands (play, home, jog)."""
from __future__ import annotations

import signal

from ._common import add_machine_argument, eprint, print_json

#: ``--stg-port emulate``: the card emulator, at this base address
EMULATE = "emulate"
EMULATED_BASE = 0x300


def add_motion_arguments(parser) -> None:
    add_machine_argument(parser)
    parser.add_argument("--backend", choices=("sim", "stg"), default="sim",
                        help="sim (default): the simulator; stg: the STG-II card (root)")
    parser.add_argument("--log", metavar="L.mcap", help="write the run log (MCAP) here")
    parser.add_argument("--realtime", action="store_true",
                        help="wall-clock deadlines (+ SCHED_FIFO/mlockall when permitted); "
                             "default for sim: virtual time")
    parser.add_argument("--fault", action="append", default=[], metavar="KIND[:axis=I][:at=S]",
                        help="inject a fault into the simulator (repeatable)")
    parser.add_argument("--start", nargs=6, type=float, metavar="MM",
                        help="sim: start positions of the six slides (mm from home)")
    parser.add_argument("--no-feed-forward", action="store_true",
                        help="pure eq (4.1) as in the thesis (no velocity feed-forward)")
    parser.add_argument("--stg-port", metavar="PATH", default="/dev/port",
                        help="stg: the port-I/O device (default /dev/port); 'emulate': the "
                             "card emulator with simulated axes behind it (at --start)")
    parser.add_argument("--stg-base", metavar="ADDR", type=lambda v: int(v, 0), default=None,
                        help="stg: card base address (default: scan 0x200–0x3E0 for BRDTST)")
    parser.add_argument("--json", action="store_true", help="one JSON document on stdout")


def setup(args):
    """Machine config, runtime config, faults, realtime report, logger."""
    from ..errors import UsageError
    from ..machine import load_machine_config
    from ..runtime import RuntimeConfig, parse_fault
    from ..runtime.rt import try_realtime

    cfg = load_machine_config(args.machine)
    faults = tuple(parse_fault(f) for f in args.fault)
    if faults and args.backend != "sim":
        raise UsageError("--fault is for the simulator backend only")
    rc = RuntimeConfig(realtime=bool(args.realtime), stroke_mm=_strokes(args.machine))
    if args.no_feed_forward:
        from dataclasses import replace

        rc = replace(rc, velocity_ff=(0.0,) * 6)
    rt = try_realtime() if args.realtime else {}
    logger = None
    if args.log:
        from ..runtime.log import RunLog

        logger = RunLog(args.log, metadata={"command": args.command, "backend": args.backend,
                                            "machine_hash": cfg.hash})
    return cfg, rc, faults, rt, logger


def make(args, cfg, start_mm, faults, homed=True):
    from ..runtime.backends import make_backend

    port = None
    if args.backend == "stg" and args.stg_port == EMULATE:
        from ..runtime.backends.card_emulator import CardEmulator
        from ..runtime.backends.sim import SimBackend

        machine = SimBackend(servo=cfg.servo, initial_mm=start_mm, homed=False)
        port = CardEmulator(EMULATED_BASE, machine=machine)
    elif args.backend == "stg":
        from ..runtime.backends.stg import DevPort

        port = DevPort(args.stg_port)   # opened lazily, by the driver's first access
    return make_backend(args.backend, servo=cfg.servo, initial_mm=start_mm, faults=faults,
                        homed=homed, port=port, base=args.stg_base)


class EStopOnSigint:
    """Ctrl-C = E-stop request while the machine may move: the next cycle inhibits (brakes
    on, DACs 0, amplifiers off). A context manager; leaving it restores the previous handler.
    Pass :meth:`attach` as ``on_core`` to home/jog, or call it with the play core."""

    def __init__(self):
        self.core = None
        self._previous = None

    def attach(self, core) -> None:
        self.core = core

    def _handler(self, signum, frame):
        if self.core is not None:
            self.core.estop_requested = True
        else:   # nothing armed yet: an ordinary interrupt
            raise KeyboardInterrupt

    def __enter__(self):
        self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        signal.signal(signal.SIGINT, self._previous)
        return False


def drive(backend, work):
    """``work(estop)`` with Ctrl-C as E-stop (:class:`EStopOnSigint`); the backend is closed
    afterwards whatever happens. Returns what ``work`` returns."""
    with EStopOnSigint() as estop:
        try:
            return work(estop)
        finally:
            backend.close()


def report(args, result, rt) -> int:
    from ..runtime.rt import release_realtime

    release_realtime(rt)
    doc = result.to_json()
    if rt:
        doc["realtime"] = rt
    if args.json:
        print_json(doc)
    else:
        if doc.get("refused"):
            eprint(f"refused: {doc['refused']}")
        elif doc["completed"]:
            eprint(f"completed: {doc.get('cycles', '')} cycles; max following error (counts) "
                   f"{doc.get('max_following_error_counts', '')}")
        else:
            stop = next((e for e in reversed(doc.get("events", [])) if e["kind"] == "stop"), {})
            eprint(f"stopped by {doc['stopped_by']} at t={stop.get('t_s')} s, axis "
                   f"{stop.get('axis')}, sample {stop.get('sample')}: {stop.get('detail', '')}")
    return 0 if doc["completed"] else 1


def _strokes(machine_path):
    """Soft limits from the nominal model's strokes (Table A.10 if the model is unavailable)."""
    from ..runtime.config import TABLE_A10_STROKE_MM

    try:
        from ..machine import load_machine

        return tuple(float(s) for s in load_machine(machine_path).stroke)
    except (ImportError, AttributeError):
        return TABLE_A10_STROKE_MM
