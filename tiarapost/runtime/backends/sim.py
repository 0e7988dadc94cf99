"""The simulated machine: six :mod:`..plant` axes behind the :class:`Backend` protocol.

Deterministic: no randomness, no wall clock; time advances only through :meth:`advance`.
Inputs are produced with the Appendix B wiring (``iomap.encode``), so the runtime decodes
the simulator exactly as it decodes the card. Faults (``faults.FaultSpec``) are applied at
their time: ``limit``/``amp_fault`` force the input line, ``limit_flicker`` pulses the line,
``encoder_glitch`` loses counts, ``following_error`` jams the carriage. ``io_log`` records
the output calls as ``(t_s, op, value)`` so tests can check the order of a stop: the last
``IO_LOG_KEEP`` of them (a ring, O(1) a call: an hours-long simulated run holds ≈ 26 MB of it,
not 200 B a cycle, and never stalls the loop to trim it).

Cost split. The simulated world does its work in :meth:`SimBackend.advance` — integrate the
plants, then synthesise what the hardware would hold: the encoder counts and the input word.
:meth:`read` and :meth:`write_dacs` — the servo loop's IO, inside its measured body — only
hand over the held values (as reading latched card registers does), so the loop-body cost
measured on the simulator excludes the physics.
"""
from __future__ import annotations

import math
from collections import deque

from .. import iomap
from ..faults import FLICKER_PERIOD, GLITCH_COUNTS, FaultSpec
from ..plant import AxisParams, AxisState, default_axes, step_axis

DAC_BITS = 13
DAC_SPAN_V = 10.0
#: output calls ``io_log`` keeps (the most recent: ≈ 39 s of cycles at 0.3 ms)
IO_LOG_KEEP = 1 << 17


class SimBackend:
    """Six simulated axes. ``initial_mm`` (6,) start positions (mm from home)."""

    name = "sim"

    def __init__(self, servo=None, initial_mm=None, faults=(), homed=True,
                 axes: tuple[AxisParams, ...] | None = None, stroke_mm=None):
        from ..config import TABLE_A10_STROKE_MM

        self.cpm = servo.counts_per_mm if servo is not None else 409.6
        self.axes = axes or default_axes()
        x0 = list(initial_mm) if initial_mm is not None else [100.0] * 6
        self.state = [AxisState(float(x)) for x in x0]
        for p, st in zip(self.axes, self.state):   # power-on: brakes engaged, load resting
            st.brake_cmd_t = float("inf")          # on the brake's lower stop (gravity side)
            st.brake_anchor = st.x - p.brake_clearance_mm
        self.stroke = tuple(stroke_mm or TABLE_A10_STROKE_MM)
        # un-homed: the counters start at an arbitrary (deterministic) reference
        self.count_offset = [0 if homed else 12345 * (i + 1) for i in range(6)]
        self.volts = [0.0] * 6
        self.enabled = [False] * 6
        self.brake_hold = True
        self.t = 0.0
        self.cycle = 0
        self.faults = tuple(faults)
        self._io: deque[tuple[float, str, object]] = deque(maxlen=IO_LOG_KEEP)
        self._lsb = 2.0 * DAC_SPAN_V / (1 << DAC_BITS)
        self._index_flag = [False] * 6
        self._glitched = [0] * 6
        self._codes = None              # DAC codes written since the last step (None: none)
        self._sense()

    @property
    def io_log(self) -> list[tuple[float, str, object]]:
        """The last ``IO_LOG_KEEP`` output calls, oldest first (a copy)."""
        return list(self._io)

    # --- Backend protocol -------------------------------------------------------------
    def open(self) -> None:
        # the simulated DACs power up at 0 V: opening writes nothing to them
        self.set_brakes(True)
        self.set_amplifiers([False] * 6)

    def read(self):
        """The encoder counts and input word the world holds now (synthesised by advance)."""
        return self._counts, self._word

    def write_dacs(self, codes) -> None:
        self._codes = c = tuple(codes)
        self._io.append((self.t, "dac", c))

    def set_amplifiers(self, enabled) -> None:
        self.enabled = [bool(e) for e in enabled]
        self._io.append((self.t, "amp", tuple(self.enabled)))

    def set_brakes(self, hold: bool) -> None:
        self.brake_hold = bool(hold)
        self._io.append((self.t, "brake_hold", self.brake_hold))

    def index_seen(self, axis: int) -> bool:
        seen = self._index_flag[axis]
        self._index_flag[axis] = False
        return seen

    def advance(self, dt_s: float) -> None:
        self._apply_faults()
        pitch = self.axes[0].index_pitch_mm
        if self._codes is not None:
            self.volts = [c * self._lsb for c in self._codes]
            self._codes = None
        for i, (p, s) in enumerate(zip(self.axes, self.state)):
            x_before = s.x
            step_axis(p, s, self.volts[i], self.enabled[i], self.brake_hold, dt_s)
            if math.floor(x_before / pitch) != math.floor(s.x / pitch):
                self._index_flag[i] = True
        self.t += dt_s
        self.cycle += 1
        self._sense()

    def close(self) -> None:
        self.set_brakes(True)
        self.write_dacs([0] * 6)
        self.set_amplifiers([False] * 6)

    # --- internals --------------------------------------------------------------------
    def positions_mm(self) -> list[float]:
        """True carriage positions (mm) — the simulator's ground truth, for tests."""
        return [s.x for s in self.state]

    def _sense(self) -> None:
        """What the hardware holds after this step: counter values and input lines."""
        cpm, off, gl = self.cpm, self.count_offset, self._glitched
        self._counts = [math.floor(s.x * cpm) + off[i] - gl[i] for i, s in enumerate(self.state)]
        self._word = self._inputs()

    def _active(self, f: FaultSpec) -> bool:
        return self.t >= f.at_s

    def _apply_faults(self) -> None:
        for f in self.faults:
            if f.kind == "following_error" and self._active(f):
                self.state[f.axis].jammed = True
            elif f.kind == "encoder_glitch" and self._active(f):
                self._glitched[f.axis] = GLITCH_COUNTS
            elif f.kind == "amp_fault" and self._active(f):
                self.state[f.axis].fault = True

    def _inputs(self) -> int:
        mx, mn = [False] * 6, [False] * 6
        for i, (p, s) in enumerate(zip(self.axes, self.state)):
            mn[i] = s.x < p.min_switch_mm
            mx[i] = s.x > self.stroke[i] + p.max_switch_over_mm
        for f in self.faults:
            if not self._active(f):
                continue
            if f.kind == "limit":
                mx[f.axis] = True
            elif f.kind == "limit_flicker" and self.cycle % FLICKER_PERIOD == 0:
                mx[f.axis] = True
        return iomap.encode(mx, mn, [s.fault for s in self.state])
