"""G5 cubic and G5.1 quadratic splines, G5.2/G5.3 NURBS blocks: control points as LinuxCNC
2.9 builds them (``convert_spline``, ``convert_nurbs`` in ``interp_convert.cc``; the knot
vector and basis of ``nurbs_additional_functions.cc``), linearised within a chordal
tolerance.

* All in the XY plane (G17; "splines must be in the XY plane"), no Z, A, B or C word.
* **G5** ``X Y I J P Q``: cubic Bézier from the current point P0 through the control points
  P1 = P0 + (I, J) and P2 = end + (P, Q) to the end P3. I and J are given both or neither;
  neither = the previous G5's (−P, −Q) (a smooth continuation; 0, 0 before any G5); P and Q
  are required.
* **G5.1** ``X Y I J``: quadratic Bézier with the control point P0 + (I, J) (both required).
* **G5.2** ``X Y P [L]`` lines collect NURBS control points (weight P > 0 on each), the
  current point being the first (weight 1, or P of a first ``G5.2 P…`` line without X Y);
  ``L`` sets the order (degree + 1; only L > 3 changes the default 3). **G5.3** ends the
  block and makes the move; at least L points are needed. Knots (LinuxCNC's): clamped,
  uniform, integer: 0 (L times), 1, 2, …, n − L + 2 (L times), n + 1 control points.
* X Y are in the current distance mode and units; I J P Q are offsets, always incremental.

Linearisation: the curve is split into chords whose distance from the curve (checked at
the quarter points of every chord's parameter interval against the chord's point at the
same fraction, refining by halves) is at most the chordal tolerance;
the last point is the programmed end exactly. LinuxCNC's motion planner turns the curve
into biarcs of its own instead; both are within their tolerance of the same curve.
Deviation: a G5.2 block must be closed by G5.3 before any other motion (LinuxCNC silently
drops an unclosed one).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .codes import LineError

MAX_REFINEMENTS = 40
"""Halvings of a chord's parameter interval before giving up (never reached in practice)."""
MAX_CHORDS = 200_000
"""A curve needing more chords than this at the chordal tolerance is refused (resource
bound; a 1 m curve of 1 mm curvature radius needs ≈ 11,000 chords at 1 µm)."""


@dataclass(frozen=True)
class SplineState:
    """What LinuxCNC keeps between spline blocks: ``ij`` the default I J of the next G5
    (the last G5's −P, −Q), program units; ``points`` the open G5.2 block's control points
    ``(x_mm, y_mm, weight)`` in frame B (``()``: none open); ``order`` its order."""

    ij: tuple = (0.0, 0.0)
    points: tuple = ()
    order: int = 3


@dataclass(frozen=True)
class SplineContext:
    """``pos`` (3,) mm frame B; ``plane``; ``absolute`` (G90); ``unit`` mm per program unit;
    ``offset`` (3,) program origin in frame B, mm; ``tolerance_mm`` the chordal tolerance."""

    pos: tuple
    plane: str = "G17"
    absolute: bool = True
    unit: float = 1.0
    offset: tuple = (0.0, 0.0, 0.0)
    tolerance_mm: float = 0.001


def _num(words, letter):
    v = words.get(letter)
    return None if v is None else float(v)


def _check(code, words, ctx):
    if ctx.plane != "G17":
        raise LineError(f"splines must be in the XY plane ({code} under {ctx.plane})", "G")
    for letter in "ZABC":
        if letter in words:
            raise LineError(f"splines may not have motion in Z, A, B or C ({letter} word with "
                            f"{code})", letter)


def _end(words, ctx):
    x, y = ctx.pos[0], ctx.pos[1]
    u = ctx.unit
    vx, vy = _num(words, "X"), _num(words, "Y")
    if ctx.absolute:
        if vx is not None:
            x = vx * u + ctx.offset[0]
        if vy is not None:
            y = vy * u + ctx.offset[1]
    else:
        x += (vx or 0.0) * u
        y += (vy or 0.0) * u
    return x, y


def g5(words: dict, ctx: SplineContext, state: SplineState):
    """A G5 cubic spline block → (points (N, 3) mm, state)."""
    _check("G5", words, ctx)
    has_i, has_j = "I" in words, "J" in words
    if has_i != has_j:
        raise LineError("must specify both I and J, or neither, with G5", "I" if has_i else "J")
    if "P" not in words or "Q" not in words:
        raise LineError("must specify both P and Q with G5", "P" if "P" not in words else "Q")
    u = ctx.unit
    i, j = (_num(words, "I"), _num(words, "J")) if has_i else state.ij
    p, q = _num(words, "P"), _num(words, "Q")
    x0, y0 = ctx.pos[0], ctx.pos[1]
    x3, y3 = _end(words, ctx)
    ctrl = np.array([[x0, y0], [x0 + i * u, y0 + j * u], [x3 + p * u, y3 + q * u], [x3, y3]])
    pts = linearise(ctrl, np.ones(4), 4, ctx.tolerance_mm)
    return _lift(pts, ctx, (x3, y3)), replace(state, ij=(-p, -q))


def g5_1(words: dict, ctx: SplineContext, state: SplineState):
    """A G5.1 quadratic spline block → (points (N, 3) mm, state)."""
    _check("G5.1", words, ctx)
    if "I" not in words or "J" not in words:
        raise LineError("must specify both I and J with G5.1", "I" if "I" not in words else "J")
    u = ctx.unit
    x0, y0 = ctx.pos[0], ctx.pos[1]
    x2, y2 = _end(words, ctx)
    ctrl = np.array([[x0, y0], [x0 + _num(words, "I") * u, y0 + _num(words, "J") * u],
                     [x2, y2]])
    pts = linearise(ctrl, np.ones(3), 3, ctx.tolerance_mm)
    return _lift(pts, ctx, (x2, y2)), state


def g5_2(words: dict, ctx: SplineContext, state: SplineState) -> SplineState:
    """One G5.2 line (or a continuation line of an open block): adds its control point."""
    _check("G5.2", words, ctx)
    has_x, has_y = "X" in words, "Y" in words
    if has_x != has_y:
        raise LineError("you must specify both X and Y coordinates for NURBS control points",
                        "X" if has_x else "Y")
    p = _num(words, "P")
    points, order = state.points, state.order
    if not has_x and p is not None and p > 0 and points:
        raise LineError("can specify P without X and Y only for the first control point", "P")
    if points and (p is None or p <= 0):
        raise LineError("must specify positive weight P for every NURBS control point",
                        "P" if p is not None else "G")
    if not points:
        w0 = p if (not has_x and p is not None and p > 0) else 1.0
        points = ((ctx.pos[0], ctx.pos[1], w0),)
        order = 3
    L = _num(words, "L")
    if L is not None:
        if L != int(L) or L < 0:
            raise LineError("NURBS order L must be a non-negative integer", "L")
        if L > 3:
            order = int(L)
    if has_x:
        if p is None or p <= 0:
            raise LineError("must specify positive weight P for every NURBS control point",
                            "P" if p is not None else "G")
        x, y = _end(words, ctx)
        points = points + ((x, y, p),)
    return replace(state, points=points, order=order)


def g5_3(ctx: SplineContext, state: SplineState):
    """G5.3: the NURBS of the open block → (points (N, 3) mm, state with no open block)."""
    if not state.points:
        raise LineError("cannot use G5.3 without G5.2 first", "G")
    pts = np.asarray(state.points, dtype=float)
    if len(pts) < state.order:
        raise LineError(f"you must specify a number of control points at least equal to the "
                        f"order L = {state.order} (have {len(pts)}, the start point included)",
                        "G")
    end = (pts[-1, 0], pts[-1, 1])
    chords = linearise(pts[:, :2], pts[:, 2], state.order, ctx.tolerance_mm)
    return _lift(chords, ctx, end), replace(state, points=(), order=3)


def _lift(xy, ctx, end):
    out = np.empty((len(xy), 3))
    out[:, :2] = xy
    out[:, 2] = ctx.pos[2]
    out[-1, :2] = end
    return out


def knot_vector(n_points: int, order: int) -> np.ndarray:
    """LinuxCNC's ``nurbs_G5_knot_vector_creator``: clamped uniform integer knots."""
    n, k = n_points - 1, order
    i = np.arange(n + k + 1)
    return np.where(i < k, 0, np.where(i <= n, i - k + 1, n - k + 2)).astype(float)


def basis(u: np.ndarray, knots: np.ndarray, order: int) -> np.ndarray:
    """B-spline basis N_{i,order}(u) (Cox–de Boor), shape (len(u), len(knots) − order); the
    last non-empty span is closed so that u = the last knot is the end point."""
    u = np.asarray(u, dtype=float)[:, None]
    t = knots
    N = ((t[:-1] <= u) & (u < t[1:])).astype(float)
    last = np.nonzero(t[:-1] < t[1:])[0][-1]
    at_end = u[:, 0] >= t[-1]
    N[at_end] = 0.0
    N[at_end, last] = 1.0
    for k in range(2, order + 1):
        m = len(t) - k
        d1 = t[k - 1:k - 1 + m] - t[:m]
        d2 = t[k:k + m] - t[1:1 + m]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.where(d1 > 0, (u - t[:m]) / np.where(d1 > 0, d1, 1.0), 0.0)
            b = np.where(d2 > 0, (t[k:k + m] - u) / np.where(d2 > 0, d2, 1.0), 0.0)
        N = a * N[:, :m] + b * N[:, 1:m + 1]
    return N


def evaluate(ctrl: np.ndarray, weights: np.ndarray, order: int, u: np.ndarray) -> np.ndarray:
    """Points (len(u), 2) of the NURBS with LinuxCNC's knot vector at parameters u."""
    N = basis(u, knot_vector(len(ctrl), order), order) * weights
    return (N @ ctrl) / N.sum(axis=1)[:, None]


def linearise(ctrl, weights, order: int, tol_mm: float) -> np.ndarray:
    """Chord end points (N, 2) of a NURBS (the start point excluded, the last = the curve's
    end) such that the curve at the quarter points of every chord's parameter interval is
    within ``tol_mm`` of the chord's point at the same fraction (:func:`_deviation`)."""
    ctrl = np.asarray(ctrl, dtype=float)
    weights = np.asarray(weights, dtype=float)
    knots = knot_vector(len(ctrl), order)
    spans = np.unique(knots)
    # start with 4 intervals per knot span, then halve those that deviate too much
    a = (spans[:-1, None] + (spans[1:] - spans[:-1])[:, None] * np.arange(4) / 4).ravel()
    b = np.append(a[1:], spans[-1])
    done_a, done_b = [], []
    for _ in range(MAX_REFINEMENTS):
        if len(a) + sum(len(x) for x in done_a) > MAX_CHORDS:
            break
        s = np.stack([a, b, a + 0.25 * (b - a), a + 0.5 * (b - a), a + 0.75 * (b - a)], axis=1)
        p = evaluate(ctrl, weights, order, s.ravel()).reshape(len(a), 5, 2)
        dev = _deviation(p[:, 2:], p[:, 0], p[:, 1])
        bad = dev > tol_mm
        done_a.append(a[~bad])
        done_b.append(b[~bad])
        if not bad.any():
            break
        m = 0.5 * (a[bad] + b[bad])
        a, b = np.concatenate([a[bad], m]), np.concatenate([m, b[bad]])
    else:
        raise LineError("spline cannot be linearised within the chordal tolerance", "G")
    if len(a) + sum(len(x) for x in done_a) > MAX_CHORDS:
        raise LineError(f"spline needs more than {MAX_CHORDS} chords at the chordal tolerance "
                        f"{tol_mm} mm", "G")
    ends = np.sort(np.concatenate(done_b))
    return evaluate(ctrl, weights, order, ends)


def _deviation(p, c0, c1):
    """Largest distance of the curve points p (M, 3, 2) at the fractions 1/4, 1/2, 3/4 of
    their chords' parameter intervals from the points at the same fractions of the chords
    c0–c1 (M, 2): an upper bound of the distance to the chord that also catches a curve
    running past a chord's end (a cusp)."""
    f = np.array([0.25, 0.5, 0.75])[None, :, None]
    lin = c0[:, None, :] + f * (c1 - c0)[:, None, :]
    return np.sqrt(((p - lin) ** 2).sum(axis=2)).max(axis=1)
