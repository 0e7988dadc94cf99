"""Feed rate modes G93 (inverse time) and G94 (units per minute): the feed of one move, as
LinuxCNC 2.9 computes it (``convert_feed_mode``,
``inverse_time_rate_straight`` / ``_arc`` in ``interp_inverse.cc``), checked against
``rs274`` in tests/gcode/test_feedmode.py.

* A G93 or G94 word sets the feed rate to zero (even when the mode does not change); it is
  executed before the F word of its line, so ``G94 F100`` keeps 100.
* **G94**: F is units/min (converted with the units in force when F is read).
* **G93**: F is the inverse of the move's duration in minutes, on *every* G1/G2/G3/spline
  line ("F word missing with inverse time G1 move" / "arc move"); the move's feed is
  max(0.1, length × F) units/min, length = the XYZ distance (lines; the A/B distance in
  degrees when XYZ do not move) or the helical length √((r·θ)² + Δ²) (arcs), in program
  units. Canned cycles are refused under G93 (cycles.py).
* **G95** (units per revolution) is refused (codes.py): LinuxCNC synchronizes such a feed
  with the measured spindle speed, which an offline stream does not have.
"""
from __future__ import annotations

import math

from .codes import LineError

FEED_MODES = ("G93", "G94")
MIN_INVERSE_TIME_RATE = 0.1
"""LinuxCNC's lower bound of an inverse-time feed rate, program units/min."""


def f_value(mode: str, f: float, unit: float) -> float:
    """What an F word stores under ``mode``: G94 mm/s, G93 1/min (no unit)."""
    if f < 0:
        raise LineError("negative F word used", "F")
    if mode == "G93":
        return f
    return f * unit / 60.0


def move_feed_mm_s(mode: str, value: float, f_on_line: bool, length: float, unit: float,
                   motion: str, letter: str = "G") -> float:
    """Tool-tip feed (mm/s) of one feed move.

    Parameters
    ----------
    mode : ``"G93"`` | ``"G94"``
    value : float
        The F value in force (:func:`f_value`); for G93 the F of this line.
    f_on_line : bool
        Whether the line has an F word (G93 needs one).
    length : float
        The programmed length of the move in program units (see the module doc), G93 only.
    unit : float
        mm per program unit.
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
    return value


def line_length(start, end, ab0, ab1, unit: float) -> float:
    """LinuxCNC's length of a straight move for G93, program units: the XYZ distance, or the
    A/B distance (degrees) when XYZ do not move."""
    d = math.dist(start, end)
    if d > 0.0:
        return d / unit
    return math.dist(ab0, ab1)


def arc_length(sweep_rad: float, radius_mm: float, axial_mm: float, unit: float) -> float:
    """LinuxCNC's ``find_arc_length`` for G93: √((r·θ)² + Δ²) in program units (r the start
    radius, θ the sweep, Δ the helical rise)."""
    return math.hypot(radius_mm * sweep_rad, axial_mm) / unit
