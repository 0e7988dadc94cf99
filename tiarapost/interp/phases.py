"""Closed-form integration of piecewise-constant-jerk motion (thesis eqs 5.2–5.5).

:func:`integrate_phases` integrates phases of constant jerk exactly with cumulative sums; it
serves the joint mode's timeline (:mod:`.timeline`), whose samples the C kernel
``_ceval.cubics`` evaluates (docs/native.md). The same integration evaluated at arbitrary times
(``PiecewiseJerk``) is the tests' oracle, in ``tests/interp/scurve_laws.py``.
"""
from __future__ import annotations

import numpy as np


def first_sample_at_or_after(t0: np.ndarray, period: float) -> np.ndarray:
    """Smallest integer ``k`` with ``k * period >= t0`` (elementwise, exact in float64)."""
    k = np.ceil(np.asarray(t0, dtype=float) / period).astype(np.int64)
    k -= ((k - 1) * period >= t0)
    k += (k * period < t0)
    return k


def excl_cumsum(x: np.ndarray) -> np.ndarray:
    """Exclusive cumulative sum along axis 0 (the phases of each column summed in order)."""
    out = np.empty_like(x)
    out[0] = 0.0
    np.cumsum(x[:-1], axis=0, out=out[1:])
    return out


def integrate_phases(dt: np.ndarray, jerk: np.ndarray, p: np.ndarray, v: np.ndarray,
                     a: np.ndarray | float = 0.0):
    """Exact integration of constant-jerk phases (eqs 5.3–5.5): ``B`` independent sequences of
    ``P`` phases, phases first (so the sums along the phases run over contiguous rows).

    Parameters
    ----------
    dt : ndarray, shape (P, B)
        Phase durations, s (zero-length phases add nothing).
    jerk : ndarray, shape (P, B, A)
    p, v, a : ndarray, shape (B, A) (or broadcastable)
        State at the start of each sequence's first phase.

    Returns
    -------
    p_s, v_s, a_s : ndarray, shape (P, B, A)
        Position, velocity, acceleration at the start of every phase.
    """
    d = dt[:, :, None]
    d2 = d * d
    a_s = a + excl_cumsum(jerk * d)
    v_s = v + excl_cumsum(a_s * d + jerk * d2 / 2.0)
    p_s = p + excl_cumsum(v_s * d + a_s * d2 / 2.0 + jerk * (d2 * d) / 6.0)
    return p_s, v_s, a_s
