"""G2/G3 arcs: centre from the IJK or R form (LinuxCNC's tolerances) and linearisation.

Tolerances (LinuxCNC ``interp_internal.hh`` / ``interp_arc.cc``):

* ``RADIUS_TOLERANCE_MM`` = 0.00005 in = 0.00127 mm: an R-form arc is rejected when the
  half-chord exceeds |R| by more than this; an IJK arc whose start or end radius is smaller
  is a zero-radius arc.
* IJK form: the arc is rejected only when the start radius r1 and the end radius r2 differ
  by more than ``CENTER_ARC_RADIUS_TOLERANCE_MM`` = 2·0.01·√2 mm (G21; 2·0.001·√2 in under
  G20) *and* by more than ``SPIRAL_RELATIVE_TOLERANCE`` = 0.1 % of max(r1, r2) (LinuxCNC's
  ``arc_data_ijk``: either tolerance suffices). Otherwise the arc is a spiral: the radius is
  interpolated linearly in angle, as LinuxCNC does.
"""
from __future__ import annotations

import math

import numpy as np

MM_PER_INCH = 25.4
RADIUS_TOLERANCE_MM = 0.00005 * MM_PER_INCH
CENTER_ARC_RADIUS_TOLERANCE_MM = 2 * 0.01 * math.sqrt(2.0)
CENTER_ARC_RADIUS_TOLERANCE_INCH = 2 * 0.001 * math.sqrt(2.0)
SPIRAL_RELATIVE_TOLERANCE = 0.001
MAX_CHORD_ANGLE_RAD = math.pi / 2
"""No chord spans more than a quarter turn, however loose the chordal tolerance."""

# plane code -> (first axis, second axis, normal axis) indices into (X, Y, Z), and the offset
# letters of the first and second axis (LinuxCNC: G18 uses (Z, X) so that G3 is CCW about +Y)
PLANES = {
    "G17": ((0, 1, 2), ("I", "J")),
    "G18": ((2, 0, 1), ("K", "I")),
    "G19": ((1, 2, 0), ("J", "K")),
}
_AXIS = "XYZ"


class ArcError(ValueError):
    """An arc that does not fit its end point; ``letter`` names the word to point at."""

    def __init__(self, message: str, letter: str):
        super().__init__(message)
        self.letter = letter


def arc_centre(plane: str, ccw: bool, start, end, offsets, radius, inches: bool):
    """Centre (c1, c2), start and end radii of an arc in the plane's (first, second) coordinates.

    Parameters
    ----------
    start, end : sequence (3,)
        Start and end point, mm, frame B.
    offsets : tuple (2,) or None
        Centre in the plane's coordinates (absolute, mm) — IJK form, already resolved.
    radius : float or None
        R form radius, mm (negative: the arc larger than a semicircle).
    """
    (i1, i2, _), _letters = PLANES[plane]
    s1, s2, e1, e2 = start[i1], start[i2], end[i1], end[i2]
    if radius is not None:
        if s1 == e1 and s2 == e2:
            raise ArcError("current point same as end point of arc: a full circle cannot be "
                           "given in R format, use I J K", "R")
        absr = abs(radius)
        m1, m2 = (s1 + e1) / 2.0, (s2 + e2) / 2.0
        half = math.hypot(m1 - e1, m2 - e2)
        if half - absr > RADIUS_TOLERANCE_MM:
            raise ArcError(f"arc radius too small to reach end point: |R| = {absr:.4f} mm, "
                           f"half chord = {half:.4f} mm (tolerance {RADIUS_TOLERANCE_MM} mm)", "R")
        half = min(half, absr)
        theta = math.atan2(e2 - s2, e1 - s1)
        theta += -math.pi / 2 if ((not ccw) == (radius > 0)) else math.pi / 2
        off = absr * math.cos(math.asin(half / absr))
        c1, c2 = m1 + off * math.cos(theta), m2 + off * math.sin(theta)
        return c1, c2, absr, absr
    c1, c2 = offsets
    r1, r2 = math.hypot(s1 - c1, s2 - c2), math.hypot(e1 - c1, e2 - c2)
    if r1 < RADIUS_TOLERANCE_MM or r2 < RADIUS_TOLERANCE_MM:
        raise ArcError(f"zero-radius arc: r1 = {r1:.4f} mm, r2 = {r2:.4f} mm "
                       f"(minimum {RADIUS_TOLERANCE_MM} mm)", "IJK")
    abs_tol = CENTER_ARC_RADIUS_TOLERANCE_INCH * MM_PER_INCH if inches else CENTER_ARC_RADIUS_TOLERANCE_MM
    abs_err = abs(r1 - r2)
    rel_err = abs_err / max(r1, r2)
    if abs_err > abs_tol and rel_err > SPIRAL_RELATIVE_TOLERANCE:
        a, b = _AXIS[i1], _AXIS[i2]
        raise ArcError(
            f"radius to end of arc differs from radius to start: start=({a}{s1:.4f},{b}{s2:.4f}) "
            f"center=({a}{c1:.4f},{b}{c2:.4f}) end=({a}{e1:.4f},{b}{e2:.4f}) r1={r1:.4f} "
            f"r2={r2:.4f} abs_err={abs_err:.4g} mm rel_err={rel_err * 100:.4f}% (tolerance "
            f"{abs_tol:.4g} mm or {SPIRAL_RELATIVE_TOLERANCE * 100:g}%, both exceeded)", "IJK")
    return c1, c2, r1, r2


def start_and_sweep(plane: str, ccw: bool, start, end, centre_radii,
                    turns: int = 1) -> tuple[float, float]:
    """(start angle, signed sweep) of an arc in its plane, rad: counter-clockwise ``ccw``
    (G3) sweeps in (0, 2π], clockwise (G2) in [−2π, 0); ``turns`` − 1 full turns added."""
    (i1, i2, _i3), _ = PLANES[plane]
    c1, c2 = centre_radii[0], centre_radii[1]
    a0 = math.atan2(start[i2] - c2, start[i1] - c1)
    a1 = math.atan2(end[i2] - c2, end[i1] - c1)
    if ccw:
        if a1 <= a0:
            a1 += 2 * math.pi
    elif a1 >= a0:
        a1 -= 2 * math.pi
    sweep = a1 - a0
    if turns > 1:
        sweep += math.copysign(2 * math.pi * (turns - 1), sweep)
    return a0, sweep


def linearise(plane: str, ccw: bool, start, end, centre_radii, tol_mm: float,
              turns: int = 1) -> np.ndarray:
    """Chord end points of an arc (helical if the normal coordinate changes); ``turns`` > 1
    (G2/G3 P, LinuxCNC) adds ``turns − 1`` full turns to the sweep.

    Returns
    -------
    fractions, points : ndarray (N,), ndarray (N, 3)
        Fraction of the sweep at each chord end (last = 1) and the chord end points, mm; the
        last point is ``end`` exactly. The chordal error r·(1 − cos(φ/2)) ≤ ``tol_mm``.
    """
    (i1, i2, i3), _ = PLANES[plane]
    c1, c2, r1, r2 = centre_radii
    a0, sweep = start_and_sweep(plane, ccw, start, end, centre_radii, turns)
    r = max(r1, r2)
    phi = 2 * math.acos(1 - tol_mm / r) if tol_mm < r else MAX_CHORD_ANGLE_RAD
    n = max(1, math.ceil(abs(sweep) / min(phi, MAX_CHORD_ANGLE_RAD) - 1e-9))
    f = np.arange(1, n + 1, dtype=float) / n
    ang = a0 + sweep * f
    rho = r1 + (r2 - r1) * f
    pts = np.empty((n, 3))
    pts[:, i1] = c1 + rho * np.cos(ang)
    pts[:, i2] = c2 + rho * np.sin(ang)
    pts[:, i3] = start[i3] + (end[i3] - start[i3]) * f
    pts[-1] = end
    return f, pts
