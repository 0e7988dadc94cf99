"""A justified lower bound on program time: time-optimal path parametrisation (toppra) without
the jerk limit, along the same geometric path cartesian mode follows (docs/interpolation_cartesian.md).

toppra is imported lazily (it imports pyplot, ≈1.5 s).
"""
from __future__ import annotations

import numpy as np

from ..kinematics import inverse_slides
from .base import InterpLimits
from .path import build_pieces
from .pieces import PieceArrays, evaluate

#: σ spacing of the toppra path on straight parts (mm) and points per blend
BOUND_STEP_MM = 2.0
BOUND_BLEND_POINTS = 7
#: σ points closer than this (mm) are one point
BOUND_MERGE_MM = 1e-7
#: toppra grid points per span (upper bound)
BOUND_GRID = 1500
#: extra grid points near each end of a span, geometric from this distance (mm) to a quarter of
#: the span (at most 1 mm): the first and last grid cell start and end at rest, and a cell of
#: length h costs ≈ h / v more than at speed v (a 1 mm cell at 10 mm/s: 0.1 s each end, which
#: put the "bound" above the achieved time on five_axis.ngc's 10–30 mm/s moves)
BOUND_END_MM = 1e-4
BOUND_END_POINTS = 12


def lower_bound_s(machine, blocks, limits: InterpLimits, tol_mm: float) -> float:
    """Program time lower bound (s): toppra, no jerk limit, along the cartesian path.

    The joint path q(σ) = IK(pose(σ)) of cartesian mode (corner blends included), with the
    per-slide velocity and acceleration limits and the programmed feed as a 7th coordinate
    τ(σ) = ∫ |dG/dσ| / F dσ whose rate is limited to 1, rest to rest between exact stops, plus
    dwells. Any jerk-limited profile on this path within the same limits takes at least this long
    (up to toppra's grid discretisation). NaN if toppra fails on a span.

    toppra's default (interpolation) discretisation is tried on three grids; on some spans of
    LinuxCNC's 3D_Chips its seidel LP returns NaN controllable sets on every grid (the spans are
    feasible: zero speed is), so a span that fails all three is solved with collocation
    (constraints at the grid points only, the looser of the two: still a lower bound up to the
    grid).
    """
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    ta.setup_logging("ERROR")
    pa = PieceArrays.concat(list(build_pieces(blocks, tol_mm, limits=limits)))
    total = float(np.sum(pa.rest_s))
    vlim = np.r_[np.full(6, limits.vel_mm_s), 1.0]
    alim = np.r_[np.full(6, limits.accel_mm_s2), 1e6]
    first = 0
    for last in np.flatnonzero(pa.stop_after):
        sel = slice(first, last + 1)
        first = last + 1
        s0, ln, ctrl = pa.sigma0[sel], pa.length[sel], pa.ctrl[sel]
        blend, feed = pa.is_blend[sel], pa.feed[sel]
        pts = [np.linspace(a, a + L, BOUND_BLEND_POINTS if b else
                           max(2, int(np.ceil(L / BOUND_STEP_MM)) + 1))
               for a, L, b in zip(s0, ln, blend)]
        ss = np.unique(np.concatenate(pts))
        # a piece's end and the next one's σ0 differ by round-off: near-duplicate spline knots
        # made toppra's path wiggle (1.98 s instead of 1.63 s for an 81 mm raster row)
        ss = ss[np.r_[True, np.diff(ss) > BOUND_MERGE_MM]]
        G, n, idx = evaluate(s0, ln, ctrl, ss, blend)
        q = inverse_slides(machine, G, n)
        g = np.linalg.norm(np.gradient(G, ss, axis=0), axis=1)
        rate = np.where(g > 1e-6, g, 1.0) / feed[idx]
        tau = np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(ss))]
        path = ta.SplineInterpolator(ss - ss[0], np.c_[q, tau])
        vel = constraint.JointVelocityConstraint(np.c_[-vlim, vlim])
        interp = [vel, constraint.JointAccelerationConstraint(np.c_[-alim, alim])]
        colloc = [vel, constraint.JointAccelerationConstraint(
            np.c_[-alim, alim], discretization_scheme=constraint.DiscretizationType.Collocation)]
        for cons, n_grid in ((interp, BOUND_GRID), (interp, BOUND_GRID // 2 + 1),
                             (interp, BOUND_GRID // 4 + 1), (colloc, BOUND_GRID)):
            grid = _grid(ss[-1] - ss[0], min(n_grid, max(50, len(ss))))
            inst = algo.TOPPRA(cons, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
            traj = inst.compute_trajectory(0.0, 0.0)
            if traj is not None:
                break
        else:
            return float("nan")                 # toppra failed on a span: no bound reported
        total += float(traj.duration)
    return total


def _grid(length: float, n: int) -> np.ndarray:
    """toppra grid on [0, length]: ``n`` uniform points plus geometric ones near both ends."""
    e = np.geomspace(BOUND_END_MM, max(BOUND_END_MM, min(1.0, 0.25 * length)), BOUND_END_POINTS)
    e = e[e < 0.5 * length]
    return np.unique(np.r_[np.linspace(0.0, length, n), e, length - e])
