"""Feasibility metrics of N poses, vectorized: stroke, pivot, singularity, strut clearance.

Every metric is a *margin*: positive = inside the limit, negative = violated, in the metric's
unit. Nothing here loops over poses in Python; the kinematics is :mod:`tiarapost.kinematics`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import kinematics as kin
from ..machine.model import Machine

N_AXES = 6
# the 15 strut pairs (i < j)
PAIRS = np.array([(i, j) for i in range(N_AXES) for j in range(i + 1, N_AXES)], dtype=np.int8)
CHUNK_POSES = 100_000       # poses per vectorized batch (bounds the temporaries' memory)
SEG_PARALLEL_EPS = 1e-12
MAX_TILT_DEG = 90.0          # tool axes tilted this far from Z_B (n_z ≤ 0) are unreachable outright
TILTED = -1                  # reason code (beside kinematics' codes) of such poses     # |d1 × d2|² / (|d1|²|d2|²) below which two segments count as parallel


@dataclass(frozen=True)
class Envelope:
    """The platform/spindle envelope the struts must clear: a capsule around the tool axis.

    The capsule's axis runs along n from ``z_from_mm`` to ``z_to_mm`` (platform frame G, where
    the tool tip is z = 0 and the platform joint plane is z ≈ −283.6 mm); its radius is
    ``radius_mm``. A capsule (cylinder with hemispherical ends) is a conservative stand-in for the
    spindle cylinder: its distance to a segment is one segment–segment distance.
    """

    radius_mm: float
    z_from_mm: float
    z_to_mm: float


@dataclass(frozen=True)
class PoseMetrics:
    """Margins of N poses (see module docstring for signs).

    Attributes
    ----------
    slides : (N, 6) λ_i, mm from home (IKResult.slides)
    reason : (N, 6) int8 IK reason codes (kinematics.OK / NO_ROOT / BELOW_HOME / BEYOND_STROKE)
    stroke_mm : (N, 6) distance to the nearer stroke end; −(leg shortfall) where no root
    pivot_deg : (N, 6) pivot_max_deg − max(|angle1|, |angle2|) (eqs 3.34–3.37)
    strut_mm : (N, 15) surface gap between struts PAIRS[k] minus min_strut_clearance_mm
    envelope_mm : (N, 6) surface gap between strut i and the envelope minus min_strut_clearance_mm
    rcond : (N,) reciprocal condition number of the Jacobian minus singularity_min_rcond
        (NaN where the IK is infeasible)
    tilt_deg : (N,) MAX_TILT_DEG − angle between n and Z_B; where negative the pose is not
        evaluated (reason TILTED, stroke_mm NaN): eq 3.20 is singular at n = (0, 0, −1)
    J : (N, 6, 6) inverse Jacobian (kinematics.jacobian); zeros where the IK is infeasible
    """

    slides: np.ndarray
    reason: np.ndarray
    stroke_mm: np.ndarray
    pivot_deg: np.ndarray
    strut_mm: np.ndarray
    envelope_mm: np.ndarray
    rcond: np.ndarray
    J: np.ndarray | None
    tilt_deg: np.ndarray

    @cached_property
    def ik_ok(self) -> np.ndarray:
        """(N,) every axis has a root inside its stroke."""
        return np.all(self.reason == kin.OK, axis=1)

    @cached_property
    def clearance_mm(self) -> np.ndarray:
        """(N, 21): the 15 strut pairs, then strut i vs envelope (made once, on first use)."""
        return np.concatenate([self.strut_mm, self.envelope_mm], axis=1)


def safe_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n with every axis tilted ≥ MAX_TILT_DEG replaced by (0, 0, 1), tilt margin in deg (N,))."""
    tilt = MAX_TILT_DEG - np.degrees(np.arccos(np.clip(n[:, 2], -1.0, 1.0)))
    return np.where((tilt <= 0)[:, None], [0.0, 0.0, 1.0], n), tilt


def segment_distance(P1, Q1, P2, Q2) -> np.ndarray:
    """Minimum distance between segments P1–Q1 and P2–Q2, arrays (..., 3) → (...).

    Closest points of two segments (Ericson, *Real-Time Collision Detection* §5.1.9), vectorized
    with ``np.where`` in place of its branches. Segments must have non-zero length.
    """
    d1, d2, r = (np.moveaxis(x, -1, 0) for x in (Q1 - P1, Q2 - P2, P1 - P2))  # (3, ...)
    return _segment_distance(d1, d2, r, _dot(d1, d1), _dot(d2, d2))


def _segment_distance(d1, d2, r, a, e):
    """:func:`segment_distance` of component-major (3, ...) directions ``d1``, ``d2`` and start
    offsets ``r = P1 − P2``, with ``a = |d1|²`` and ``e = |d2|²`` (shared between pairs)."""
    f, c, b = _dot(d2, r), _dot(d1, r), _dot(d1, d2)
    denom = a * e - b * b
    parallel = denom <= SEG_PARALLEL_EPS * a * e
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0, 1))
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    diff = r + s * d1 - t * d2          # (P1 + s d1) − (P2 + t d2)
    return np.sqrt(_dot(diff, diff))


def _dot(x, y):
    """Dot products of component-major (3, ...) arrays: three products, no einsum over a
    length-3 axis (≈ 1.4× faster on the (N, 15) strut pairs)."""
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


def evaluate(m: Machine, G: np.ndarray, n: np.ndarray, envelope: Envelope, *,
             jacobian: bool = True, ik: kin.IKResult | None = None) -> PoseMetrics:
    """All margins at poses ``G`` (N, 3), unit ``n`` (N, 3), in batches of ``CHUNK_POSES``.

    Struts are the segments S_i–P_i (slide joint centre, eq 3.30, to platform joint centre,
    eq 3.28) of diameter ``limits.strut_diameter_mm``. ``ik``: the IK of these poses with
    :func:`safe_axes`' axes, if already computed.
    """
    if len(G) > CHUNK_POSES:
        parts = [_evaluate(m, G[k:k + CHUNK_POSES], n[k:k + CHUNK_POSES], envelope, jacobian,
                           None if ik is None else kin.IKResult(
                               *(getattr(ik, f)[k:k + CHUNK_POSES]
                                 for f in kin.IKResult.__dataclass_fields__)))
                 for k in range(0, len(G), CHUNK_POSES)]
        return PoseMetrics(*(None if getattr(parts[0], f) is None else
                             np.concatenate([getattr(p, f) for p in parts])
                             for f in PoseMetrics.__dataclass_fields__))
    return _evaluate(m, G, n, envelope, jacobian, ik)


def _evaluate(m, G, n, envelope, jacobian, ik=None):
    lim = m.limits
    n, tilt = safe_axes(n)              # placeholder axes where tilted: never reported
    tilted = tilt <= 0
    ik = kin.inverse(m, G, n) if ik is None else ik
    lam = ik.slides
    reason = np.where(tilted[:, None], np.int8(TILTED), ik.reason)
    stroke = np.where(tilted[:, None], np.nan, ik.margin_mm)
    lg = kin.legs(m, G, n, lam)                 # once for the pivots, struts and Jacobian
    piv = kin.leg_pivot_angles(m, lg)
    pivot = lim.pivot_max_deg - np.max(np.abs(piv), axis=-1)
    # struts S_i–P_i: component-major (3, N, 6), each strut's |SP|² shared by its pairs
    SP, S = np.moveaxis(lg.SP, -1, 0), np.moveaxis(lg.S, -1, 0)
    a = _dot(SP, SP)
    i, j = PAIRS[:, 0], PAIRS[:, 1]
    strut = _segment_distance(SP[:, :, i], SP[:, :, j], S[:, :, i] - S[:, :, j], a[:, i],
                              a[:, j]) - lim.strut_diameter_mm
    A = G + envelope.z_from_mm * n
    B = G + envelope.z_to_mm * n
    AB = np.moveaxis(B[:, None, :] - A[:, None, :], -1, 0)
    env = _segment_distance(SP, AB, S - np.moveaxis(A, -1, 0)[:, :, None], a, _dot(AB, AB)) \
        - envelope.radius_mm - 0.5 * lim.strut_diameter_mm
    ok = np.all(reason == kin.OK, axis=1)
    J, rc = None, np.full(len(G), np.nan)
    if jacobian:
        # only where the IK has a root inside the strokes: elsewhere λ is the vertex of eq 3.33,
        # where the leg is normal to its slide and u·U = 0 (J undefined)
        if ok.all():
            J = kin.leg_jacobian(m, lg)
            rc = kin.conditioning(m, J) - lim.singularity_min_rcond
        else:
            J = np.zeros((len(G), N_AXES, N_AXES))
            if ok.any():
                J[ok] = kin.leg_jacobian(m, lg)[ok]
                rc[ok] = kin.conditioning(m, J[ok]) - lim.singularity_min_rcond
    c = lim.min_strut_clearance_mm
    return PoseMetrics(slides=lam, reason=reason, stroke_mm=stroke, pivot_deg=pivot,
                       strut_mm=strut - c, envelope_mm=env - c, rcond=rc, J=J,
                       tilt_deg=tilt)
