"""Closed-form evaluation of piecewise-constant-jerk motion (thesis eqs 5.2–5.5).

:class:`PiecewiseJerk` integrates phases of constant jerk exactly with cumulative sums and
evaluates them at sorted times; :func:`eval_phases` evaluates polynomial phases at uniform (or
sorted) sample times by small matrix products, with no per-sample Python loop; the segmented
integration serves the joint mode's timeline (:mod:`.timeline`).
"""
from __future__ import annotations

import functools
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
        out = np.empty((len(t), 4 * n_ax))
        starts = np.searchsorted(t, self.t0, side="left")
        starts[0] = 0
        ends = np.append(starts[1:], len(t))
        eval_phases(starts, ends, self.coefficients(), out, self.t0, t=t)
        return tuple(out[:, q * n_ax:(q + 1) * n_ax] for q in range(4))


#: rows per matrix product (and length of the cached power basis); larger products make
#: OpenBLAS start threads, slow on shared cores
ROWS_PER_PRODUCT = 4096
#: pieces with fewer rows are multiplied by ``np.dot`` (less per call), longer by ``np.matmul``
#: (faster per row: 46 vs 65 µs for 4096 rows)
DOT_MAX_ROWS = 128
#: pieces with fewer rows are evaluated together by one per-row gather instead of a product each
#: (a product costs ≈ 1 µs, a gathered row ≈ 0.15 µs)
SHORT_PHASE_ROWS = 8
#: ``[1, k, k², k³]`` for ``k = 0 … ROWS_PER_PRODUCT − 1``: exact integers in float64 (k³ < 2⁵³)
_K = np.arange(ROWS_PER_PRODUCT, dtype=float)
_BASIS = np.stack([np.ones_like(_K), _K, _K * _K, _K * _K * _K], axis=1)
_BASIS.flags.writeable = False
#: ``_BASIS[:r]`` for every ``r`` (a slice costs as much as a small product's arithmetic)
_BASIS_ROWS = [_BASIS[:r] for r in range(ROWS_PER_PRODUCT + 1)]


def basis_rows(r: int) -> np.ndarray:
    """``[1, k, k², k³]`` for ``k = 0 … r − 1`` (``r ≤ ROWS_PER_PRODUCT``), read-only."""
    return _BASIS_ROWS[r]

#: Taylor shift of a cubic to ``τ = τ_0 + k T``: ``d_j = T^j Σ_k C(k, j) τ_0^(k−j) c_k``, as
#: ``S[j, k] = _SHIFT_BINOM[j, k] τ_0^_SHIFT_EXP[j, k] T^j`` (upper triangular)
_SHIFT_EXP = np.maximum(np.arange(4)[None, :] - np.arange(4)[:, None], 0)
_POWERS = np.arange(4)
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
    live = rows > 0
    if not live.all():
        starts, rows, origin, coeffs = starts[live], rows[live], origin[live], coeffs[live]
    _products(starts, rows, None, _BASIS, taylor_shift(origin, coeffs, period), out, accumulate)


def taylor_shift(origin: np.ndarray, coeffs: np.ndarray, period: float) -> np.ndarray:
    """Coefficients ``(M, 4, C)`` in the sample index ``k`` of cubics in ``τ = origin + k T``."""
    shift = (origin[:, None] ** _POWERS)[:, _SHIFT_EXP]       # τ_0^e: 4 powers a phase, not 16
    shift *= _shift_scale(period)
    return shift @ coeffs


def eval_phases_rows(starts: np.ndarray, ends: np.ndarray, coeffs: np.ndarray, out_t: np.ndarray,
                     origin: np.ndarray, period: float, accumulate: bool = False) -> None:
    """:func:`eval_phases` with uniform sampling, for few columns and phase ranges that do not
    overlap: every row's cubic gathered and evaluated by Horner's rule in its own
    ``τ = origin + i T`` (no Taylor shift: that is a stacked ``(4, 4) @ (4, C)`` product, a
    BLAS call a phase), a dozen numpy calls in all instead of a product per phase (which costs
    more than the arithmetic for a ``(25, 4) @ (4, 6)``; the pose tails). ``out_t`` is the
    output transposed, ``(C, N)``: ``out_t[:, starts[k]:ends[k]] = …``; with ``accumulate``,
    ``+=`` by ``np.add.at`` (the ranges may then overlap)."""
    rows = np.subtract(ends, starts)
    live = rows > 0
    if not live.all():
        starts, rows, origin, coeffs = starts[live], rows[live], origin[live], coeffs[live]
    if not len(rows):
        return
    first = np.cumsum(rows) - rows
    within = np.arange(int(first[-1] + rows[-1])) - np.repeat(first, rows)
    tau = within * period
    tau += np.repeat(origin, rows)
    # rows last (C, R): the arithmetic runs along the rows, not along the few columns
    ct = np.repeat(np.ascontiguousarray(coeffs.transpose(1, 2, 0)), rows, axis=2)
    val = ct[3] * tau
    val += ct[2]
    val *= tau
    val += ct[1]
    val *= tau
    val += ct[0]
    if accumulate:
        np.add.at(out_t, (slice(None), np.repeat(starts, rows) + within), val)
    else:
        out_t[:, np.repeat(starts, rows) + within] = val


def _products(starts, rows, first, pw, coeffs, out, accumulate) -> None:
    """``out[starts[q]:+rows[q]] (+)= pw[first[q]:+rows[q]] @ coeffs[q]`` (``first`` None: 0).

    Long pieces: one product each, straight into ``out`` (``np.dot`` when ``out`` is
    C-contiguous: the cheapest call); short ones together by one per-row gather.
    """
    long_q = (rows >= SHORT_PHASE_ROWS).nonzero()[0]
    if len(long_q) and first is None and not accumulate and out.flags.c_contiguous \
            and pw is _BASIS and rows.max() <= ROWS_PER_PRODUCT:
        # uniform sampling (one piece a phase): the leanest loop, a call per phase
        dot, matmul, basis = np.dot, np.matmul, _BASIS_ROWS
        for a, r, c in zip(starts[long_q].tolist(), rows[long_q].tolist(), coeffs[long_q]):
            (dot if r < DOT_MAX_ROWS else matmul)(basis[r], c, out[a:a + r])
    elif len(long_q):
        dot = np.dot if not accumulate and out.flags.c_contiguous else np.matmul
        f_all = [0] * len(long_q) if first is None else first[long_q].tolist()
        for a, r, f, c in zip(starts[long_q].tolist(), rows[long_q].tolist(), f_all,
                              coeffs[long_q]):
            for i0 in range(0, r, ROWS_PER_PRODUCT):
                i1 = min(i0 + ROWS_PER_PRODUCT, r)
                if accumulate:
                    out[a + i0:a + i1] += pw[f + i0:f + i1] @ c
                else:       # np.dot calls cheapest, np.matmul multiplies long pieces faster
                    (dot if i1 - i0 < DOT_MAX_ROWS else np.matmul)(
                        pw[f + i0:f + i1], c, out=out[a + i0:a + i1])
    if np.count_nonzero(rows) > len(long_q):            # some short, non-empty pieces
        short = rows < SHORT_PHASE_ROWS
        s_rows = rows[short]
        ph = np.repeat(np.flatnonzero(short), s_rows)
        within = np.arange(len(ph)) - np.repeat(np.cumsum(s_rows) - s_rows, s_rows)
        r = starts[ph] + within
        src = pw[within] if first is None else pw[first[ph] + within]
        val = np.matmul(src[:, None, :], coeffs[ph])[:, 0]
        if accumulate:              # overlapping pieces may share rows: add every one
            np.add.at(out, r, val)
        else:
            out[r] = val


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
