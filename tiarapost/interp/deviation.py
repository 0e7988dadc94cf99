"""Commanded path deviation, both modes: forward kinematics of emitted setpoints vs the program.

The programmed path is the polyline of the blocks' tool-tip moves (frame B, mm). A sample
attributed to block ``b`` is compared with the segments of ``b`` and of its neighbouring motion
blocks (cartesian corner blends and joint-mode blends cross block boundaries). FK (eq 6.2, damped
Newton) is warm-started from the sample's commanded pose. In joint mode this measures the bowing
of straight joint-space moves (docs/interpolation_cartesian.md); in cartesian mode it is the FK
round-off plus the corner rounding allowed by G64 P / the path tolerance.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..blocks import Block
from ..samples import SampleChunk

#: FK evaluated in batches of this many samples (bounded memory)
FK_BATCH = 65536


@dataclass(frozen=True)
class DeviationReport:
    """Tool-tip deviation of emitted setpoints from the programmed path.

    Attributes
    ----------
    max_mm : float
        Largest distance from FK(setpoint) to the programmed polyline (mm).
    at_block, at_line : int
        Block index and program line where it occurs (−1 if there are no samples).
    at_sample : int
        Index of that sample among those measured (its stream index if chunks were given).
    per_block_max : ndarray (B,)
        Largest deviation of the samples attributed to each input block (NaN if none), in the
        order of the ``blocks`` argument.
    fk_unconverged : int
        Samples whose forward kinematics did not converge (counted, excluded).
    samples : int
        Samples measured.
    """

    max_mm: float
    at_block: int
    at_line: int
    at_sample: int
    per_block_max: np.ndarray
    fk_unconverged: int
    samples: int

    def to_dict(self, sample_period_s: float | None = None,
                sample_index: np.ndarray | None = None) -> dict:
        """JSON-ready summary; ``sample_index`` maps measured samples to stream indices."""
        k = self.at_sample
        if sample_index is not None and 0 <= k < len(sample_index):
            k = int(sample_index[k])
        out = {"max_mm": float(self.max_mm), "block": int(self.at_block),
               "line": int(self.at_line), "sample": int(k),
               "fk_unconverged": int(self.fk_unconverged), "samples_measured": int(self.samples),
               "per_block_max_mm": [None if not np.isfinite(x) else float(x)
                                    for x in self.per_block_max]}
        if sample_period_s is not None and k >= 0:
            out["time_s"] = float(k * sample_period_s)
        return out


def _segment_distance(P: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    AB = B - A
    L2 = np.einsum("ni,ni->n", AB, AB)
    t = np.clip(np.einsum("ni,ni->n", P - A, AB) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    return np.linalg.norm(P - (A + t[:, None] * AB), axis=1)


def _batches(source, sample_block, commanded_G, commanded_n, stride):
    """(positions, G, n, block, line-or-None, first index) batches from either input form."""
    if isinstance(source, np.ndarray) or (isinstance(source, (list, tuple)) and source
                                          and not isinstance(source[0], SampleChunk)):
        pos = np.asarray(source, dtype=float).reshape(-1, 6)
        for i in range(0, len(pos), FK_BATCH):
            s = slice(i, i + FK_BATCH)
            yield (pos[s][::stride], np.asarray(commanded_G)[s][::stride],
                   np.asarray(commanded_n)[s][::stride], np.asarray(sample_block)[s][::stride],
                   i, stride)
        return
    for ch in source:
        if len(ch):
            yield (ch.position[::stride], ch.G[::stride], ch.n[::stride], ch.block[::stride],
                   ch.k0, stride)


def path_deviation(machine, source: Iterable[SampleChunk] | np.ndarray, blocks: list[Block],
                   stride: int = 1, *, sample_block: np.ndarray | None = None,
                   commanded_G: np.ndarray | None = None,
                   commanded_n: np.ndarray | None = None) -> DeviationReport:
    """Measure how far FK of emitted slide setpoints lies from the programmed path.

    Parameters
    ----------
    machine : Machine
    source : iterable of SampleChunk, or ndarray (N, 6)
        The emitted samples; with an array of slide positions also give ``sample_block`` (N,)
        and the commanded pose ``commanded_G``, ``commanded_n`` (N, 3) (FK warm start).
    blocks : sequence of Block
        The program's blocks, as given to the interpolator.
    stride : int
        Measure every ``stride``-th sample (1 = all).
    """
    from ..kinematics import forward

    blocks = list(blocks)
    B = len(blocks)
    A0 = np.array([b.start.G for b in blocks], dtype=float).reshape(B, 3)
    A1 = np.array([b.end.G for b in blocks], dtype=float).reshape(B, 3)
    motion = np.array([b.kind != "dwell" for b in blocks], dtype=bool)
    pos = np.arange(B)
    prev_m = np.r_[-1, np.maximum.accumulate(np.where(motion, pos, -1))[:-1]] if B else pos
    nxt_m = np.r_[np.minimum.accumulate(np.where(motion, pos, B)[::-1])[::-1][1:], B] if B \
        else pos
    prev_m = np.where(prev_m < 0, pos, prev_m)
    nxt_m = np.where(nxt_m >= B, pos, nxt_m)
    index = np.array([b.index for b in blocks], dtype=np.int64)
    order = np.argsort(index, kind="stable")
    lines = np.array([b.line for b in blocks], dtype=np.int64)
    per = np.full(B, np.nan)
    best, at, bad, count = -1.0, (-1, -1, -1), 0, 0
    for P, G, n, blk, k0, step in _batches(source, sample_block, commanded_G, commanded_n,
                                           max(1, int(stride))):
        if not B:
            break
        fk = forward(machine, P, G, n)
        ok = fk.converged
        bad += int(np.sum(~ok))
        count += len(P)
        j = np.clip(np.searchsorted(index[order], blk), 0, B - 1)
        bi = order[j]
        d = np.min([_segment_distance(fk.G, A0[c], A1[c]) for c in (bi, prev_m[bi], nxt_m[bi])],
                   axis=0)
        d = np.where(ok, d, 0.0)
        np.fmax.at(per, bi, d)
        i = int(np.argmax(d))
        if d[i] > best:
            best = float(d[i])
            at = (int(index[bi[i]]), int(lines[bi[i]]), int(k0 + i * step))
    return DeviationReport(max(best, 0.0), at[0], at[1], at[2], per, bad, count)
