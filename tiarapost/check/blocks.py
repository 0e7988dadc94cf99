"""Per-block results held as numpy columns; :class:`BlockReport` objects are made on demand.

A 1M-block program's report must not be a million Python objects (≈ 4.7 KB a block before):
:class:`BlockReports` keeps one value per block in numpy arrays (line, kind, feasible, the five
margins, sample count, sample bound) and every violation as one row of a structured array
(:data:`VIOLATION`, 132 B), sorted by block. It is a read-only sequence: ``len``, indexing,
slicing and iteration give :class:`~.report.BlockReport` objects built from those rows.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .report import KINDS, UNITS, BlockReport, Margins, Violation

#: ``detail`` strings of a violation, by code (0: none)
DETAILS = (None, "below_home", "beyond_stroke", "tool_axis_beyond_90deg", "acceleration",
           "velocity")
SEVERITIES = ("error", "warning")
MARGIN_COLUMNS = ("stroke_mm", "pivot_deg", "clearance_mm", "rcond", "feed_max_mm_s")

#: one violation; NaN / −1 stand for None (feed_max, start pose, axis, pair)
VIOLATION = np.dtype([
    ("block", "<i8"), ("kind", "u1"), ("severity", "u1"), ("detail", "u1"), ("axis", "i1"),
    ("pair", "i1", (2,)), ("at", "<f8"), ("G", "<f8", (3,)), ("n", "<f8", (3,)), ("by", "<f8"),
    ("span", "<f8", (2,)), ("feed_max", "<f8"), ("start_G", "<f8", (3,)),
    ("start_n", "<f8", (3,))])


def _tup(a):
    return tuple(float(x) for x in a)


def violation(row) -> Violation:
    """The :class:`Violation` of one :data:`VIOLATION` row."""
    kind = KINDS[int(row["kind"])]
    axis, pair = int(row["axis"]), row["pair"]
    fm = float(row["feed_max"])
    has_start = bool(np.isfinite(row["start_G"][0]))
    detail = DETAILS[int(row["detail"])]
    return Violation(
        kind=kind, axis=None if axis < 0 else axis,
        pair=None if pair[0] < 0 else (int(pair[0]), int(pair[1])), at=float(row["at"]),
        G=_tup(row["G"]), n=_tup(row["n"]), by=float(row["by"]),
        unit="deg" if detail == "tool_axis_beyond_90deg" else UNITS[kind],
        severity=SEVERITIES[int(row["severity"])], detail=detail,
        span=_tup(row["span"]), feed_max_mm_s=None if fm != fm else fm,
        start_G=_tup(row["start_G"]) if has_start else None,
        start_n=_tup(row["start_n"]) if has_start else None)


class BlockReports(Sequence):
    """The per-block results of a check, one :class:`BlockReport` per block on access.

    Columns (numpy, one entry per block): ``line``, ``kind`` (codes into ``kind_names``),
    ``feasible``, ``margins`` (5, B) in :data:`MARGIN_COLUMNS` order (NaN: not evaluated),
    ``samples``, ``sample_bound_mm``; ``violations`` (:data:`VIOLATION` rows sorted by block).
    ``index`` (optional) maps positions to block indices (a subset view).
    """

    def __init__(self, line, kind, kind_names, feasible, margins, samples, sample_bound_mm,
                 violations, index=None):
        self.line, self.kind, self.kind_names = line, kind, tuple(kind_names)
        self.feasible, self.margins = feasible, margins
        self.samples, self.sample_bound_mm = samples, sample_bound_mm
        self.violations = violations
        self._vb = violations["block"]
        self.index = index

    def __len__(self) -> int:
        return len(self.line) if self.index is None else len(self.index)

    def _block(self, i: int) -> BlockReport:
        lo, hi = np.searchsorted(self._vb, [i, i + 1])
        viol = tuple(violation(r) for r in self.violations[lo:hi])
        mg = self.margins[:, i]
        return BlockReport(
            index=i, line=int(self.line[i]), kind=self.kind_names[int(self.kind[i])],
            feasible=bool(self.feasible[i]), violations=viol,
            margins=Margins(*(None if x != x else float(x) for x in mg)),
            samples=int(self.samples[i]), sample_bound_mm=float(self.sample_bound_mm[i]))

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        n = len(self)
        i = int(i)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("block index out of range")
        return self._block(i if self.index is None else int(self.index[i]))

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def __eq__(self, other):
        if isinstance(other, (tuple, list, BlockReports)):
            return len(self) == len(other) and all(a == b for a, b in zip(self, other))
        return NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        return f"<BlockReports: {len(self)} blocks, {len(self.violations)} violations>"

    def subset(self, mask) -> "BlockReports":
        """The blocks where ``mask`` (B,) is true, as a view of the same columns."""
        base = np.arange(len(self.line)) if self.index is None else self.index
        idx = base[np.asarray(mask)[base]]
        return BlockReports(self.line, self.kind, self.kind_names, self.feasible, self.margins,
                            self.samples, self.sample_bound_mm, self.violations, idx)

    def flagged(self) -> np.ndarray:
        """Indices of the blocks with at least one violation or warning, in program order."""
        return np.unique(self._vb)

    def n_warnings(self) -> int:
        return int(np.count_nonzero(self.violations["severity"] == 1))
