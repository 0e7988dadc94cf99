"""The feasibility report: a frozen dataclass tree (return code + data record), JSON, table.

JSON schema (issue 5, plus extra fields)::

    {"feasible": bool, "return_code": 0|1,
     "blocks": [{"index": i, "line": n, "kind": "linear", "feasible": bool,
                 "violations": [{"kind": "stroke"|"unreachable"|"pivot"|"singular"|"collision"
                                 |"speed", "axis": i|null, "pair": [i, j]|null, "at": fraction,
                                 "G": [x, y, z], "n": [nx, ny, nz], "by": value, "unit": "mm"|…,
                                 "severity": "error"|"warning", "detail": str|null,
                                 "span": [first, last], "feed_max_mm_s": F|null,
                                 "start": {"at": first, "G": [x, y, z], "n": [nx, ny, nz]},
                                 "worst": {"at": fraction, "G": […], "n": […]}}],
                 "margins": {"stroke_mm": …, "pivot_deg": …, "clearance_mm": …, "rcond": …,
                             "feed_max_mm_s": …},
                 "samples": k, "sample_bound_mm": b}],
     "worst": {"stroke_mm": {"value", "block", "line", "at", "G", "n", "axis"|"pair"}, …},
     "blocks_total": B, "infeasible_blocks": count,
     "samples": total, "sample_bound_mm": max bound, "warnings": count}

``Report.to_dict(all_blocks=False)`` (``check --json`` without ``--blocks``) has
``"flagged_blocks"`` (the blocks with a violation or warning, at most MAX_FLAGGED_BLOCKS) and
``"flagged_total"`` in place of ``"blocks"``.
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

KINDS = ("stroke", "unreachable", "pivot", "singular", "collision", "speed")
UNITS = {"stroke": "mm", "unreachable": "mm", "pivot": "deg", "singular": "rcond",
         "collision": "mm", "speed": "mm/s"}
MARGIN_UNITS = {"stroke_mm": "mm", "pivot_deg": "deg", "clearance_mm": "mm", "rcond": "rcond"}


def _f(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _vec(v):
    return None if v is None else [float(x) for x in v]


@dataclass(frozen=True)
class Violation:
    """One limit broken (or, for ``speed``, a warning) within one block, at its worst point.

    ``axis`` is the slide (0–5) for stroke/unreachable/pivot/speed, the strut for a
    strut–envelope collision; ``pair`` the two struts of a strut–strut collision. ``at`` is the
    fraction along the block of the worst point, ``G``/``n`` the pose there, ``by`` how far beyond
    the limit (``unit``), ``span`` the first and last sampled fraction where it is violated,
    ``start_G``/``start_n`` the pose at ``span[0]``, where it starts (None: not recorded).
    """

    kind: str
    axis: int | None
    pair: tuple[int, int] | None
    at: float
    G: tuple[float, float, float]
    n: tuple[float, float, float]
    by: float
    unit: str
    severity: str = "error"
    detail: str | None = None
    span: tuple[float, float] = (0.0, 0.0)
    feed_max_mm_s: float | None = None
    start_G: tuple[float, float, float] | None = None
    start_n: tuple[float, float, float] | None = None

    def to_dict(self) -> dict:
        start = None if self.start_G is None else {
            "at": _f(self.span[0]), "G": _vec(self.start_G), "n": _vec(self.start_n)}
        return {"kind": self.kind, "axis": self.axis,
                "pair": list(self.pair) if self.pair else None, "at": _f(self.at),
                "G": _vec(self.G), "n": _vec(self.n), "by": _f(self.by), "unit": self.unit,
                "severity": self.severity, "detail": self.detail, "span": _vec(self.span),
                "feed_max_mm_s": _f(self.feed_max_mm_s), "start": start,
                "worst": {"at": _f(self.at), "G": _vec(self.G), "n": _vec(self.n)}}


@dataclass(frozen=True)
class Margins:
    """Minimum margins over one block (or the program); None where not evaluated.

    Pivot, clearance and rcond are taken over the samples where the IK is feasible.
    """

    stroke_mm: float | None
    pivot_deg: float | None
    clearance_mm: float | None
    rcond: float | None
    feed_max_mm_s: float | None = None

    def to_dict(self) -> dict:
        return {k: _f(getattr(self, k)) for k in
                ("stroke_mm", "pivot_deg", "clearance_mm", "rcond", "feed_max_mm_s")}


@dataclass(frozen=True)
class BlockReport:
    """Result for one block. ``sample_bound_mm``: how far λ may dip between samples (§ docs)."""

    index: int
    line: int
    kind: str
    feasible: bool
    violations: tuple[Violation, ...]
    margins: Margins
    samples: int
    sample_bound_mm: float

    @property
    def warnings(self) -> tuple[Violation, ...]:
        return tuple(v for v in self.violations if v.severity == "warning")

    def to_dict(self) -> dict:
        return {"index": self.index, "line": self.line, "kind": self.kind,
                "feasible": self.feasible, "violations": [v.to_dict() for v in self.violations],
                "margins": self.margins.to_dict(), "samples": self.samples,
                "sample_bound_mm": _f(self.sample_bound_mm)}


@dataclass(frozen=True)
class Worst:
    """Where the program's smallest margin of one family occurs."""

    value: float | None
    block: int | None
    line: int | None
    at: float | None
    G: tuple | None
    n: tuple | None
    axis: int | None = None
    pair: tuple[int, int] | None = None

    def to_dict(self) -> dict:
        return {"value": _f(self.value), "block": self.block, "line": self.line,
                "at": _f(self.at), "G": _vec(self.G), "n": _vec(self.n), "axis": self.axis,
                "pair": list(self.pair) if self.pair else None}


@dataclass(frozen=True)
class Trace:
    """Every checked pose, in program order (for plots).

    block (S,) int, u (S,) fraction along the block, G/n (S, 3), slides (S, 6) mm,
    stroke_mm/pivot_deg/clearance_mm/rcond (S,) per-pose margins (NaN where not evaluated).
    """

    block: np.ndarray
    u: np.ndarray
    G: np.ndarray
    n: np.ndarray
    slides: np.ndarray
    stroke_mm: np.ndarray
    pivot_deg: np.ndarray
    clearance_mm: np.ndarray
    rcond: np.ndarray


#: blocks with violations listed in a summary (``Report.to_dict(all_blocks=False)``)
MAX_FLAGGED_BLOCKS = 1000


@dataclass(frozen=True)
class Report:
    """Feasibility of a whole program. ``return_code``: 0 feasible, 1 not (the CLI's exit code).

    ``blocks`` is a :class:`~.blocks.BlockReports` (a sequence of :class:`BlockReport` made on
    access from numpy columns); ``trace`` the checked poses, decimated to at most
    ``core.TRACE_MAX_POSES`` on long programs (``trace_stride``: every k-th pose kept).
    """

    feasible: bool
    blocks: "Sequence[BlockReport]"
    worst: dict[str, Worst]
    samples: int
    sample_bound_mm: float
    trace: Trace = field(repr=False)
    trace_stride: int = 1

    @property
    def return_code(self) -> int:
        return 0 if self.feasible else 1

    @property
    def infeasible_blocks(self) -> "Sequence[BlockReport]":
        return self.blocks.subset(~self.blocks.feasible)

    @property
    def n_infeasible(self) -> int:
        return int(np.count_nonzero(~self.blocks.feasible))

    @property
    def n_warnings(self) -> int:
        return self.blocks.n_warnings()

    def to_dict(self, all_blocks: bool = True, max_flagged: int = MAX_FLAGGED_BLOCKS) -> dict:
        """The JSON document. ``all_blocks=False``: a summary whose ``flagged_blocks`` lists the
        first ``max_flagged`` blocks with a violation or warning (``flagged_total``: all of
        them), without the per-block list."""
        doc = {"feasible": self.feasible, "return_code": self.return_code}
        if all_blocks:
            doc["blocks"] = [b.to_dict() for b in self.blocks]
        else:
            flagged = self.blocks.flagged()
            doc["flagged_blocks"] = [self.blocks[int(i)].to_dict()
                                     for i in flagged[:max_flagged]]
            doc["flagged_total"] = int(len(flagged))
        doc.update({"blocks_total": len(self.blocks), "infeasible_blocks": self.n_infeasible,
                    "worst": {k: w.to_dict() for k, w in self.worst.items()},
                    "samples": self.samples, "sample_bound_mm": _f(self.sample_bound_mm),
                    "warnings": self.n_warnings})
        return doc

    def to_json(self, indent: int | None = 1, all_blocks: bool = True) -> str:
        return json.dumps(self.to_dict(all_blocks), indent=indent, allow_nan=False)

    def table(self, max_rows: int = 50) -> str:
        """Human-readable summary: one row per violation (in block order), worst margins."""
        from .blocks import violation

        rows = [f"{'block':>6} {'line':>6} {'kind':<12} {'where':<10} {'from':>6} {'worst':>6} "
                f"{'by':>12}  worst pose  detail"]
        vt = self.blocks.violations
        for r in vt[:max_rows]:
            v, bi = violation(r), int(r["block"])
            where = (f"axis {v.axis}" if v.pair is None and v.axis is not None else
                     f"struts {v.pair[0]}-{v.pair[1]}" if v.pair else "-")
            kind = v.kind if v.severity == "error" else f"{v.kind}(warn)"
            G = " ".join(f"{x:.1f}" for x in v.G)
            start = "-" if v.start_G is None else f"{v.span[0]:.3f}"
            rows.append(f"{bi:>6} {int(self.blocks.line[bi]):>6} {kind:<12} {where:<10} "
                        f"{start:>6} {v.at:6.3f} {v.by:9.3f} {v.unit:<5} G=({G})"
                        + (f"  {v.detail}" if v.detail else ""))
        if len(vt) > max_rows:
            rows.append(f"... {len(vt) - max_rows} more")
        rows.append("worst margins:")
        for k, w in self.worst.items():
            if w.value is None:
                rows.append(f"  {k:<13} -")
                continue
            who = f" axis {w.axis}" if w.axis is not None else \
                (f" struts {w.pair[0]}-{w.pair[1]}" if w.pair else "")
            rows.append(f"  {k:<13} {w.value:10.4f} {MARGIN_UNITS[k]:<5} block {w.block} "
                        f"(line {w.line}) at {w.at:.3f}{who}")
        bad = self.n_infeasible
        rows.append(f"{len(self.blocks)} blocks, {self.samples} poses checked "
                    f"(λ between samples within {self.sample_bound_mm:.4g} mm): "
                    + ("FEASIBLE" if self.feasible else f"NOT FEASIBLE ({bad} blocks)")
                    + (f", {self.n_warnings} speed warning(s)" if self.n_warnings else ""))
        return "\n".join(rows)
