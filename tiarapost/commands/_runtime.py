"""Shared options and plumbing of the motion commands (play, home, jog)."""
from __future__ import annotations

import signal
import sys
import time

from ..errors import TiaraError
from ._common import add_machine_argument, eprint, finite, print_json

#: ``--stg-port emulate``: the card emulator, at this base address
EMULATE = "emulate"
EMULATED_BASE = 0x300


def add_motion_arguments(parser) -> None:
    add_machine_argument(parser)
    parser.add_argument("--backend", choices=("sim", "stg", "linuxcnc"), default="sim",
                        help="sim (default): the simulator; stg: the STG-II card (root); "
                             "linuxcnc: LinuxCNC's HAL (play only, docs/linuxcnc.md)")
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
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress line")


#: seconds between two redraws of a progress line
PROGRESS_INTERVAL_S = 0.5


class PlayProgress:
    """``play``'s progress line on a terminal (stderr): share of the stream played, stream time,
    program line, and the largest following error so far — redrawn between chunks (never in
    the servo cycle), at most every ``PROGRESS_INTERVAL_S``; silent off a terminal or with
    ``--quiet``."""

    def __init__(self, total_samples: int, period_s: float, stop=None, *, quiet=False,
                 stream=None):
        self.stream = stream or sys.stderr
        self.on = not quiet and self.stream.isatty()
        self.total = max(1, int(total_samples))
        self.period_s = period_s
        self.stop = stop
        self.last = 0.0

    def wrap(self, chunks):
        """The chunks, drawing the line as each one is handed to the servo loop."""
        for c in chunks:
            if self.on:
                self._draw(c.k0, int(c.line[0]) if len(c.line) else 0)
            yield c
        if self.on:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self, k: int, line: int) -> None:
        now = time.monotonic()
        if now - self.last < PROGRESS_INTERVAL_S:
            return
        self.last = now
        frac = min(1.0, k / self.total)
        core = getattr(self.stop, "core", None)
        fe = f"  max |following error| {max(core.max_fe):.0f} counts" if core is not None else ""
        self.stream.write(f"\rplay [{'#' * int(30 * frac):<30}] {100 * frac:5.1f}%  "
                          f"t {k * self.period_s:,.1f} / {self.total * self.period_s:,.1f} s  "
                          f"line {line}{fe} ")
        self.stream.flush()


def setup(args):
    """The machine (nominal model), runtime config, faults, realtime report, logger — every
    argument checked (and the log's directory) before anything is opened."""
    from ..errors import UsageError
    from ..machine import load_machine
    from ..runtime import RuntimeConfig, parse_fault
    from ..runtime.rt import try_realtime

    _check_numbers(args)
    machine = load_machine(args.machine)
    faults = tuple(parse_fault(f) for f in args.fault)
    if faults and args.backend not in ("sim", "linuxcnc"):
        raise UsageError("--fault is for the simulator backend only")
    rc = RuntimeConfig(realtime=bool(args.realtime),
                       stroke_mm=tuple(float(s) for s in machine.stroke))
    if args.no_feed_forward:
        from dataclasses import replace

        rc = replace(rc, velocity_ff=(0.0,) * 6)
    logger = None
    if args.log:
        from ..runtime.log import RunLog

        logger = RunLog(args.log, metadata={"command": args.command, "backend": args.backend,
                                            "machine_hash": machine.hash},
                        machine=machine, period_s=machine.servo.sample_period_s)
    rt = try_realtime() if args.realtime else {}
    return machine, rc, faults, rt, logger


#: motion arguments that must be finite numbers / finite and > 0
_FINITE = ("start", "absolute", "incremental", "continuous")
_POSITIVE = ("home_speed", "approach_speed", "speed", "duration")


def _check_numbers(args) -> None:
    """Every number a motion command moves by is finite (and speeds, durations > 0):
    ``--start nan`` would otherwise reach the servo loop."""
    for name in _FINITE + _POSITIVE:
        finite(getattr(args, name, None), "--" + name.replace("_", "-"),
               positive=name in _POSITIVE)


def make(args, machine, start_mm, faults, homed=True):
    from ..runtime.backends import make_backend

    port = None
    if args.backend == "linuxcnc":
        from ..errors import UsageError

        raise UsageError("--backend linuxcnc is for play only (docs/linuxcnc.md)")
    if args.backend == "stg" and args.stg_port == EMULATE:
        from ..runtime.backends.card_emulator import CardEmulator
        from ..runtime.backends.sim import SimBackend

        axes = SimBackend(servo=machine.servo, initial_mm=start_mm, homed=False)
        port = CardEmulator(EMULATED_BASE, machine=axes, record=False)   # nobody reads it
    elif args.backend == "stg":
        from ..runtime.backends.stg import DevPort

        port = DevPort(args.stg_port)   # opened lazily, by the driver's first access
    return make_backend(args.backend, servo=machine.servo, initial_mm=start_mm, faults=faults,
                        homed=homed, port=port, base=args.stg_base)


#: every signal that ends a run: each is an E-stop request once the machine may move
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


class StopOnSignal:
    """SIGINT, SIGTERM, SIGHUP and SIGQUIT = E-stop requests while the backend is open.

    The handler never raises (an exception in the middle of the card's init sequence or a
    register write would leave the hardware half-set): it records the signal and sets
    ``estop_requested`` on the servo core, or — before the core exists — on the core as soon
    as it is attached, so the first cycle inhibits (brakes on, DACs 0, amplifiers off). A
    context manager; leaving it restores the previous handlers. Pass :meth:`attach` as
    ``on_core`` to home/jog, or call it with the play core."""

    def __init__(self):
        self.core = None
        self.signal: str | None = None   # name of the first stop signal received
        self._previous = {}

    def attach(self, core) -> None:
        self.core = core
        if self.signal is not None:
            core.request_stop(self.signal)

    def _handler(self, signum, frame):
        name = signal.Signals(signum).name
        if self.signal is None:
            self.signal = name
        if self.core is not None:
            self.core.request_stop(name)

    def __enter__(self):
        self._previous = {s: signal.signal(s, self._handler) for s in STOP_SIGNALS}
        return self

    def __exit__(self, *exc):
        for s, h in self._previous.items():
            signal.signal(s, h)
        return False


def drive(backend, work):
    """``work(stop)`` with every stop signal as an E-stop (:class:`StopOnSignal`), and one
    stop path for every way it can end. Returns what ``work`` returns, or — when ``work``
    raised — a :class:`~tiarapost.runtime.play.RunResult` stopped by ``"error"`` (the
    machine brought to the safe state first, in the stop order). The backend is closed
    (safe state, hardware released) afterwards whatever happens.

    A signal that arrived before anything could move turns into a refused result."""
    from ..runtime.play import RunResult, refused

    with StopOnSignal() as stop:
        try:
            result = work(stop)
            if stop.signal is not None and stop.core is None:
                result = refused(f"interrupted by {stop.signal} before anything moved")
            return result
        except Exception as exc:   # noqa: BLE001 - any failure must end in the safe stop
            core = stop.core
            if core is None:
                if isinstance(exc, TiaraError):   # e.g. no card found: the CLI reports it
                    raise
                return refused(f"failed before anything moved: {type(exc).__name__}: {exc}")
            detail = f"{type(exc).__name__}: {exc}"
            _safe(lambda: core.inhibit("error", detail=detail))
            _outputs_safe(backend)     # again, step by step, should inhibit() have failed
            return RunResult(False, "error", core.k, core.budget.total, list(core.max_fe),
                             core.loop_cost_us(), events=core.events)
        except BaseException:
            if stop.core is not None:
                _safe(lambda: stop.core.inhibit("error", detail="interrupted"))
                _outputs_safe(backend)
            raise
        finally:
            _safe(backend.close)


def _outputs_safe(backend) -> None:
    """The stop order, each step tried on its own: brakes on, DACs 0, amplifiers off."""
    _safe(lambda: backend.set_brakes(True))
    _safe(lambda: backend.write_dacs([0] * 6))
    _safe(lambda: backend.set_amplifiers([False] * 6))


def _safe(action) -> None:
    """Run one step of the stop path; a failing step must not skip the next ones."""
    try:
        action()
    except Exception:   # noqa: BLE001 - the next step (close) still brings the safe state
        pass


def run_motion(args, body) -> int:
    """The frame of every motion command: :func:`setup`, ``body(machine, rc, faults, logger)``
    returning the result, the run log completed with the outcome, :func:`report`.

    A signal (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT) while nothing can move yet — e.g. during the
    stream's verification — gives a refused result, its JSON document and its log, like any
    other end of a run; once the backend is open, :func:`drive` handles signals."""
    from ..runtime.play import refused
    from ..runtime.rt import release_realtime

    machine, rc, faults, rt, logger = setup(args)
    result = None
    try:
        result = body(machine, rc, faults, logger)
    except KeyboardInterrupt as exc:   # Terminated too
        result = refused(f"interrupted by {exc or 'SIGINT'} before anything moved")
    finally:
        release_realtime(rt)           # however the run ended (a refusal raises)
        if logger is not None:
            logger.close(result.to_json() if result is not None else None)
    return report(args, result, rt)


def stop_line(doc: dict) -> str:
    """The human line of a stopped run (``RunResult.to_json()``): the watchdog, its axis and
    detail where it has them, when, and the state it left the machine in: as HAL recorded its
    outputs in the stop's period (LinuxCNC), else the stop every backend makes
    (``ServoCore.inhibit``, HAL's latch): brakes on, DACs 0, amplifiers off."""
    stop = next((e for e in reversed(doc.get("events", [])) if e["kind"] == "stop"), {})
    what = ", ".join(x for x in (
        f"axis {stop['axis']}" if stop.get("axis") is not None else "",
        str(stop.get("detail") or "")) if x)
    where = f"t = {stop['t_s']} s" if stop.get("t_s") is not None else "before the first cycle"
    if stop.get("sample") is not None and stop["sample"] >= 0:
        where += f", sample {stop['sample']}"
    line = f"stopped by {doc['stopped_by']}{f' ({what})' if what else ''} at {where}"
    hal = stop.get("hal_outputs")
    if hal:
        line += (f"; HAL then: brakes {'on' if hal['brakes_hold'] else 'RELEASED'}, DACs ≤ "
                 f"{max(abs(v) for v in hal['dac_V']):.3g} V, amplifiers "
                 f"{'ON' if hal['amplifiers_on'] else 'off'}")
    elif stop:
        line += "; brakes on, DACs 0, amplifiers off"
        if stop.get("actual_mm"):
            line += "; slides at " + " ".join(f"{a:.3f}" for a in stop["actual_mm"]) + " mm"
            homed = stop.get("homed", [True] * 6)
            if not any(homed):
                line += " from where they started (not homed)"
            elif not all(homed):
                line += (" (from home; axes " + " ".join(str(i) for i, h in enumerate(homed)
                                                         if not h) + ": from their start)")
    return line


def report(args, result, rt) -> int:
    doc = result.to_json()
    if rt:
        doc["realtime"] = rt
    if args.json:
        print_json(doc)
    else:
        if doc.get("refused"):
            eprint(f"refused: {doc['refused']}")
        elif doc["completed"] and "home_offset_counts" in doc:
            t = next((e["t_s"] for e in reversed(doc.get("events", [])) if e["kind"] == "homed"),
                     None)
            print(f"homed: all six axes{f' in {t:.1f} s' if t is not None else ''} "
                  f"({doc.get('cycles', '')} cycles); slides at "
                  + " ".join(f"{p:.3f}" for p in doc["positions_mm"]) + " mm from home; max "
                  f"following error (counts) {doc.get('max_following_error_counts', '')}")
        elif doc["completed"]:
            print(f"completed: {doc.get('cycles', '')} cycles; max following error (counts) "
                  f"{doc.get('max_following_error_counts', '')}")
        else:
            print(stop_line(doc))
    return 0 if doc["completed"] else 1
