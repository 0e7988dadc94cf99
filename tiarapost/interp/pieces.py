"""Cartesian mode: path pieces as arrays, and the pose on them.

The path is a chain of *pieces*, each a quintic Bézier curve in the 6-D space of tool tip ``G``
(mm, frame B) and un-normalised tool axis ``n`` over a path parameter ``σ`` (mm) that advances
linearly with the Bézier parameter ``u = (σ − σ0) / L``. A block's straight part has six equally
spaced collinear control points (``W_LINE``) and is evaluated as exactly linear in ``u``; corner
blends and smooth pieces (``is_blend``) in the power basis relative to their first control point.
:mod:`.path` builds the pieces from the programmed blocks.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


@dataclass
class PieceArrays:
    """Path pieces as arrays, in path order.

    Attributes
    ----------
    sigma0, length : ndarray (P,)
        Path parameter at each piece's start (mm) and its extent in σ (mm, > 0).
    ctrl : ndarray (P, 6, 6)
        Control points: columns 0–2 tool tip G (mm), 3–5 un-normalised tool axis.
    block, line : ndarray of int (P,)
        Source block index and program line the piece's samples are attributed to;
        ``block2``/``line2`` those of the second half of a corner blend (the block after it).
    feed : ndarray (P,)
        Tool-tip feed cap, mm/s (for a pure reorientation: the cap on dσ/dt).
    tolerance : ndarray (P,)
        Largest distance from the programmed polyline a piece may have (0 for block parts).
    stop_after : ndarray of bool (P,)
        The path stops exactly at the piece's end; ``rest_s`` extra rest there (dwell, s) and
        ``dwell_block``/``dwell_line`` the dwell's block (−1 if none).
    is_blend : ndarray of bool (P,)
        A corner blend (True) or a block's straight part.
    """

    sigma0: np.ndarray
    length: np.ndarray
    ctrl: np.ndarray
    block: np.ndarray
    block2: np.ndarray
    line: np.ndarray
    line2: np.ndarray
    feed: np.ndarray
    tolerance: np.ndarray
    stop_after: np.ndarray
    rest_s: np.ndarray
    dwell_block: np.ndarray
    dwell_line: np.ndarray
    is_blend: np.ndarray
    _tab: np.ndarray | None = field(default=None, repr=False, compare=False)
    _pow: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.sigma0)

    @property
    def end(self) -> float:
        return float(self.sigma0[-1] + self.length[-1]) if len(self.sigma0) else 0.0

    def pose(self, sigma: np.ndarray, with_u: bool = False):
        """G (N, 3), unit n (N, 3), piece index (N,) [and piece parameter u (N,)] at σ (N,)."""
        if self._tab is None:
            self._tab = _table(self.sigma0, self.length, self.ctrl)
        if self._pow is None:               # (kept by a copy with σ0 shifted: no σ in it)
            self._pow = _power(self.ctrl)
        G, n, idx, u = _evaluate(self._tab, self._pow, self.is_blend, sigma)
        return (G, n, idx, u) if with_u else (G, n, idx)

    def select(self, sel) -> "PieceArrays":
        """The pieces ``sel`` (slice, index or mask array)."""
        return PieceArrays(**{k: getattr(self, k)[sel] for k in _PIECE_FIELDS})

    @staticmethod
    def concat(parts: list["PieceArrays"]) -> "PieceArrays":
        parts = [p for p in parts if len(p)] or parts[:1]
        if len(parts) == 1:
            return parts[0]
        return PieceArrays(**{k: np.concatenate([getattr(p, k) for p in parts])
                              for k in _PIECE_FIELDS})

    @staticmethod
    def empty() -> "PieceArrays":
        z, zi, zb = np.zeros(0), np.zeros(0, np.int64), np.zeros(0, bool)
        return PieceArrays(z, z, np.zeros((0, 6, 6)), zi, zi, zi, zi, z, z, zb, z, zi, zi, zb)


_PIECE_FIELDS = [f.name for f in fields(PieceArrays) if not f.name.startswith("_")]
#: control-point weights of a straight part: ``ctrl = A + W_LINE (B − A)``, exactly linear in u
W_LINE = np.linspace(0.0, 1.0, 6)


def _table(sigma0: np.ndarray, length: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
    """Per piece, transposed (14, P): first control point (6), σ0, 1/length, last − first (6)
    (the rows every sample needs first: curved pieces do not use the last six)."""
    c0 = ctrl[:, 0, :]
    return np.ascontiguousarray(np.concatenate(
        [c0, sigma0[:, None], 1.0 / length[:, None], ctrl[:, 5, :] - c0], axis=1).T)


#: Bernstein (degree 5) → power basis: coefficient k of u^k is sum_j _B2P[k, j] P_j
_B2P = np.array([[1, 0, 0, 0, 0, 0], [-5, 5, 0, 0, 0, 0], [10, -20, 10, 0, 0, 0],
                 [-10, 30, -30, 10, 0, 0], [5, -20, 30, -20, 5, 0], [-1, 5, -10, 10, -5, 1]],
                dtype=float)


def _power(ctrl: np.ndarray) -> np.ndarray:
    """Power-basis coefficients of u^1..u^5 (5, 6, P) of ``ctrl − ctrl[0]`` (exact-ish
    differences, so µm blends at 2 m from the origin keep their precision)."""
    return np.ascontiguousarray(np.einsum("kj,pjd->kdp", _B2P[1:], ctrl - ctrl[:, :1, :]))


def _evaluate(table: np.ndarray, power: np.ndarray, curved_pieces: np.ndarray,
              sigma: np.ndarray):
    """Arrays are transposed (coordinate, sample) so every operation runs along the samples."""
    idx = np.searchsorted(table[6], sigma, side="right") - 1
    np.clip(idx, 0, table.shape[1] - 1, out=idx)
    curved = np.flatnonzero(curved_pieces[idx]) if curved_pieces.any() else idx[:0]
    every = len(curved) == len(idx)
    row = np.take(table[:8] if every else table, idx, axis=1)    # one gather (8 or 14, N)
    u = (sigma - row[6]) * row[7]
    np.clip(u, 0.0, 1.0, out=u)
    X = row[:6]
    if every:
        # blends: P0 + Horner in the power basis
        C = np.take(power, idx, axis=2)          # (5, 6, N)
        Y = C[4] * u
        for k in (3, 2, 1, 0):
            Y += C[k]
            Y *= u
        X += Y
    else:
        # straight parts stay exactly linear in u
        c0 = X[:, curved]                        # (a copy: X is updated in place next)
        X += u * row[8:14]
        if len(curved):
            C = np.take(power, idx[curved], axis=2)
            uc = u[curved]
            Y = C[4] * uc
            for k in (3, 2, 1, 0):
                Y += C[k]
                Y *= uc
            X[:, curved] = c0 + Y
    n = X[3:]
    n /= np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    Xt = X.T
    return Xt[:, :3], Xt[:, 3:], idx, u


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
    if pieces_curved is None:
        c0 = pieces_ctrl[:, 0, :]
        pieces_curved = np.abs(pieces_ctrl - (c0[:, None, :] + W_LINE[None, :, None] * (
            pieces_ctrl[:, 5, :] - c0)[:, None, :])).max(axis=(1, 2)) > 0.0
    G, n, idx, _ = _evaluate(_table(pieces_sigma0, pieces_len, pieces_ctrl),
                             _power(pieces_ctrl), pieces_curved, np.asarray(sigma, dtype=float))
    return G, n, idx
