"""Feed rate modes G93 (inverse time), G94 (units per minute), G95 (units per revolution):
the feed of one move, as LinuxCNC 2.9 computes it (``convert_feed_mode``,
``inverse_time_rate_straight`` / ``_arc`` in ``interp_inverse.cc``), checked against
``rs274`` in tests/gcode/test_feedmode.py.

* A G93, G94 or G95 word sets the feed rate to zero (even when the mode does not change);
  it is executed before the F word of its line, so ``G94 F100`` keeps 100.
* **G94**: F is units/min (converted with the units in force when F is read).
* **G93**: F is the inverse of the move's duration in minutes, on *every* G1/G2/G3/spline
  line ("F word missing with inverse time G1 move" / "arc move"); the move's feed is
  max(0.1, length × F) units/min, length = the XYZ distance (lines; the A/B distance in
  degrees when XYZ do not move) or the helical length √((r·θ)² + Δ²) (arcs), in program
  units. Canned cycles are refused under G93 (cycles.py).
* **G95**: F is units per spindle revolution; the feed is F × S units/min with S the
  spindle speed (rpm) in force. S = 0 is LinuxCNC's error "cannot feed with zero spindle
  speed in feed per rev mode"; a stopped spindle (M5) is refused too (a real controller
  would wait for a spindle that never turns; LinuxCNC's ``rs274`` does not check it), and
  so is G95 under G96 constant surface speed (the rpm would depend on the radius).
"""
from __future__ import annotations

from .codes import LineError

FEED_MODES = ("G93", "G94", "G95")
MIN_INVERSE_TIME_RATE = 0.1
"""LinuxCNC's lower bound of an inverse-time feed rate, program units/min."""


def f_value(mode: str, f: float, unit: float) -> float:
    """What an F word stores under ``mode``: G94 mm/s, G93 1/min (no unit), G95 mm/rev."""
    if f < 0:
        raise LineError("negative F word used", "F")
    if mode == "G93":
        return f
    if mode == "G95":
        return f * unit
    return f * unit / 60.0


def move_feed_mm_s(mode: str, value: float, f_on_line: bool, length: float, unit: float,
                   rpm: float, spindle: str, motion: str, css: bool = False,
                   letter: str = "G") -> float:
    """Tool-tip feed (mm/s) of one feed move.

    Parameters
    ----------
    mode : ``"G93"`` | ``"G94"`` | ``"G95"``
    value : float
        The F value in force (:func:`f_value`); for G93 the F of this line.
    f_on_line : bool
        Whether the line has an F word (G93 needs one).
    length : float
        The programmed length of the move in program units (see the module doc), G93 only.
    unit : float
        mm per program unit.
    rpm, spindle : float, str
        Spindle speed S and state (``"cw"``/``"ccw"``/``"off"``), G95 only.
    motion : str
        ``"G1"``, ``"G2"``, ``"G3"``, ``"G5"`` … for the messages.
    """
    if mode == "G93":
        if not f_on_line:
            what = "G1 move" if motion == "G1" else "arc move"
            raise LineError(f"F word missing with inverse time {what} (G93 needs an F word "
                            f"on every feed move)", letter)
        if value <= 0.0:
            raise LineError(f"cannot do {motion} with zero inverse-time feed rate (F0)", "F")
        return max(MIN_INVERSE_TIME_RATE, length * value) * unit / 60.0
    if value <= 0.0:
        raise LineError(f"cannot do {motion} with zero feed rate: no F word in force (feed "
                        f"rate has not yet been set)", letter)
    if mode == "G95":
        if css:
            raise LineError("G95 feed per revolution under G96 constant surface speed is not "
                            "supported (the spindle speed would depend on the radius)", letter)
        if rpm <= 0.0:
            raise LineError("cannot feed with zero spindle speed in feed per rev mode (G95)",
                            letter)
        if spindle == "off":
            raise LineError("cannot feed per revolution (G95) with the spindle stopped", letter)
        return value * rpm / 60.0
    return value
