"""Cartesian mode: the slide-limit budget and the speed caps it gives along the path.

Slides follow ``q(σ(t))`` with ``q = IK(pose(σ))``. With ``Q_k(σ) = max_i |d^k q_i / dσ^k|``:

    |q̇_i| ≤ Q1 σ̇,   |q̈_i| ≤ Q2 σ̇² + Q1 |σ̈|,   |q⃛_i| ≤ Q3 σ̇³ + 3 Q2 σ̇ |σ̈| + Q1 |σ⃛|.

The budget (:class:`Budget`) gives each term a fraction of the slide limits; :func:`path_caps`
turns them into a speed cap ``v_cap(σ)`` and path-acceleration terms from the path derivatives
``Q1..Q3`` (5-point stencils of ``IK(pose(σ))``); :func:`zone_scale` lowers both in the slow-down
zones the sample check of :mod:`.cartesian` finds. :mod:`.lookahead` plans the profile under them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import inverse_slides
from .base import InterpLimits
from . import limiter
from .pieces import PieceArrays

#: fractions of the slide limits given to each term (sum ≤ 1 leaves margin for discretisation)
ALPHA_V = 0.97   # Q1 σ̇ ≤ α_v V
ALPHA_S = 0.1    # Q1 |σ̈| ≤ α_s A   (small: a short filter erodes less and costs less at
ALPHA_C = 0.8    # Q2 σ̇² ≤ α_c A      every stop; 0.1 was 5 % faster than 0.2 on 3D_Chips)
BETA_1 = 0.55    # Q1 |σ⃛| ≤ β1 J   (sets the filter length T_f = 2 α_s A / (β1 J))
BETA_2 = 0.1     # 3 Q2 σ̇ |σ̈| ≤ β2 J
BETA_3 = 0.3     # Q3 σ̇³ ≤ β3 J
#: optimism on the curvature terms (Q2, Q3): the bounds add all six slides' worst cases, measured
#: peaks stay near 0.4 of the limits; what the sample check still finds is slowed by zones
CAP_GAIN = 1.3
#: finite-difference step for q', q'', q''' (mm of σ), and at least this many steps per piece
STENCIL_MM = 0.005
STENCIL_PER_PIECE = 8.0
#: tool-tip speed factor |dG/dσ| below which a piece is a pure reorientation
ROT_ONLY_G = 1e-6
#: Q values are floored at this to avoid division by zero, 1/mm^k
Q_FLOOR = 1e-12


@dataclass(frozen=True)
class Budget:
    """Path-level limits derived from the slide limits, and the smoothing filter.

    Attributes
    ----------
    limits : InterpLimits
    filter_samples : int
        Moving-average length ``n_f`` (samples); ``T_f = n_f T_s``.
    """

    limits: InterpLimits
    filter_samples: int

    @classmethod
    def from_limits(cls, limits: InterpLimits) -> "Budget":
        t_f = 2.0 * ALPHA_S * limits.accel_mm_s2 / (BETA_1 * limits.jerk_mm_s3)
        return cls(limits, max(1, int(np.ceil(t_f / limits.sample_period_s))))

    @property
    def filter_s(self) -> float:
        return self.filter_samples * self.limits.sample_period_s


def path_derivatives(machine, pa: PieceArrays, sigma: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray, d: np.ndarray):
    """Q1, Q2, Q3 (max over slides of |d^k q / dσ^k|), |dG/dσ| and the piece at ``sigma`` (N,)
    by 5-point stencils of step ``d`` (N,) kept inside [lo, hi] (N,)."""
    c = np.clip(sigma, lo + 2 * d, hi - 2 * d)
    offs = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
    pts = (c[None, :] + offs[:, None] * d[None, :]).ravel()
    G, n, idx = pa.pose(pts)
    q = inverse_slides(machine, G, n).reshape(5, len(sigma), 6)
    Gs = G.reshape(5, len(sigma), 3)
    dd = d[:, None]
    q1 = (-q[4] + 8 * q[3] - 8 * q[1] + q[0]) / (12 * dd)
    q2 = (-q[4] + 16 * q[3] - 30 * q[2] + 16 * q[1] - q[0]) / (12 * dd**2)
    q3 = (q[4] - 2 * q[3] + 2 * q[1] - q[0]) / (2 * dd**3)
    g = np.linalg.norm((-Gs[4] + 8 * Gs[3] - 8 * Gs[1] + Gs[0]) / (12 * dd), axis=1)
    Q1 = np.maximum(np.max(np.abs(q1), axis=1), Q_FLOOR)
    Q2 = np.maximum(np.max(np.abs(q2), axis=1), Q_FLOOR)
    Q3 = np.maximum(np.max(np.abs(q3), axis=1), Q_FLOOR)
    return Q1, Q2, Q3, g, idx.reshape(5, -1)[2]


def path_caps(machine, pa: PieceArrays, budget: Budget, sigma: np.ndarray,
              stops: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Raw speed cap ``v_cap`` (mm/s of σ), the path acceleration terms ``a1 = α_s A / Q1`` and
    ``c2`` (``a_path = min(a1, c2 / σ̇)`` keeps ``3 Q2 σ̇ σ̈ ≤ β2 J``) and the cap's source
    (:func:`.limiter.cap_code`) at points ``sigma``.

    Derivatives of q by a 5-point stencil kept inside the stop-to-stop segment of each point (a
    stop is where q' may jump). ``stops`` sorted (S,) includes both ends of the window's path.
    """
    lim = budget.limits
    seg = np.clip(np.searchsorted(stops, sigma, side="right") - 1, 0, len(stops) - 2)
    lo, hi = stops[seg], stops[seg + 1]
    # the step resolves the piece it is in and its neighbours (blends can be µm long)
    pid = np.clip(np.searchsorted(pa.sigma0, sigma, side="right") - 1, 0, len(pa.length) - 1)
    near = np.minimum.reduce([pa.length[pid], pa.length[np.maximum(pid - 1, 0)],
                              pa.length[np.minimum(pid + 1, len(pa.length) - 1)]])
    d = np.minimum.reduce([np.full(len(sigma), STENCIL_MM), (hi - lo) / 6.0,
                           near / STENCIL_PER_PIECE])
    Q1, Q2, Q3, g, idx = path_derivatives(machine, pa, sigma, lo, hi, d)
    feed = pa.feed[idx]
    A, J, V = lim.accel_mm_s2, lim.jerk_mm_s3, lim.vel_mm_s
    k = CAP_GAIN
    v_dyn = np.minimum.reduce([ALPHA_V * V / Q1, k * np.sqrt(ALPHA_C * A / Q2),
                               k * np.cbrt(BETA_3 * J / Q3)])
    v_feed = np.where(g > ROT_ONLY_G, feed / np.maximum(g, ROT_ONLY_G), feed)
    v = np.minimum(v_feed, v_dyn)
    code = limiter.cap_code(v_feed, ALPHA_V * V / Q1, v_dyn)
    return v, ALPHA_S * A / Q1, k * k * BETA_2 * J / (3.0 * Q2), code


def zone_scale(sigma: np.ndarray, zones: list[tuple[float, float, float]]) -> np.ndarray:
    """Speed scale (≤ 1) at ``sigma`` from slow-down zones ``(lo, hi, scale)`` found by the
    sample check of :mod:`.cartesian`."""
    out = np.ones(len(sigma))
    for lo, hi, r in zones:
        sel = (sigma >= lo) & (sigma <= hi)
        out[sel] = np.minimum(out[sel], r)
    return out
