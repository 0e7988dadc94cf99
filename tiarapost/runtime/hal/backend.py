"""The servo-core and backend faces of a HAL run, for the common stop path of the motion
commands (``commands/_runtime.py``: ``drive()``, ``StopOnSignal``)."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

from .session import HalSession


class _Budget:
    total = 0


class HalCore:
    """What :func:`~tiarapost.commands._runtime.drive` and ``StopOnSignal`` need of a servo
    core: ``request_stop`` (signal-safe: one ``write`` to a halcmd pipe), ``inhibit``, and the
    run's counters."""

    def __init__(self, cpm: float, period_s: float):
        self.cpm, self.T = cpm, period_s
        self.k = 0
        self.budget = _Budget()
        self.max_fe = [0.0] * 6
        self.events: list[dict] = []
        self.estop_requested = False
        self.estop_detail = ""
        self.stopped_by: str | None = None
        self.stop_fd: int | None = None
        self.sample_index = -1
        self.logger = None

    def _raise_stop(self) -> None:
        if self.stop_fd is not None:
            try:
                os.write(self.stop_fd, b"sets tiara-stop-request TRUE\n")
            except OSError:
                pass

    def request_stop(self, why: str) -> None:
        if not self.estop_requested:
            self.estop_detail = why
        self.estop_requested = True
        self._raise_stop()

    def event(self, kind: str, **detail) -> None:
        ev = {"kind": kind, "cycle": self.k, "t_s": round(self.k * self.T, 6),
              "sample": self.sample_index, **detail}
        self.events.append(ev)
        if self.logger is not None:
            self.logger.event(ev)

    def inhibit(self, reason: str, axis=None, detail: str = "") -> str:
        """Stop now: HAL drops the latch in the period the request reaches it."""
        self._raise_stop()
        if self.stopped_by is None:
            self.stopped_by = reason
            self.event("stop", reason=reason, axis=axis, detail=detail)
        return reason

    def loop_cost_us(self) -> dict:
        return {"p50": None, "p99": None}   # the loop runs in HAL, not here


class HalBackend:
    """The :class:`~.backends.Backend` face of a HAL run, for the common stop path: every
    output call means "stop" (the latch drops the enables, releases nothing, zeroes the DACs);
    :meth:`close` ends the helper programs and, if we started it, the HAL instance."""

    name = "linuxcnc"

    def __init__(self, session: HalSession):
        self.session = session
        self.procs: list[subprocess.Popen] = []
        self.stop_proc: subprocess.Popen | None = None
        self.workdir: str | None = None   # the run's rows and samples files
        self.reader = None

    def open_stop_channel(self) -> int:
        """A persistent halcmd reading stop requests from a pipe; when the pipe closes — at
        the end, or because play died (SIGKILL included) — a last halcmd raises
        ``tiara-stop-request``: HAL latches the stop without waiting for the FIFO to drain."""
        self.stop_proc = self.session.popen(
            ["sh", "-c", "halcmd -k -s -f; exec halcmd -s sets tiara-stop-request TRUE"],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return self.stop_proc.stdin.fileno()

    def _stop(self, *_):
        if not self.session.live:   # nothing started or attached yet: nothing to stop
            return
        if self.stop_proc is not None and self.stop_proc.poll() is None:
            try:
                os.write(self.stop_proc.stdin.fileno(), b"sets tiara-stop-request TRUE\n")
                return
            except OSError:
                pass
        try:
            self.session.cmd("sets tiara-stop-request TRUE", check=False)
        except (OSError, subprocess.SubprocessError):
            pass

    set_brakes = write_dacs = set_amplifiers = _stop

    def close(self) -> None:
        self._stop()
        time.sleep(0.01)   # a few periods: the latch drops before the thread stops
        for p in self.procs:   # SIGTERM: they leave HAL cleanly (an attached HAL keeps working)
            _end(p, signal.SIGTERM)
        if self.stop_proc is not None:
            try:
                self.stop_proc.stdin.close()   # EOF: its last halcmd raises the stop request
            except OSError:
                pass
            _end(self.stop_proc, None)
        if self.reader is not None:
            self.reader.close()
        self.session.close()
        if self.workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)


#: a HAL program asked to end gets this long before SIGKILL
END_WAIT_S = 3.0


def _end(p: subprocess.Popen, sig) -> None:
    """End ``p``: ``sig`` (None: it ends on its own), wait, then SIGKILL."""
    if p.poll() is None and sig is not None:
        try:
            p.send_signal(signal.SIGCONT)   # a stopped program must run to see SIGTERM
            p.send_signal(sig)
        except OSError:
            pass
    try:
        p.wait(timeout=END_WAIT_S)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
    for s in (p.stdin, p.stdout, p.stderr):
        if s is not None:
            try:
                s.close()
            except OSError:
                pass
