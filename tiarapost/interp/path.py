"""Cartesian mode: the geometric path through the programmed blocks, and its FK deviation measure.

The path is a chain of *pieces*, each a quintic Bézier curve in the 6-D space of tool tip ``G``
(mm, frame B) and un-normalised tool axis ``n`` over a path parameter ``σ`` (mm) that advances
linearly with the Bézier parameter ``u = (σ − σ0) / L``:

* a block's straight part is a Bézier with six equally spaced collinear control points — exactly
  the linear move ``G0 + σ t`` with ``n`` the linear interpolation of the block's start and end axis
  (the programmed path, as :class:`~tiarapost.blocks.Block` defines it); ``σ`` is tool-tip arc
  length, or ``ROT_WEIGHT_MM`` · tilt angle for a pure reorientation;
* a G64 junction between two blocks that are not tangent is rounded by a corner blend: control
  points ``C − d t1, C − 0.6 d t1, C − 0.2 d t1, C + 0.2 d t2, C + 0.6 d t2, C + d t2`` (``n``
  likewise along each block's own interpolation). Three collinear control points at each end
  make position, tangent (``dG/dσ = t``) and curvature (0) continuous with the adjoining lines, so
  the slide velocities and accelerations are continuous through the blend. Its point farthest
  from the corner C is the midpoint: ``|B(½) − C| = (3/16) d |t2 − t1| = 0.375 d sin(θ/2)``
  (θ the turn angle), so ``d`` keeps that ``≤`` the junction tolerance (G64 P,
  else the path tolerance), and ``d ≤`` half of each adjoining block.

A junction stops exactly (v = 0) after a G61 block, before/after a dwell or a program stop, and
where either side is a pure reorientation. Arcs arrive as chains of short ``"arc"`` blocks and
are blended like any other near-tangent polyline.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import sqrt
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..errors import ProgramError

#: a block moving the tool tip less than this (mm) is a pure reorientation (or nothing)
ZERO_LENGTH_MM = 1e-9
#: tool-axis change below this (rad) counts as none
ZERO_TILT_RAD = 1e-12
#: path parameter per radian of tool-axis tilt for a pure reorientation, mm/rad (≈ R_plat)
ROT_WEIGHT_MM = 270.0
#: junctions whose 6-D tangents differ by less than this are tangent: no blend needed
TANGENT_TOL = 1e-9
#: |B(½) − C| = BLEND_REACH · d · sin(θ/2) for the control points above (= 6/16 · 2)
BLEND_REACH = 0.375
#: the blend uses at most this fraction of each adjoining block
BLEND_MAX_FRACTION = 0.5
#: blends are planned to this fraction of the allowed corner tolerance (margin for FK round-off)
BLEND_TOL_FRACTION = 0.95
#: start and end poses of consecutive blocks further apart than this (mm) do not join: stop
CONTINUITY_MM = 1e-6
#: ... and further apart than this (mm, or unit-vector difference) are an error (a jump)
GAP_MM = 1e-3



@dataclass(frozen=True)
class Piece:
    """One Bézier piece of the path.

    Attributes
    ----------
    sigma0, length : float
        Path parameter at the start (mm) and the piece's extent in σ (mm, > 0).
    ctrl : ndarray, shape (6, 6)
        Control points: columns 0–2 tool tip G (mm), 3–5 un-normalised tool axis.
    block, line : int
        Source block index and program line the piece's samples are attributed to.
    feed_mm_s : float
        Tool-tip feed cap (for a pure reorientation: the cap on dσ/dt).
    tolerance_mm : float
        Largest distance from the programmed polyline this piece may have (0 for block parts).
    stop_after : bool
        The path stops exactly at the piece's end.
    rest_s : float
        Extra rest at the end (dwell), s.
    blend : bool
        A corner blend (True) or a block's straight part.
    """

    sigma0: float
    length: float
    ctrl: np.ndarray
    block: int
    line: int
    feed_mm_s: float
    tolerance_mm: float = 0.0
    stop_after: bool = False
    rest_s: float = 0.0
    blend: bool = False
    dwell_block: int = -1
    dwell_line: int = -1


_W_LINE = np.linspace(0.0, 1.0, 6)[:, None]
#: blend control points at these multiples of d before (−) / after (+) the corner
_W_BLEND = np.array([-1.0, -0.6, -0.2, 0.2, 0.6, 1.0])[:, None]


def _line_ctrl(G0, G1, n0, n1) -> np.ndarray:
    return np.concatenate([G0 + _W_LINE * (G1 - G0), n0 + _W_LINE * (n1 - n0)], axis=1)


def _tilt(n0: np.ndarray, n1: np.ndarray) -> float:
    c = float(n0 @ n1) / sqrt(float(n0 @ n0) * float(n1 @ n1))
    return float(np.arccos(min(1.0, max(-1.0, c))))


class _Seg:
    """A motion block while its pieces are being built."""

    __slots__ = ("block", "G0", "G1", "n0", "n1", "length", "rot_only", "d_in", "t", "ns")

    def __init__(self, block: Block, G0, G1, n0, n1, length: float, rot_only: bool):
        self.block, self.G0, self.G1, self.n0, self.n1 = block, G0, G1, n0, n1
        self.length, self.rot_only, self.d_in = length, rot_only, 0.0
        inv = 1.0 / length if length > 0.0 else 0.0
        self.t = (G1 - G0) * inv            # unit tangent of the tool tip
        self.ns = (n1 - n0) * inv           # d n / d(arc length)

    def piece(self, sigma: float, d_out: float, stop: bool, rest: float, dwell) -> Piece | None:
        b = self.block
        if self.rot_only:
            L = ROT_WEIGHT_MM * _tilt(self.n0, self.n1)
            ctrl = _line_ctrl(self.G0, self.G0, self.n0, self.n1)
        else:
            L = self.length - self.d_in - d_out
            e = self.length - d_out
            ctrl = _line_ctrl(self.G0 + self.d_in * self.t, self.G0 + e * self.t,
                              self.n0 + self.d_in * self.ns, self.n0 + e * self.ns)
        if L <= ZERO_LENGTH_MM:
            return None
        return Piece(sigma, L, ctrl, b.index, b.line, float(b.feed_mm_s), 0.0, stop, rest,
                     False, dwell[0], dwell[1])


def build_pieces(blocks: Iterable[Block], path_tolerance_mm: float) -> Iterator[Piece]:
    """Path pieces for a block stream, with one block of look-ahead (streaming, bounded memory).

    Dwell blocks become a rest at the end of the previous piece. A dwell before the first motion
    is not represented (the program starts at rest anyway).
    """
    sigma = 0.0
    prev: _Seg | None = None
    pending_rest = 0.0
    pending_dwell: tuple[int, int] = (-1, -1)
    dwell_between = False
    for b in blocks:
        if b.kind == "dwell":
            pending_rest += float(b.dwell_s)
            pending_dwell = (b.index, b.line)
            dwell_between = True
            continue
        G0, G1, n0, n1 = np.array((b.start.G, b.end.G, b.start.n, b.end.n), dtype=float)
        n0 /= sqrt(float(n0 @ n0))
        n1 /= sqrt(float(n1 @ n1))
        dG = G1 - G0
        length = sqrt(float(dG @ dG))
        rot_only = length < ZERO_LENGTH_MM
        if rot_only and _tilt(n0, n1) < ZERO_TILT_RAD:
            continue                                   # a null block: nothing moves
        if not (np.isfinite(b.feed_mm_s) and b.feed_mm_s > 0.0):
            raise ProgramError("<program>", b.line, b.column, f"{b.kind} block {b.index} has "
                               f"feed {b.feed_mm_s!r} mm/s; it must be positive")
        seg = _Seg(b, G0, G1, n0, n1, length, rot_only)
        if prev is None:
            prev, dwell_between = seg, False
            continue
        pb = prev.block
        gap = prev.G1 - seg.G0
        ngap = prev.n1 - seg.n0
        if float(gap @ gap) > GAP_MM**2 or float(ngap @ ngap) > GAP_MM**2:
            raise ProgramError("<program>", b.line, b.column,
                               f"block {b.index} starts {sqrt(float(gap @ gap)):.4g} mm away from "
                               f"where block {pb.index} ended; the path must be continuous")
        joined = float(gap @ gap) < CONTINUITY_MM**2 and float(ngap @ ngap) < CONTINUITY_MM**2
        blended = (pb.blend == "blended" and pb.stop is None and not dwell_between and joined
                   and not prev.rot_only and not seg.rot_only)
        dwell_between = False
        if not blended:
            p = prev.piece(sigma, 0.0, True, pending_rest, pending_dwell)
            pending_rest, pending_dwell = 0.0, (-1, -1)
        else:
            dt, dn = seg.t - prev.t, seg.ns - prev.ns
            two_sin = sqrt(float(dt @ dt))             # |t2 − t1| = 2 sin(θ/2)
            if two_sin + sqrt(float(dn @ dn)) < TANGENT_TOL:
                p = prev.piece(sigma, 0.0, False, 0.0, (-1, -1))
            else:
                tol = pb.tolerance_mm if pb.tolerance_mm > 0.0 else path_tolerance_mm
                d = BLEND_MAX_FRACTION * min(prev.length, seg.length)
                if two_sin > 0.0:
                    d = min(d, BLEND_TOL_FRACTION * tol / (BLEND_REACH * 0.5 * two_sin))
                p = prev.piece(sigma, d, False, 0.0, (-1, -1))
                if p is not None:
                    yield p
                    sigma += p.length
                w = _W_BLEND * d
                first = np.arange(6)[:, None] < 3
                tG = np.where(first, prev.t, seg.t)
                tn = np.where(first, prev.ns, seg.ns)
                ctrl = np.concatenate([prev.G1 + w * tG, prev.n1 + w * tn], axis=1)
                p = Piece(sigma, 2.0 * d, ctrl, pb.index, pb.line,
                          float(min(pb.feed_mm_s, b.feed_mm_s)), tol, False, 0.0, True)
                seg.d_in = d
        if p is not None:
            yield p
            sigma += p.length
        prev = seg
    if prev is not None:
        p = prev.piece(sigma, 0.0, True, pending_rest, pending_dwell)
        if p is not None:
            yield p


def evaluate(pieces_sigma0: np.ndarray, pieces_len: np.ndarray, pieces_ctrl: np.ndarray,
             sigma: np.ndarray, pieces_curved: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose on the path at parameters ``sigma`` (N,).

    Parameters
    ----------
    pieces_sigma0, pieces_len : ndarray (P,)
    pieces_ctrl : ndarray (P, 6, 6)
    sigma : ndarray (N,)
        Clipped to the pieces' range.
    pieces_curved : ndarray of bool (P,), optional
        Which pieces are blends (others are evaluated as straight lines); found if not given.

    Returns
    -------
    G (N, 3), n (N, 3) unit, idx (N,) piece index.
    """
    idx = np.clip(np.searchsorted(pieces_sigma0, sigma, side="right") - 1, 0, len(pieces_len) - 1)
    u = np.clip((sigma - pieces_sigma0[idx]) / pieces_len[idx], 0.0, 1.0)
    c0 = pieces_ctrl[:, 0, :]
    # straight parts are linear in u; only blend samples need the Bernstein sum
    X = c0[idx] + u[:, None] * (pieces_ctrl[:, 5, :] - c0)[idx]
    if pieces_curved is None:
        pieces_curved = np.abs(pieces_ctrl - (c0[:, None, :] + _W_LINE[None] * (
            pieces_ctrl[:, 5, :] - c0)[:, None, :])).max(axis=(1, 2)) > 0.0
    curved = np.flatnonzero(pieces_curved[idx])
    if len(curved):
        uc = u[curved]
        mc = 1.0 - uc
        u2, m2 = uc * uc, mc * mc
        w = np.stack([m2 * m2 * mc, 5.0 * uc * m2 * m2, 10.0 * u2 * m2 * mc,
                      10.0 * u2 * uc * m2, 5.0 * u2 * u2 * mc, u2 * u2 * uc], axis=1)
        X[curved] = np.einsum("nk,nkd->nd", w, pieces_ctrl[idx[curved]])
    n = X[:, 3:]
    n = n / np.sqrt(np.einsum("ni,ni->n", n, n))[:, None]
    return X[:, :3], n, idx
