"""The thesis' S-curve timing law (chapter 5, §5.2–§5.4) and a closed-form piecewise-jerk evaluator.

Every block moves all six slides with the same time parameters (§5.3.2):

* ``t_s`` — jerk time (constant ±J phases 1, 3, 5, 7), eq 5.17, capped at ``t_s,peak`` (5.18);
* ``t_l`` — constant-acceleration time (phases 2, 6), eqs 5.19/5.20;
* ``t_a = 2 t_s + t_l`` — acceleration time (5.1); ``t_c = t_m − t_a`` — constant velocity (5.21);
* short moves (``t_a > t_m``): eqs 5.22–5.24.

The per-axis jerk of a velocity change ``Δv_i`` is ``Δv_i / (t_s (t_s + t_l))`` (eq 5.10) and its
acceleration ``Δv_i / (t_s + t_l)`` (eq 5.11). Blended moves find the target velocity with the
convergence loop of §5.4 (eqs 5.27/5.28), :func:`blend_target_velocity`.

:class:`PiecewiseJerk` is the closed-form, vectorised evaluator of eqs 5.2–5.5: phases of constant
jerk, integrated exactly with cumulative sums, evaluated at sorted times by small matrix products.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError

#: relative slack when comparing a computed time or velocity with a limit
LIMIT_REL_TOL = 1e-9
#: maximum iterations of the §5.4 convergence loop (steps 2–4)
BLEND_MAX_ITER = 200
#: a §5.4 loop whose position error grows past this has diverged (t_m far too short for t_a)
BLEND_DIVERGED_MM = 1e9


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
        d = self.t_s * (self.t_s + self.t_l)
        return 1.0 / d if d > 0.0 else 0.0


def dv_max(v_c: np.ndarray, v_prev: np.ndarray) -> float:
    """``max_i(|v_c,i − v_c,i,prev|, |0 − v_c,i|)``, the velocity change of eq 5.17, mm/s.

    Parameters
    ----------
    v_c, v_prev : ndarray, shape (6,)
        Target velocity of this block and of the previous one (mm/s).
    """
    return float(max(abs(v_c - v_prev).max(initial=0.0), abs(v_c).max(initial=0.0)))


def acceleration_times(dv_mm_s: float, jerk_mm_s3: float, accel_mm_s2: float) -> tuple[float, float]:
    """``(t_s, t_l)`` for the largest velocity change ``dv_mm_s`` (eqs 5.17–5.20), seconds."""
    t_s = float(np.sqrt(abs(dv_mm_s) / jerk_mm_s3))          # 5.17
    t_s_peak = accel_mm_s2 / jerk_mm_s3                      # 5.18
    if t_s > t_s_peak:                                       # 5.19
        return t_s_peak, abs(dv_mm_s) / (jerk_mm_s3 * t_s_peak) - t_s_peak
    return t_s, 0.0                                          # 5.20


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
    t_s, t_l = acceleration_times(dv_mm_s, jerk_mm_s3, accel_mm_s2)
    t_a = 2.0 * t_s + t_l
    if t_a <= t_m_s:
        return SCurveTimes(t_s, t_l, t_m_s - t_a, t_m_s)    # 5.21
    t_a = t_m_s                                              # 5.22: t_a = t_m, t_c = 0
    t_s_peak = accel_mm_s2 / jerk_mm_s3
    if 0.5 * t_a < t_s_peak:                                 # 5.23
        return SCurveTimes(0.5 * t_a, 0.0, 0.0, t_m_s)
    return SCurveTimes(t_s_peak, t_a - 2.0 * t_s_peak, 0.0, t_m_s)   # 5.24


def min_move_time(d_mm: float, jerk_mm_s3: float, accel_mm_s2: float, vel_mm_s: float) -> float:
    """Shortest ``t_m`` of a single move of the largest axis distance ``d_mm`` within the limits.

    The single move (``v_prev = 0``) keeps ``v_c = d/t_m ≤ v_peak`` and ``t_a(v_c) ≤ t_m`` so that
    eqs 5.21 apply without the short-move rules. ``t_m − t_a(d/t_m)`` increases with ``t_m``, so
    the bound is the root of ``t_m = t_a(d/t_m)``: ``(4d/J)^(1/3)`` on the triangular branch
    (``v_c ≤ a²/J``), else ``(a/J + sqrt((a/J)² + 4d/a)) / 2``.
    """
    d = abs(d_mm)
    if d == 0.0:
        return 0.0
    j, a = jerk_mm_s3, accel_mm_s2
    t = (4.0 * d / j) ** (1.0 / 3.0)
    if d / t > a * a / j:
        r = a / j
        t = 0.5 * (r + np.sqrt(r * r + 4.0 * d / a))
    return float(max(t, d / vel_mm_s))


def blend_target_velocity(p_rem_mm: np.ndarray, v_prev_mm_s: np.ndarray, p_move_mm: np.ndarray,
                          t_m_s: float, jerk_mm_s3: float, accel_mm_s2: float, blu_mm: float,
                          short_moves: bool = True) -> tuple[np.ndarray, SCurveTimes, int, float]:
    """Target velocity and time parameters of a blended block: the convergence loop of §5.4.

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
    # Six-element vectors: plain Python floats are several times faster than numpy calls here.
    j, a = jerk_mm_s3, accel_mm_s2
    vp = v_prev_mm_s.tolist()

    def times_for(v: list) -> SCurveTimes:
        dv = max(max(abs(x - y), abs(x)) for x, y in zip(v, vp))      # eq 5.17's numerator
        if short_moves:
            return time_parameters(dv, t_m_s, j, a)
        t_s, t_l = acceleration_times(dv, j, a)
        return SCurveTimes(t_s, t_l, t_m_s - 2.0 * t_s - t_l, t_m_s)

    # eq 5.27 is v = c1 − c2 t_a; then eq 5.28 is P_error = t_m c2 (t_a,used − t_a,new)
    c1 = [x / t_m_s for x in p_rem_mm.tolist()]
    c2 = [0.5 * x / t_m_s for x in vp]
    c2_max = max(abs(x) for x in c2)
    times = times_for([x / t_m_s for x in p_move_mm.tolist()])   # step 1 (eq 5.9, 5.17–5.21)
    err = np.inf
    for it in range(1, BLEND_MAX_ITER + 1):
        t_a = times.t_a
        v = [x - y * t_a for x, y in zip(c1, c2)]                     # step 2, eq 5.27
        times = times_for(v)                                          # step 3
        err = t_m_s * c2_max * abs(t_a - times.t_a)                   # step 4, eq 5.28
        if err < blu_mm:
            return np.array(v), times, it, err
        if not np.isfinite(err) or err > BLEND_DIVERGED_MM:
            break
    raise NumericalError(f"blended-move loop (§5.4) did not converge below 1 BLU "
                         f"({err:.3g} mm after {it} iterations)")


def move_phases(v_prev: np.ndarray, v_c: np.ndarray, times: SCurveTimes,
                stop: bool) -> tuple[np.ndarray, np.ndarray]:
    """Constant-jerk phases of one block (Tables 5.2–5.5 and phases 5–7).

    Returns ``durations`` (M,) s and ``jerk`` (M, 6) mm/s³: phases 1–3 (``v_prev → v_c``),
    phase 4 (``t_c``), and, if ``stop``, phases 5–7 (``v_c → 0``, eq 5.14). Zero-length phases
    are dropped.
    """
    k = times.jerk_scale
    d = np.array([times.t_s, times.t_l, times.t_s, times.t_c] +
                 ([times.t_s, times.t_l, times.t_s] if stop else []))
    jerk = np.zeros((len(d), len(v_c)))
    jerk[0] = (v_c - v_prev) * k                             # eq 5.10
    jerk[2] = -jerk[0]
    if stop:
        jerk[4] = -v_c * k                                   # eq 5.14
        jerk[6] = -jerk[4]
    keep = d > 0.0
    if keep.all():
        return d, jerk
    return d[keep], jerk[keep]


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
        first = np.zeros(len(dt), dtype=np.int64)
        p_s, v_s, a_s = integrate_segments(dt, j, first, p, v, a)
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
        out = np.empty((len(t), 4 * n_ax))
        starts = np.searchsorted(t, self.t0, side="left")
        starts[0] = 0
        ends = np.append(starts[1:], len(t))
        eval_phases(starts, ends, self.coefficients(), out, self.t0, t=t)
        return tuple(out[:, q * n_ax:(q + 1) * n_ax] for q in range(4))


#: rows per matrix product (and length of the cached power basis); larger products make
#: OpenBLAS start threads, slow on shared cores
ROWS_PER_PRODUCT = 4096
#: pieces with fewer rows are evaluated together by one per-row gather instead of a product each
SHORT_PHASE_ROWS = 24
#: ``[1, k, k², k³]`` for ``k = 0 … ROWS_PER_PRODUCT − 1``: exact integers in float64 (k³ < 2⁵³)
_K = np.arange(ROWS_PER_PRODUCT, dtype=float)
_BASIS = np.stack([np.ones_like(_K), _K, _K * _K, _K * _K * _K], axis=1)
_BASIS.flags.writeable = False

#: Taylor shift of a cubic to ``τ = τ_0 + k T``: ``d_j = T^j Σ_k C(k, j) τ_0^(k−j) c_k``, as
#: ``S[j, k] = _SHIFT_BINOM[j, k] τ_0^_SHIFT_EXP[j, k] T^j`` (upper triangular)
_SHIFT_EXP = np.maximum(np.arange(4)[None, :] - np.arange(4)[:, None], 0)
_SHIFT_BINOM = np.array([[1.0, 1.0, 1.0, 1.0], [0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 1.0, 3.0],
                         [0.0, 0.0, 0.0, 1.0]])


@functools.lru_cache(maxsize=8)
def _shift_scale(period: float) -> np.ndarray:
    """``C(k, j) T^j`` (4, 4), the constant factor of the Taylor shift for sample period ``T``."""
    return _SHIFT_BINOM * period ** np.arange(4)[:, None]


def eval_phases(starts: np.ndarray, ends: np.ndarray, coeffs: np.ndarray, out: np.ndarray,
                origin: np.ndarray, t: np.ndarray | None = None, period: float | None = None,
                accumulate: bool = False) -> None:
    """``out[starts[k]:ends[k]] (+)= [1, τ, τ², τ³] @ coeffs[k]`` for every phase ``k``.

    The closed-form evaluation of polynomial phases at sorted sample times, vectorised, with no
    per-sample Python loop and no per-sample temporaries beyond the output:

    * uniform sampling (``period``): each phase is cut into pieces of ≤ :data:`ROWS_PER_PRODUCT`
      rows; every piece's cubic is re-expanded about its first sample in the sample index ``k``
      (Taylor shift ``d = S(τ_0, T) c``: ``d_0 = c(τ_0)``, ``d_1 = c'(τ_0) T``,
      ``d_2 = c''(τ_0) T²/2``, ``d_3 = c_3 T³``; one batched product for all pieces), so a piece
      is one product of the cached integer basis ``[1, k, k², k³]`` with its ``(4, C)``
      coefficients, written straight into ``out``;
    * arbitrary sorted times (``t``): the powers of ``τ = t − origin`` for all rows, then the same
      products.

    Pieces shorter than :data:`SHORT_PHASE_ROWS` are evaluated together by one gather.

    Parameters
    ----------
    starts, ends : ndarray of int, shape (M,)
        Row range of each phase in ``out`` (ranges do not overlap; empty ranges are skipped).
    coeffs : ndarray, shape (M, 4, C)
        Power-basis coefficients in ``τ`` (row ``r`` multiplies ``τ**r``).
    out : ndarray, shape (N, C)
        C-contiguous rows (may be a column slice when ``accumulate``).
    origin : ndarray, shape (M,)
        With ``t`` (N,): phase start times, ``τ = t − origin[k]``. With ``period``: ``τ`` of the
        phase's first row, and ``τ`` grows by ``period`` per row (uniform sampling).
    """
    rows = np.subtract(ends, starts)
    if t is not None:
        live = np.flatnonzero(rows > 0)
        starts, rows, origin, coeffs = starts[live], rows[live], origin[live], coeffs[live]
        first = np.cumsum(rows) - rows                   # first row of each phase in ``pw``
        ph = np.repeat(np.arange(len(live)), rows)
        pw = np.empty((len(ph), 4))
        pw[:, 0] = 1.0
        np.subtract(t[starts[ph] + np.arange(len(ph)) - first[ph]], origin[ph], out=pw[:, 1])
        np.multiply(pw[:, 1], pw[:, 1], out=pw[:, 2])
        np.multiply(pw[:, 2], pw[:, 1], out=pw[:, 3])
        _products(starts, rows, first, pw, coeffs, out, accumulate)
        return
    if len(out) > ROWS_PER_PRODUCT and rows.max() > ROWS_PER_PRODUCT:   # cut long phases
        pieces = np.maximum(-(-rows // ROWS_PER_PRODUCT), 1)
        ph = np.repeat(np.arange(len(rows)), pieces)
        i = np.arange(len(ph)) - (np.cumsum(pieces) - pieces)[ph]
        starts = starts[ph] + i * ROWS_PER_PRODUCT
        rows = np.clip(rows[ph] - i * ROWS_PER_PRODUCT, 0, ROWS_PER_PRODUCT)
        origin = origin[ph] + (i * ROWS_PER_PRODUCT) * period
        coeffs = coeffs[ph]
    shift = origin[:, None, None] ** _SHIFT_EXP
    shift *= _shift_scale(period)
    _products(starts, rows, None, _BASIS, shift @ coeffs, out, accumulate)


def _products(starts, rows, first, pw, coeffs, out, accumulate) -> None:
    """``out[starts[q]:+rows[q]] (+)= pw[first[q]:+rows[q]] @ coeffs[q]`` (``first`` None: 0)."""
    long_q = (rows >= SHORT_PHASE_ROWS).nonzero()[0]
    for q in long_q.tolist():
        a, r = int(starts[q]), int(rows[q])
        f = 0 if first is None else int(first[q])
        for i0 in range(0, r, ROWS_PER_PRODUCT):
            i1 = min(i0 + ROWS_PER_PRODUCT, r)
            src = pw[f + i0:f + i1]
            dst = out[a + i0:a + i1]
            if accumulate:
                dst += src @ coeffs[q]
            else:
                np.matmul(src, coeffs[q], out=dst)
    if np.count_nonzero(rows) > len(long_q):            # some short, non-empty pieces
        short = rows < SHORT_PHASE_ROWS
        s_rows = rows[short]
        ph = np.repeat(np.flatnonzero(short), s_rows)
        within = np.arange(len(ph)) - np.repeat(np.cumsum(s_rows) - s_rows, s_rows)
        r = starts[ph] + within
        src = pw[within] if first is None else pw[first[ph] + within]
        val = np.einsum("rk,rkc->rc", src, coeffs[ph])
        if accumulate:
            out[r] += val
        else:
            out[r] = val


def first_sample_at_or_after(t0: np.ndarray, period: float) -> np.ndarray:
    """Smallest integer ``k`` with ``k * period >= t0`` (elementwise, exact in float64)."""
    k = np.ceil(np.asarray(t0, dtype=float) / period).astype(np.int64)
    k -= ((k - 1) * period >= t0)
    k += (k * period < t0)
    return k


def seg_excl_cumsum(x: np.ndarray, first: np.ndarray) -> np.ndarray:
    """Exclusive cumulative sum along axis 0 restarting at each segment's first row.

    ``first`` (M,) holds, for every row, the index of its segment's first row.
    """
    excl = np.cumsum(x, axis=0) - x
    return excl - excl[first]


def integrate_segments(dt: np.ndarray, jerk: np.ndarray, first: np.ndarray, p: np.ndarray,
                       v: np.ndarray, a: np.ndarray | float = 0.0):
    """Exact integration of constant-jerk phases (eqs 5.3–5.5) in independent segments.

    Parameters
    ----------
    dt : ndarray, shape (M,)
        Phase durations, s.
    jerk : ndarray, shape (M, A)
    first : ndarray of int, shape (M,)
        Index of the first phase of each phase's segment.
    p, v, a : ndarray, shape (M, A) or (A,)
        State at the start of each phase's segment.

    Returns
    -------
    p_s, v_s, a_s : ndarray, shape (M, A)
        Position, velocity, acceleration at the start of every phase.
    """
    d = dt[:, None]
    a_s = a + seg_excl_cumsum(jerk * d, first)
    v_s = v + seg_excl_cumsum(a_s * d + jerk * d**2 / 2.0, first)
    p_s = p + seg_excl_cumsum(v_s * d + a_s * d**2 / 2.0 + jerk * d**3 / 6.0, first)
    return p_s, v_s, a_s
