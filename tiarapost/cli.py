"""Command line: argument parsing and exit codes only.

Each subcommand lives in ``tiarapost/commands/<name>.py`` and provides

* ``HELP``: a one-line description,
* ``add_arguments(parser)``: its arguments,
* ``run(args) -> int``: the work, returning the exit code.

Command modules must import heavy modules (matplotlib, toppra, the card driver) inside ``run``,
so that ``tiarapost --help`` and ``tiarapost parse`` start fast. Every :class:`TiaraError` is
printed as one message on stderr and mapped to its exit code; nothing prints a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys

from . import __version__
from .errors import Terminated, TiaraError, UsageError

#: signals that end a run the way Ctrl-C does: as an exception, so every ``finally`` runs
#: (temp files removed, the machine brought to the safe state, logs and JSON written)
TERMINATING_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)

DESCRIPTION = ("tiarapost: part program -> feasibility check -> jerk-limited setpoint stream "
               "(MCAP) -> playback, for the Tiara hexapod")

# subcommand name -> module under tiarapost.commands
COMMANDS: dict[str, str] = {
    # geometry (docs/machine-model.md)
    "machine": "machine", "ik": "ik", "fk": "fk", "workspace": "workspace",
    # program → stream (the pipeline)
    "parse": "parse", "check": "check", "compile": "compile",
    "info": "info", "verify": "verify", "plot": "plot", "batch": "batch",
    # the machine (docs/runtime.md)
    "play": "play", "home": "home", "jog": "jog", "hal-config": "hal_config",
    # accuracy (docs/calibration.md)
    "sensitivity": "sensitivity", "calibrate": "calibrate",
    "calibration-plan": "calibration_plan", "simulate-measurements": "simulate_measurements",
}


#: what argparse must read as a negative number, not an option: -5, -.5, -1e300, -2.5E-3
NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage in one line with exit code 2, and reads ``-1e300`` as
    a number (argparse's own pattern knows no exponents)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message: str):  # pragma: no cover - exercised through main()
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="tiarapost", description=DESCRIPTION,
                     epilog="Results go to stdout, diagnostics (progress, warnings, errors) to "
                            "stderr. Exit codes: 0 ok, 1 infeasible or invalid, 2 bad usage or "
                            "unreadable input. 'tiarapost COMMAND --help' for a command.")
    parser.add_argument("--version", action="version", version=f"tiarapost {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(f"tiarapost.commands.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _terminate(signum, frame):
    raise Terminated(signum)


def install_signal_handlers() -> dict:
    """SIGTERM, SIGHUP, SIGQUIT raise :class:`Terminated`; returns the previous handlers."""
    return {s: signal.signal(s, _terminate) for s in TERMINATING_SIGNALS}


def main(argv: list[str] | None = None) -> int:
    previous = install_signal_handlers()
    try:
        return _main(argv)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def error_document(exc: BaseException, exit_code: int) -> dict:
    """The ``--json`` document of a command that failed: what went wrong, machine-readable
    (program errors one by one with file, line and column)."""
    err = {"type": type(exc).__name__, "message": str(exc), "exit_code": exit_code}
    errors = getattr(exc, "errors", None)
    if errors is None and hasattr(exc, "line"):
        errors = [exc]
    if errors:
        err["errors"] = [{"file": e.file, "line": e.line, "column": e.column,
                          "n_number": getattr(e, "n_number", None),
                          "message": e.message} for e in errors]
    return {"ok": False, "error": err}


def _main(argv: list[str] | None) -> int:
    try:
        parser = build_parser()
    except Terminated as exc:     # a signal while the command modules are imported
        print(f"tiarapost: terminated by {exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("tiarapost: interrupted", file=sys.stderr)
        return 130
    words = sys.argv[1:] if argv is None else list(argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # bad usage (argparse has printed why) or --help/--version
        if exc.code and "--json" in words:
            from .commands._common import print_json

            print_json(error_document(UsageError("bad usage (see the message on stderr)"),
                                      int(exc.code)))
        raise
    if not getattr(args, "command", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args) or 0)
    except TiaraError as exc:
        print(f"tiarapost {args.command}: {exc}", file=sys.stderr)
        if getattr(args, "json", False):
            from .commands._common import print_json

            print_json(error_document(exc, exc.exit_code))
        return exc.exit_code
    except Terminated as exc:
        print(f"tiarapost {args.command}: terminated by {exc}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print(f"tiarapost {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
