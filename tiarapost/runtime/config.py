"""Runtime parameters the machine file does not hold (documented defaults) + stroke defaults."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .plant import IDENTIFIED, integration_limits_V

#: Table A.10 slide strokes (mm): the soft limits are [0, stroke_i] (until machine.load_machine
#: provides ``stroke``).
TABLE_A10_STROKE_MM = (721.9, 741.1, 733.1, 735.0, 734.2, 736.9)
#: Integration limits identified with the simulator against Table 4.1, in volts of integral
#: output (eI_i = integration_limit_V[i] / Ki_i); see plant.IDENTIFIED and docs/runtime.md.
DEFAULT_INTEGRATION_LIMIT_V = integration_limits_V()
#: Velocity feed-forward 1/K_v (V per mm/s), K_v identified from Table 4.1 with the simulator.
#: The thesis ran without feed-forward (then the loop lags ≈ v·0.07 s); ``play
#: --no-feed-forward`` restores eq (4.1) exactly.
DEFAULT_VELOCITY_FF = tuple(1.0 / kv for kv, _ in IDENTIFIED)


@dataclass(frozen=True)
class RuntimeConfig:
    """Servo-loop and safety parameters.

    Attributes
    ----------
    following_error_limit_mm : float
        Stop when any |setpoint − actual| exceeds this (a jam, a runaway; default 5 mm =
        2048 counts; without feed-forward the Table 4.1 loops lag ≈ v/14 s⁻¹).
    integration_limit_V : tuple of 6 float
        eq (4.1) integration limit, as the volts the integral term may reach.
    deadline_budget : int
        Missed deadlines tolerated in any ``deadline_window`` consecutive cycles.
    deadline_window : int
    debounce_cycles : int
        A limit input must read active this many consecutive cycles to count (§4.6.3):
        3 cycles = 0.9 ms, far shorter than a carriage needs to cross the switch zone.
    brake_release_delay_s : float
        After the amplifiers hold position, wait this long before releasing the brakes.
    hold_tolerance_counts : float
        The amplifiers "hold" when every |following error| is within this.
    start_tolerance_mm : float
        The first setpoint must be within this of the actual positions (else refuse).
    stroke_mm : tuple of 6 float
        Soft limits are [−soft_margin_mm, stroke_i + soft_margin_mm].
    soft_margin_mm : float
    velocity_ff, acceleration_ff : tuple of 6 float
        Feed-forward gains, V per mm/s and V per mm/s² (velocity: 1/K_v identified; the
        thesis used none).
    """

    following_error_limit_mm: float = 5.0
    integration_limit_V: tuple = DEFAULT_INTEGRATION_LIMIT_V
    deadline_budget: int = 3
    deadline_window: int = 1000
    debounce_cycles: int = 3
    brake_release_delay_s: float = 0.05
    hold_tolerance_counts: float = 20.0
    hold_timeout_s: float = 2.0
    start_tolerance_mm: float = 0.05
    stroke_mm: tuple = TABLE_A10_STROKE_MM
    soft_margin_mm: float = 0.5
    velocity_ff: tuple = DEFAULT_VELOCITY_FF
    acceleration_ff: tuple = (0.0,) * 6
    pre_home_zone_mm: float = 40.0
    home_speed_mm_s: float = 5.0
    realtime: bool = False

    def soft_limits_mm(self) -> tuple[np.ndarray, np.ndarray]:
        """(low (6,), high (6,)) soft limits in mm from home."""
        s = np.asarray(self.stroke_mm, float)
        return np.full(6, -self.soft_margin_mm), s + self.soft_margin_mm
