"""The servo core: one 0.3 ms cycle = read → safety chain → PID (eq 4.1) → write.

State machine (docs/runtime.md)::

    SAFE ──arm()──▶ HOLD (amps on, PID holds actual, brakes on) ──held ≥ delay──▶
    RELEASED (brakes off) ──step()…──▶ finish(): brakes on, hold, DACs 0, amps off ──▶ SAFE
         any watchdog, any state ──inhibit(): brakes on, DACs 0, amps off (same cycle)──▶ SAFE
"""
from __future__ import annotations

import math
import time

from . import iomap
from .config import RuntimeConfig
from .loopcost import COST_BIN_NS, COST_BINS, LoopCosts
from .pid import PID
from .rt import VirtualClock, WallClock
from .safety import DeadlineBudget, Debouncer

DAC_MAX = 4095  # 13-bit DAC codes, used symmetric ±4095 (the STG-II spans −4095..+4096)
#: any amplifier fault line (active high)
ANY_FAULT = 0
for _m in iomap.FAULT:
    ANY_FAULT |= _m


class ServoCore:
    """Runs servo cycles on a backend. Positions in counts from home inside, mm outside."""

    def __init__(self, backend, servo, rcfg: RuntimeConfig | None = None, *, faults=(),
                 logger=None, home_offset=None, homed=True):
        self.b = backend
        self.rc = rcfg or RuntimeConfig()
        self.T = float(servo.sample_period_s)
        self.cpm = float(servo.counts_per_mm)
        self.lsb_V = 2.0 * servo.dac_volts / (1 << servo.dac_bits)
        self._inv_lsb = 1.0 / self.lsb_V
        Ki = [float(k) for k in servo.Ki]
        eI = [lim / k if k > 0 else 0.0 for lim, k in zip(self.rc.integration_limit_V, Ki)]
        self.pid = PID([float(k) for k in servo.Kp], [float(k) for k in servo.Kd], Ki, eI,
                       list(self.rc.velocity_ff), list(self.rc.acceleration_ff))
        self.clock = WallClock(self.T) if self.rc.realtime else VirtualClock(self.T)
        self.debounce = Debouncer(self.rc.debounce_cycles)
        self.budget = DeadlineBudget(self.rc.deadline_budget, self.rc.deadline_window)
        self.fe_limit = self.rc.following_error_limit_mm * self.cpm
        lo, hi = self.rc.soft_limits_mm()
        self.soft_lo = [float(v) * self.cpm for v in lo]
        self.soft_hi = [float(v) * self.cpm for v in hi]
        self.home_offset = list(home_offset) if home_offset is not None else [0] * 6
        self.homed = [bool(homed)] * 6
        self.faults = tuple(f for f in faults if f.kind in ("deadline", "estop"))
        self.estop_requested = False
        self.estop_detail = ""
        self.logger = logger
        self.k = 0
        self.events: list[dict] = []
        #: loop-body costs (ns) counted in a histogram: bounded over hours (loopcost.py)
        self.costs = LoopCosts()
        self.max_fe = [0.0] * 6
        self.u = [0.0] * 6
        self.codes = [0] * 6
        self.act = [0.0] * 6
        self.word = 0
        self.amps_on = False
        self.brakes_hold = True
        self.stopped_by: str | None = None
        self.sample_index = -1

    # --- helpers --------------------------------------------------------------------------
    def t_s(self) -> float:
        return self.k * self.T

    def event(self, kind: str, **detail) -> None:
        ev = {"kind": kind, "cycle": self.k, "t_s": round(self.t_s(), 6),
              "sample": self.sample_index, **detail}
        self.events.append(ev)
        if self.logger is not None:
            self.logger.event(ev)

    def read_mm(self) -> list[float]:
        """Read the actual positions (mm from home) without running a cycle."""
        counts, self.word = self.b.read()
        return [(c - o) / self.cpm for c, o in zip(counts, self.home_offset)]

    def request_stop(self, why: str) -> None:
        """E-stop request (a signal handler, an operator): the next cycle inhibits. Safe to
        call from a signal handler: it only sets two attributes."""
        if not self.estop_requested:
            self.estop_detail = why
        self.estop_requested = True

    # --- the cycle ------------------------------------------------------------------------
    def cycle(self, sp_counts, vel=(0.0,) * 6, acc=(0.0,) * 6, homing_axis=None) -> str | None:
        """One servo cycle toward ``sp_counts`` (6 floats, counts from home).

        Returns the watchdog that stopped the machine, or None.
        """
        t0 = time.perf_counter_ns()
        counts, word = self.b.read()
        self.word = word
        reason = self._check(word, counts, sp_counts, homing_axis)   # fills self.act
        if reason is not None:
            return reason
        codes = self.codes                # eq (4.1) in volts, and quantised to DAC codes
        self.pid.update(sp_counts, self.act, vel, acc, self.u, codes, self._inv_lsb, DAC_MAX)
        self.b.write_dacs(codes)
        dt = (time.perf_counter_ns() - t0) // COST_BIN_NS     # LoopCosts.add, inline
        if dt < COST_BINS:
            self.costs.hist[dt] += 1
        else:
            self.costs.slow_ns.append(dt * COST_BIN_NS)
        if self.logger is not None and self.k % self.logger.decimation == 0:
            self.logger.row(self, sp_counts)
        return self._tick()

    def _tick(self) -> str | None:
        """Let the period pass; account for missed deadlines."""
        for f in self.faults:
            if self.t_s() >= f.at_s:
                if f.kind == "deadline":
                    self.clock.late = True
                elif f.kind == "estop":
                    self.estop_requested = True
        self.b.advance(self.T)
        missed = self.clock.wait()
        self.k += 1
        if self.budget.record(self.k, missed):
            return self.inhibit("deadline", detail=f"{self.budget.total} missed deadlines")
        return None

    def _check(self, word, counts, sp, homing_axis) -> str | None:
        """The safety chain on this cycle's inputs, in its order (estop, amp_fault, limit,
        soft_limit, following_error). One pass over the axes first computes the actual
        positions (``self.act``, complete before any stop, whose event reports them), the
        following errors (``max_fe``) and the first axis outside its soft limits."""
        worst, worst_i, outside = 0.0, -1, -1
        act, off = self.act, self.home_offset
        homed, lo, hi, max_fe = self.homed, self.soft_lo, self.soft_hi, self.max_fe
        for i in range(6):
            a = counts[i] - off[i]
            act[i] = a
            if (a < lo[i] or a > hi[i]) and homed[i] and i != homing_axis and outside < 0:
                outside = i
            e = sp[i] - a
            if e < 0.0:
                e = -e
            if e > max_fe[i]:
                max_fe[i] = e
            if e > worst:
                worst, worst_i = e, i
        if self.estop_requested:
            return self.inhibit("estop", detail=self.estop_detail)
        if word & ANY_FAULT:
            return self.inhibit("amp_fault",
                                axis=next(i for i, m in enumerate(iomap.FAULT) if word & m))
        trip = self.debounce.update(word, homing_axis)
        if trip is not None:
            return self.inhibit("limit", axis=trip[0], detail=trip[1])
        if outside >= 0:
            return self.inhibit("soft_limit", axis=outside,
                                detail=f"{act[outside] / self.cpm:.3f} mm")
        if worst > self.fe_limit:
            return self.inhibit("following_error", axis=worst_i, detail=f"{worst:.0f} counts")
        return None

    # --- transitions ----------------------------------------------------------------------
    def inhibit(self, reason: str, axis: int | None = None, detail: str = "") -> str:
        """Stop now: brakes on, DACs 0, amplifiers off — in that order (the brake command
        goes first so the spring brakes start engaging before the motors let go, §4.8)."""
        self.b.set_brakes(True)
        self.b.write_dacs([0] * 6)
        self.b.set_amplifiers([False] * 6)
        self.amps_on, self.brakes_hold = False, True
        self.stopped_by = reason
        self.event("stop", reason=reason, axis=axis, detail=detail,
                   actual_mm=[round(a / self.cpm, 4) for a in self.act],
                   homed=list(self.homed))     # actual_mm of an axis not homed: from its start
        return reason

    def arm(self) -> str | None:
        """Amplifiers on holding the actual position; release the brakes only once they hold.

        The DACs get 0 V before the amplifiers are enabled; the PID then holds the position
        read at arm time, with the brakes still on. Only after every following error has been
        within ``hold_tolerance_counts`` for ``brake_release_delay_s`` are the brakes released
        (§4.6.2: releasing before the motors hold drops the platform).
        """
        hold = [float(a) for a in self._read_counts()]
        self.pid.reset()
        self.b.write_dacs([0] * 6)
        self.b.set_amplifiers([True] * 6)
        self.amps_on = True
        self.event("arm")
        need = int(math.ceil(self.rc.brake_release_delay_s / self.T))
        ok, n = 0, 0
        while ok < need:
            r = self.cycle(hold)
            if r:
                return r
            ok = ok + 1 if max(abs(h - a) for h, a in zip(hold, self.act)) <= \
                self.rc.hold_tolerance_counts else 0
            n += 1
            if n * self.T > self.rc.hold_timeout_s:
                return self.inhibit("following_error", detail="amplifiers did not hold")
        self.b.set_brakes(False)
        self.brakes_hold = False
        self.event("brakes_released")
        for _ in range(need):   # let the loop take over the load the brakes held
            r = self.cycle(hold)
            if r:
                return r
        return None

    def finish(self, hold_counts) -> str | None:
        """Normal end: brakes on while the motors still hold, then DACs 0, amplifiers off."""
        self.b.set_brakes(True)
        self.brakes_hold = True
        for _ in range(int(math.ceil(self.rc.brake_release_delay_s / self.T))):
            r = self.cycle(hold_counts)
            if r:
                return r
        self.b.write_dacs([0] * 6)
        self.b.set_amplifiers([False] * 6)
        self.amps_on = False
        self.event("finished")
        return None

    def _read_counts(self) -> list[float]:
        counts, self.word = self.b.read()
        self.act = [float(c - o) for c, o in zip(counts, self.home_offset)]
        return self.act

    def loop_cost_us(self) -> dict:
        p = self.costs.percentiles_us((50, 99))
        if p is None:
            return {"p50": None, "p99": None}
        return {"p50": round(p[0], 2), "p99": round(p[1], 2)}
