"""Per-axis discrete PID, thesis eq (4.1), with integration limit and optional feed-forward.

``DAC_output = Kp·E + Ki·IE + Kd·AV`` where ``E`` is the following error in encoder counts,
``IE`` the running sum of ``E`` clamped to ±eI (the integration limit) and ``AV`` the change of
``E`` over one sample period. The output is in volts (the Table 4.1 gains then give a few volts
for a few thousand counts of error, which matches the ±10 V DAC); the DAC quantises it.
§4.4.3 calls the command "DAC bits"; read as DAC codes, one code would be 300–1670 counts of
error and Table 4.1's 3–9-count overshoots unreachable (docs/runtime.md, "Is eq (4.1)'s
output volts or DAC bits?").

The loop body runs every 0.3 ms, so this is plain Python float math on lists of six: for six
axes that is faster than small numpy arrays (``benchmarks/runtime.py`` measures both).
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class PID:
    """Six discrete PID controllers (eq 4.1).

    Parameters
    ----------
    Kp, Kd, Ki : sequence of 6 float
        Gains, V/count, V/(count/sample), V/(count·sample) (Table 4.1).
    eI : sequence of 6 float
        Integration limit on ``IE`` (count·samples).
    vff, aff : sequence of 6 float
        Velocity / acceleration feed-forward gains, V per mm/s and V per mm/s² (0 = off).
    """

    Kp: list
    Kd: list
    Ki: list
    eI: list
    vff: list
    aff: list
    ie: list = field(default_factory=lambda: [0.0] * 6)
    e_prev: list = field(default_factory=lambda: [0.0] * 6)
    #: per axis (Kp, Kd, Ki, eI, vff, aff), fixed at construction: one tuple unpacked per axis
    #: costs less than six list look-ups (≈ 2.0 against 2.7 µs a cycle, benchmarks/runtime.py)
    _gains: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._gains = tuple(zip(self.Kp, self.Kd, self.Ki, self.eI, self.vff, self.aff))

    def reset(self, errors=None) -> None:
        """Clear the integral; start the derivative from ``errors`` (counts) or 0."""
        self.ie = [0.0] * 6
        self.e_prev = [float(e) for e in errors] if errors is not None else [0.0] * 6

    def update(self, sp_counts, act_counts, vel_mm_s, acc_mm_s2, out, codes=None,
               codes_per_V: float = 1.0, max_code: int = 0) -> None:
        """One sample: write the six control voltages (V) into ``out`` (list of 6).

        With ``codes`` (list of 6), also quantise each in the same pass: ``codes[i] =
        round(out[i] · codes_per_V)`` clamped to ±``max_code`` — the servo core's DAC codes
        (one loop over the axes instead of two: ≈ 0.4 µs a cycle)."""
        ie, ep, m = self.ie, self.e_prev, max_code
        i = 0
        for kp, kd, ki, lim, vf, af in self._gains:
            e = sp_counts[i] - act_counts[i]
            s = ie[i] + e
            if s > lim:
                s = lim
            elif s < -lim:
                s = -lim
            ie[i] = s
            out[i] = v = kp * e + ki * s + kd * (e - ep[i]) + vf * vel_mm_s[i] + af * acc_mm_s2[i]
            ep[i] = e
            if codes is not None:
                c = round(v * codes_per_V)       # an int (half to even)
                codes[i] = -m if c < -m else (m if c > m else c)
            i += 1
