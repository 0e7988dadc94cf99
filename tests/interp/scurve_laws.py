"""The thesis' S-curve timing law (chapter 5, §5.2–§5.4) on numpy arrays: the tests' oracle.

The package computes these laws in the C planner ``tiarapost.interp._cplan`` (docs/native.md);
here they are written as the thesis prints them, on arrays (one entry per block; the scalar forms
:func:`time_parameters`, :func:`blend_target_velocity`, :func:`move_phases` call them with one
block). The thesis-number tests (tests/interp/test_scurve.py) check them, and the planner is
checked against them (tests/interp/test_joint_vectorized.py). :class:`PiecewiseJerk` is the
closed form of eqs 5.2–5.5 at arbitrary times, the oracle of the sampled stream.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from tiarapost.errors import NumericalError
from tiarapost.interp.phases import integrate_phases
from tiarapost.interp.scurve import (BLEND_DIVERGED_MM, BLEND_MAX_ITER, block_phases,
                                     jerk_scale)


@dataclass(frozen=True)
class SCurveTimes:
    """Time parameters common to the six axes of one block, seconds (eq 5.1).

    ``t_m`` is the move time (eq 5.7) *after* any short-move rule; the motion of a single move
    lasts ``t_m + t_a`` (eq 5.16).
    """

    t_s: float
    t_l: float
    t_c: float
    t_m: float

    @property
    def t_a(self) -> float:
        """Acceleration time ``2 t_s + t_l`` (eq 5.1)."""
        return 2.0 * self.t_s + self.t_l

    @property
    def jerk_scale(self) -> float:
        """``1 / (t_s (t_s + t_l))``: per-axis jerk per unit velocity change (eq 5.10), 1/s²."""
        return float(jerk_scale(np.float64(self.t_s), np.float64(self.t_l)))


def dv_max(v_c: np.ndarray, v_prev: np.ndarray) -> float:
    """``max_i(|v_c,i − v_c,i,prev|, |0 − v_c,i|)``, the velocity change of eq 5.17, mm/s.

    Parameters
    ----------
    v_c, v_prev : ndarray, shape (6,)
        Target velocity of this block and of the previous one (mm/s).
    """
    return float(max(abs(v_c - v_prev).max(initial=0.0), abs(v_c).max(initial=0.0)))


def acceleration_times(dv_mm_s, jerk_mm_s3: float, accel_mm_s2: float):
    """``(t_s, t_l)`` for the largest velocity change ``dv_mm_s`` (eqs 5.17–5.20), seconds.

    ``dv_mm_s`` is a float (floats returned) or an array (arrays, elementwise).
    """
    dv = np.abs(dv_mm_s)
    t_s = np.sqrt(dv / jerk_mm_s3)                            # 5.17
    t_s_peak = accel_mm_s2 / jerk_mm_s3                      # 5.18
    over = t_s > t_s_peak                                    # 5.19, else 5.20
    if np.ndim(dv_mm_s) == 0:
        return ((t_s_peak, float(dv / (jerk_mm_s3 * t_s_peak) - t_s_peak)) if over
                else (float(t_s), 0.0))
    if not over.any():
        return t_s, np.zeros_like(t_s)
    return (np.where(over, t_s_peak, t_s),
            np.where(over, dv / (jerk_mm_s3 * t_s_peak) - t_s_peak, 0.0))


def scurve_times(dv_mm_s: np.ndarray, t_m_s: np.ndarray, jerk_mm_s3: float, accel_mm_s2: float,
                 short_moves: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_s, t_l, t_c)`` arrays of blocks with velocity changes ``dv`` and move times ``t_m``.

    Eqs 5.17–5.21 and, with ``short_moves``, the short-move rules 5.22–5.24 (see
    :func:`time_parameters`); without, ``t_c = t_m − t_a`` may be negative (the caller stretches).
    """
    t_s, t_l = acceleration_times(np.asarray(dv_mm_s, dtype=float), jerk_mm_s3, accel_mm_s2)
    if not short_moves:
        return t_s, t_l, t_m_s - 2.0 * t_s - t_l
    t_a = 2.0 * t_s + t_l
    short = ~(t_a <= t_m_s)                                  # 5.22: t_a = t_m, t_c = 0
    if not short.any():
        return t_s, t_l, t_m_s - t_a                         # 5.21
    t_s_peak = accel_mm_s2 / jerk_mm_s3
    half = 0.5 * t_m_s
    tri = half < t_s_peak                                    # 5.23, else 5.24
    return (np.where(short, np.where(tri, half, t_s_peak), t_s),
            np.where(short, np.where(tri, 0.0, t_m_s - 2.0 * t_s_peak), t_l),
            np.where(short, 0.0, t_m_s - t_a))


def time_parameters(dv_mm_s: float, t_m_s: float, jerk_mm_s3: float,
                    accel_mm_s2: float) -> SCurveTimes:
    """Time parameters of one block, eqs 5.17–5.24, including the short-move rules of §5.3.3.

    Parameters
    ----------
    dv_mm_s : float
        Largest velocity change among the axes, :func:`dv_max` (mm/s).
    t_m_s : float
        Move time ``|ΔG| / v_0`` (eq 5.7), s.
    jerk_mm_s3, accel_mm_s2 : float
        ``J_peak`` and ``a_peak``.

    Notes
    -----
    When ``t_a > t_m`` the thesis sets ``t_a = t_m``, ``t_c = 0`` (5.22) and then ``t_s = t_m/2``,
    ``t_l = 0`` if ``t_m/2 < t_s,peak`` (5.23; the text's condition "t_s < t_s,peak" is read with
    the *new* ``t_s = t_a/2``), else ``t_s = t_s,peak``, ``t_l = t_m − 2 t_s`` (5.24). These rules
    keep the distance (eq 5.16 holds for any ``t_a``) but the per-axis jerk ``Δv/(t_s(t_s+t_l))``
    then exceeds ``J_peak``: see docs/interpolation.md. :class:`~tiarapost.interp.JointInterpolator`
    therefore stretches ``t_m`` first (:func:`min_move_time`) unless asked for the thesis verbatim.
    """
    t_s, t_l, t_c = scurve_times(np.array([dv_mm_s], float), np.array([t_m_s], float),
                                 jerk_mm_s3, accel_mm_s2)
    return SCurveTimes(float(t_s[0]), float(t_l[0]), float(t_c[0]), float(t_m_s))


def min_move_time(d_mm, jerk_mm_s3: float, accel_mm_s2: float, vel_mm_s: float):
    """Shortest ``t_m`` of a single move of the largest axis distance ``d_mm`` within the limits.

    The single move (``v_prev = 0``) keeps ``v_c = d/t_m ≤ v_peak`` and ``t_a(v_c) ≤ t_m`` so that
    eqs 5.21 apply without the short-move rules. ``t_m − t_a(d/t_m)`` increases with ``t_m``, so
    the bound is the root of ``t_m = t_a(d/t_m)``: ``(4d/J)^(1/3)`` on the triangular branch
    (``v_c ≤ a²/J``), else ``(a/J + sqrt((a/J)² + 4d/a)) / 2``. ``d_mm``: a float (float
    returned) or an array (elementwise).
    """
    d = np.abs(np.asarray(d_mm, dtype=float)).reshape(-1)
    j, a = jerk_mm_s3, accel_mm_s2
    # the C library's pow, as Python's float ** (numpy's SIMD power differs in the last bit)
    t = np.array([x ** (1.0 / 3.0) for x in (4.0 * d / j).tolist()]).reshape(d.shape)
    trap = np.divide(d, t, out=np.zeros_like(d), where=t > 0.0) > a * a / j
    if trap.any():
        r = a / j
        t = np.where(trap, 0.5 * (r + np.sqrt(r * r + 4.0 * d / a)), t)
    t = np.where(d == 0.0, 0.0, np.maximum(t, d / vel_mm_s))
    if np.ndim(d_mm) == 0:
        return float(t[0])
    return t


class BlendResult(NamedTuple):
    """:func:`blend_loop` of ``n`` blocks: arrays over the blocks."""

    v_c: np.ndarray         # (A, n) target velocity, mm/s (eq 5.27)
    t_s: np.ndarray         # (n,) time parameters consistent with v_c (eqs 5.17–5.21 [5.22–5.24])
    t_l: np.ndarray
    t_c: np.ndarray
    iterations: np.ndarray  # (n,) passes through steps 2–4
    error_mm: np.ndarray    # (n,) max_i |P_error,i| of eq 5.28 at exit
    converged: np.ndarray   # (n,) bool: error below 1 BLU (False: diverged or out of iterations)


def blend_loop(p_rem_mm: np.ndarray, v_prev_mm_s: np.ndarray, p_move_mm: np.ndarray,
               t_m_s: np.ndarray, jerk_mm_s3: float, accel_mm_s2: float, blu_mm: float,
               short_moves: bool = True) -> BlendResult:
    """The convergence loop of §5.4 for ``n`` blocks at once, each iterated until it converges.

    Arrays ``(A, n)`` — axes first, so that the maxima over the axes are fast — of ``P_disp −
    P_ini`` (block end minus the actual start), start velocity and the block's own displacement
    (eq 5.8, for the step-1 estimate, eq 5.9), and move times ``t_m`` (n,). Each block runs
    exactly the scalar loop of :func:`blend_target_velocity` (same operations, same stop rule);
    only the blocks still iterating are computed.
    """
    j, a = jerk_mm_s3, accel_mm_s2
    n = len(t_m_s)
    out_v = np.empty((p_rem_mm.shape[0], n))
    out_t = np.empty((3, n))
    out_it = np.zeros(n, np.int64)
    out_err = np.full(n, np.inf)
    ok = np.zeros(n, bool)
    tm = np.asarray(t_m_s, dtype=float)
    # eq 5.27 is v = c1 − c2 t_a; then eq 5.28 is P_error = t_m c2 (t_a,used − t_a,new)
    c1 = p_rem_mm / tm
    c2 = 0.5 * v_prev_mm_s / tm
    gain = tm * np.abs(c2).max(axis=0)
    vp = v_prev_mm_s

    t_s_peak = a / j

    def times_for(v, vp, tm):
        dv = np.maximum(np.abs(v - vp), np.abs(v)).max(axis=0)       # eq 5.17's numerator
        if short_moves:
            return scurve_times(dv, tm, j, a, True)
        # acceleration_times (dv ≥ 0), t_c at the exit: the same operations, fewer calls
        t_s = np.sqrt(dv / j)
        over = t_s > t_s_peak
        if not over.any():
            return t_s, np.zeros_like(t_s), None
        return (np.where(over, t_s_peak, t_s),
                np.where(over, dv / (j * t_s_peak) - t_s_peak, 0.0), None)

    ts, tl, tc = times_for(p_move_mm / tm, vp, tm)                   # step 1 (eq 5.9, 5.17–5.21)
    t_a = 2.0 * ts + tl
    idx = np.arange(n)
    for it in range(1, BLEND_MAX_ITER + 1):
        v = c1 - c2 * t_a                                             # step 2, eq 5.27
        ts, tl, tc = times_for(v, vp, tm)                             # step 3
        t_a_new = 2.0 * ts + tl
        err = gain * np.abs(t_a - t_a_new)                            # step 4, eq 5.28
        t_a = t_a_new
        go = (err >= blu_mm) & (err <= BLEND_DIVERGED_MM)   # not done, not diverged (inf, NaN)
        if it < BLEND_MAX_ITER and go.all():
            continue
        if tc is None:
            tc = tm - 2.0 * ts - tl                                   # eq 5.21
        done = err < blu_mm
        stop = ~go
        if it == BLEND_MAX_ITER:
            stop[:] = True
        if not stop.any():
            continue
        if stop.all() and len(idx) == n:                              # all at once
            return BlendResult(v, ts, tl, tc, np.full(n, it), err, done)
        k = idx[stop]
        out_v[:, k], out_t[0, k], out_t[1, k], out_t[2, k] = v[:, stop], ts[stop], tl[stop], \
            tc[stop]
        out_it[k], out_err[k], ok[k] = it, err[stop], done[stop]
        if stop.all():
            break
        keep = ~stop
        idx, c1, c2, gain, vp, tm = idx[keep], c1[:, keep], c2[:, keep], gain[keep], \
            vp[:, keep], tm[keep]
        ts, tl, t_a = ts[keep], tl[keep], t_a[keep]
    return BlendResult(out_v, out_t[0], out_t[1], out_t[2], out_it, out_err, ok)


def blend_target_velocity(p_rem_mm: np.ndarray, v_prev_mm_s: np.ndarray, p_move_mm: np.ndarray,
                          t_m_s: float, jerk_mm_s3: float, accel_mm_s2: float, blu_mm: float,
                          short_moves: bool = True) -> tuple[np.ndarray, SCurveTimes, int, float]:
    """Target velocity and time parameters of one blended block: the convergence loop of §5.4.

    Parameters
    ----------
    p_rem_mm : ndarray, shape (6,)
        ``P_disp,i − P_ini,i``: block end minus the actual position where the block starts.
    v_prev_mm_s : ndarray, shape (6,)
        Velocity at the block start (the previous target velocity; zero for a single move).
    p_move_mm : ndarray, shape (6,)
        The block's own displacement (eq 5.8), used for the step-1 estimate (eq 5.9).
    t_m_s : float
        Move time (eq 5.7).
    blu_mm : float
        Stop criterion: ``max_i |P_error,i| < 1 BLU`` (eq 5.28).
    short_moves : bool
        Apply eqs 5.22–5.24 when ``t_a > t_m`` (True) or return ``t_c < 0`` for the caller to
        stretch ``t_m`` (False).

    Returns
    -------
    v_c : ndarray, shape (6,)
        Target velocity (mm/s), eq 5.27.
    times : SCurveTimes
        Time parameters consistent with ``v_c`` (eqs 5.17–5.21, [5.22–5.24]).
    iterations : int
        Passes through steps 2–4.
    error_mm : float
        ``max_i |P_error,i|`` of eq 5.28 at exit (< ``blu_mm``).
    """
    r = blend_loop(np.asarray(p_rem_mm, float)[:, None], np.asarray(v_prev_mm_s, float)[:, None],
                   np.asarray(p_move_mm, float)[:, None], np.array([t_m_s], float), jerk_mm_s3,
                   accel_mm_s2, blu_mm, short_moves)
    if not r.converged[0]:
        raise NumericalError(f"blended-move loop (§5.4) did not converge below 1 BLU "
                             f"({r.error_mm[0]:.3g} mm after {r.iterations[0]} iterations)")
    times = SCurveTimes(float(r.t_s[0]), float(r.t_l[0]), float(r.t_c[0]), float(t_m_s))
    return r.v_c[:, 0], times, int(r.iterations[0]), float(r.error_mm[0])


def move_phases(v_prev: np.ndarray, v_c: np.ndarray, times: SCurveTimes,
                stop: bool) -> tuple[np.ndarray, np.ndarray]:
    """Constant-jerk phases of one block (:func:`block_phases`), zero-length phases dropped.

    Returns ``durations`` (M,) s and ``jerk`` (M, 6) mm/s³.
    """
    durs, jerk = block_phases(np.asarray(v_prev, float)[None], np.asarray(v_c, float)[None],
                              *(np.array([x], float) for x in (times.t_s, times.t_l, times.t_c)),
                              np.array([stop]))
    keep = durs[0] > 0.0
    return durs[0][keep], jerk[0][keep]


@dataclass(frozen=True)
class PiecewiseJerk:
    """Piecewise-constant-jerk motion of ``A`` axes: eqs 5.2–5.5 in closed form.

    Attributes
    ----------
    t0 : ndarray, shape (M,)
        Phase start times (s), increasing. The last phase extends to +inf.
    jerk, p0, v0, a0 : ndarray, shape (M, A)
        Jerk of each phase and position/velocity/acceleration at its start.
    """

    t0: np.ndarray
    jerk: np.ndarray
    p0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray

    @classmethod
    def integrate(cls, t_start: float, durations: np.ndarray, jerk: np.ndarray, p: np.ndarray,
                  v: np.ndarray, a: np.ndarray) -> tuple["PiecewiseJerk", tuple[np.ndarray, ...]]:
        """Integrate phases exactly from state ``(p, v, a)`` (A,) at ``t_start``.

        Returns the profile and the end state ``(t_end, p, v, a)``. Vectorised with exclusive
        cumulative sums of the per-phase increments of eqs 5.3–5.5.
        """
        dt = np.asarray(durations, dtype=float)
        j = np.asarray(jerk, dtype=float)
        p_s, v_s, a_s = (x[:, 0] for x in integrate_phases(
            dt[:, None], j[:, None], np.asarray(p, float), np.asarray(v, float),
            np.asarray(a, float)))
        t0 = t_start + np.concatenate(([0.0], np.cumsum(dt)))
        if len(dt):
            d = dt[-1]
            end = (float(t0[-1]), p_s[-1] + v_s[-1] * d + a_s[-1] * d**2 / 2 + j[-1] * d**3 / 6,
                   v_s[-1] + a_s[-1] * d + j[-1] * d**2 / 2, a_s[-1] + j[-1] * d)
        else:
            end = (float(t_start), np.asarray(p, float), np.asarray(v, float),
                   np.asarray(a, float))
        return cls(t0[:-1], j, p_s, v_s, a_s), end

    def coefficients(self) -> np.ndarray:
        """Power-basis coefficients ``(M, 4, 4A)`` of ``[position | velocity | acceleration |
        jerk]`` in ``τ = t − t0``: row ``r`` multiplies ``τ**r`` (eqs 5.2–5.5)."""
        m, n_ax = self.jerk.shape
        c = np.zeros((m, 4, 4 * n_ax))
        j, a, v, p = self.jerk, self.a0, self.v0, self.p0
        c[:, 0, :n_ax], c[:, 1, :n_ax], c[:, 2, :n_ax], c[:, 3, :n_ax] = p, v, a / 2.0, j / 6.0
        c[:, 0, n_ax:2 * n_ax], c[:, 1, n_ax:2 * n_ax], c[:, 2, n_ax:2 * n_ax] = v, a, j / 2.0
        c[:, 0, 2 * n_ax:3 * n_ax], c[:, 1, 2 * n_ax:3 * n_ax] = a, j
        c[:, 0, 3 * n_ax:] = j
        return c

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration, jerk at sorted times ``t`` (N,) → four (N, A) arrays.

        Times before the first phase are evaluated on the first phase.
        """
        t = np.asarray(t, dtype=float)
        n_ax = self.jerk.shape[1]
        ph = np.maximum(np.searchsorted(self.t0, t, side="right") - 1, 0)
        tau = (t - self.t0[ph])[:, None]
        c = self.coefficients()[ph]                                 # (N, 4, 4A)
        out = c[:, 3] * tau
        for r in (2, 1, 0):                                         # Horner's rule
            out += c[:, r]
            if r:
                out *= tau
        return tuple(out[:, q * n_ax:(q + 1) * n_ax] for q in range(4))
