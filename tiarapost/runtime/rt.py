"""Scheduling: absolute deadlines (no drift), SCHED_FIFO + mlockall when permitted.

Cycle ``k`` is due at ``t0 + k·T`` — always computed from ``t0``, never from the previous
wake-up, so lateness never accumulates into drift. A cycle that starts later than its own
deadline plus one period has missed its deadline; the servo core counts those and stops when
the budget is exceeded. In virtual time (the default for ``sim``) the clock is the cycle
counter, and a ``deadline`` fault makes cycles report as late.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time

#: Sleep until this close to the deadline, then spin (s): sleep granularity on a stock kernel.
SPIN_MARGIN_S = 200e-6
FIFO_PRIORITY = 80
MCL_CURRENT, MCL_FUTURE = 1, 2


def try_realtime() -> dict:
    """Try SCHED_FIFO and mlockall, and hold the garbage collector; silently fall back.
    Returns what was obtained.

    The collector is a jitter source in the servo loop (a full collection walks every object
    the process holds: milliseconds): everything alive now is frozen out of its reach
    (``gc.freeze``) and automatic collection is off until the release (``gc_held``). The
    loop allocates no reference cycles, so nothing accumulates meanwhile.

    Undo with :func:`release_realtime` when the motion is over, however it ends: a process
    left at SCHED_FIFO that then runs busy work (a test suite, a Dask worker) holds its core
    against every ordinary process. Processes it starts begin at SCHED_OTHER
    (``SCHED_RESET_ON_FORK``).
    """
    got = {"sched_fifo": False, "mlockall": False, "gc_held": False}
    try:   # children start as SCHED_OTHER: a FIFO child (HAL, Dask, a shell) could starve us
        os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0),
                              os.sched_param(FIFO_PRIORITY))
        got["sched_fifo"] = True
    except (AttributeError, OSError, PermissionError):
        pass
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        got["mlockall"] = libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0
    except (OSError, AttributeError):
        pass
    if gc.isenabled():                 # held by us only if it was running (nested callers)
        gc.collect()
        gc.freeze()
        gc.disable()
        got["gc_held"] = True
    return got


def release_realtime(got: dict) -> None:
    """Return to SCHED_OTHER, unlock memory and run the collector again after
    :func:`try_realtime`."""
    if got.get("gc_held"):
        gc.unfreeze()
        gc.enable()
    if got.get("sched_fifo"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if got.get("mlockall"):
        try:
            ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").munlockall()
        except OSError:
            pass


class VirtualClock:
    """Deadlines in virtual time: never late unless told (``late`` = a ``deadline`` fault)."""

    realtime = False

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.k = 0
        self.late = False

    def wait(self) -> int:
        """Wait for the next deadline; return how many deadlines were missed (0 or more)."""
        self.k += 1
        return 1 if self.late else 0

    def now_s(self) -> float:
        return self.k * self.period_s


class WallClock:
    """Absolute deadlines on CLOCK_MONOTONIC."""

    realtime = True

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.period_ns = int(round(period_s * 1e9))
        self.t0 = time.monotonic_ns()
        self.k = 0
        self.late = False

    def wait(self) -> int:
        self.k += 1
        deadline = self.t0 + self.k * self.period_ns
        now = time.monotonic_ns()
        if now > deadline + self.period_ns or self.late:
            return max(1, (now - deadline) // self.period_ns)
        rest = (deadline - now) * 1e-9 - SPIN_MARGIN_S
        if rest > 0:
            time.sleep(rest)
        while time.monotonic_ns() < deadline:
            pass
        return 0

    def now_s(self) -> float:
        return (time.monotonic_ns() - self.t0) * 1e-9
