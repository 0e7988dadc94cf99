"""Closed-form integration of piecewise-constant-jerk motion (thesis eqs 5.2–5.5).

:class:`PiecewiseJerk` integrates phases of constant jerk exactly with cumulative sums and
evaluates them at sorted times; the segmented integration (:func:`integrate_phases`) serves the
joint mode's timeline (:mod:`.timeline`), whose samples the C kernel ``_ceval.cubics`` evaluates
(docs/native.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
