"""The safety chain (thesis §4.8 plus a modern controller's watchdogs).

Checked every cycle, in this order, on fresh inputs, before the PID output is written:

1. ``estop``: an E-stop request (operator, SIGINT, ``--fault estop``).
2. ``amp_fault``: any amplifier fault input (§4.4.2).
3. ``limit``: any limit switch, debounced (§4.6.3), except the min (home) switch of the axis
   being homed (§4.4.2: "except in homing mode").
4. ``soft_limit``: a homed axis outside [−margin, stroke + margin] (§4.8 "safety limits").
5. ``following_error``: |setpoint − actual| above the limit (a jam, lost counts, a runaway).
6. ``deadline``: more missed deadlines than the budget within the window.
7. ``stream``: the setpoint source ended early or became unreadable (raised by the player).

Any of them → :meth:`ServoCore.inhibit` in the same cycle: brakes on, DACs 0, amplifiers off.
"""
from __future__ import annotations

from collections import deque

from .iomap import MAX_LIM, MIN_LIM

#: every limit line (all high = none active)
ALL_LIMITS = 0
for _m in MAX_LIM + MIN_LIM:
    ALL_LIMITS |= _m

class Debouncer:
    """Integrating debouncer for the 12 limit inputs.

    Each line has a counter: +1 when the line reads active, −1 (not below 0) when inactive;
    the switch counts as tripped once the counter reaches ``n``. A line that flickers active
    for single cycles (§4.6.3) never accumulates; a held switch trips after ``n`` cycles; a
    real but bouncing switch that reads active more often than not still trips.

    The common case — every line inactive, every counter 0 — costs one mask test.
    """

    def __init__(self, n: int):
        self.n = max(1, int(n))
        self.cmax = [0] * 6
        self.cmin = [0] * 6
        self.quiet = True            # every counter is 0

    def update(self, word: int, except_min: int | None = None) -> tuple[int, str] | None:
        """Count one reading; return ``(axis, "max"|"min")`` of the first tripped switch
        (axis order, max before min), ignoring the min switch of axis ``except_min``."""
        if self.quiet and word & ALL_LIMITS == ALL_LIMITS:
            return None
        n = self.n
        cmax, cmin = self.cmax, self.cmin
        tripped = None
        for i in range(6):
            if not (word & MAX_LIM[i]):   # active low
                if cmax[i] < n:
                    cmax[i] += 1
            elif cmax[i] > 0:
                cmax[i] -= 1
            if not (word & MIN_LIM[i]):
                if cmin[i] < n:
                    cmin[i] += 1
            elif cmin[i] > 0:
                cmin[i] -= 1
            if tripped is None:
                if cmax[i] >= n:
                    tripped = (i, "max")
                elif cmin[i] >= n and i != except_min:
                    tripped = (i, "min")
        self.quiet = not (any(cmax) or any(cmin))
        return tripped


class DeadlineBudget:
    """More than ``budget`` missed deadlines within ``window`` cycles → exceeded."""

    def __init__(self, budget: int, window: int):
        self.budget = budget
        self.window = window
        self.misses: deque[int] = deque()
        self.total = 0

    def record(self, cycle: int, missed: int) -> bool:
        if missed:
            self.total += missed
            for _ in range(missed):
                self.misses.append(cycle)
        while self.misses and self.misses[0] <= cycle - self.window:
            self.misses.popleft()
        return len(self.misses) > self.budget
