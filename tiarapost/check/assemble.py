"""Collect the checked samples of each batch of blocks into the :class:`~.report.Report`.

:class:`Collector` is fed one batch at a time (``add``) and keeps only what the report needs,
in numpy arrays: one row of columns per block, the violations as :data:`~.blocks.VIOLATION`
rows, the worst pose of each margin family so far, and a decimated trace (at most
``2 · trace_max`` poses at any time), so the memory of a check does not grow with the poses.
"""
from __future__ import annotations

import numpy as np

from .. import kinematics as kin
from ..blocktable import BlockTable, columns
from .blocks import DETAILS, VIOLATION, BlockReports
from .metrics import PAIRS
from .report import KINDS, Report, Trace, Worst

FEED_REL_TOL = 1e-9        # a feed within this relative margin of the holdable one is fine
N_PAIRS = len(PAIRS)
FAMILIES = ("stroke_mm", "pivot_deg", "clearance_mm", "rcond")
_NONE = Worst(None, None, None, None, None, None)


def _groups(mask, margin, b, K):
    """Per (block, column) with any masked sample: worst sample, first and last sample index."""
    s, col = np.nonzero(mask)
    if len(s) == 0:
        return (np.zeros(0, int),) * 4
    key = b[s] * K + col
    order = np.lexsort((margin[s, col], key))
    ks = key[order]
    starts = np.nonzero(np.r_[True, ks[1:] != ks[:-1]])[0]
    s_sorted = s[order]
    lo = np.minimum.reduceat(s_sorted, starts)
    hi = np.maximum.reduceat(s_sorted, starts)
    return s_sorted[starts], col[order][starts], lo, hi


def _axis_pair(col, kind):
    """(axis, pair) columns (−1: none) of violation columns ``col`` of ``kind``."""
    col = np.asarray(col)
    axis = np.full(len(col), -1, np.int8)
    pair = np.full((len(col), 2), -1, np.int8)
    if kind == "collision":
        strut = col < N_PAIRS
        pair[strut] = PAIRS[col[strut]]
        axis[~strut] = col[~strut] - N_PAIRS
    elif kind not in ("singular", "tilt"):
        axis[:] = col
    return axis, pair


class _TraceKeeper:
    """Every ``stride``-th checked pose in program order; the stride doubles whenever more than
    ``2 · cap`` poses are kept, so at most that many are ever held."""

    def __init__(self, cap: int):
        self.cap, self.stride, self.seen, self.parts, self.kept = int(cap), 1, 0, [], 0

    def add(self, cols: dict) -> None:
        n = len(cols["block"])
        g = self.seen + np.arange(n)
        self.seen += n
        keep = g % self.stride == 0
        part = {k: v[keep] for k, v in cols.items()}
        part["_g"] = g[keep]
        self.parts.append(part)
        self.kept += int(keep.sum())
        while self.kept > 2 * self.cap:
            self.stride *= 2
            for p in self.parts:
                k = p["_g"] % self.stride == 0
                for key in p:
                    p[key] = p[key][k]
            self.kept = sum(len(p["_g"]) for p in self.parts)

    def trace(self) -> Trace:
        names = [f for f in Trace.__dataclass_fields__]
        if not self.parts:
            z = np.zeros(0)
            return Trace(np.zeros(0, int), z, np.zeros((0, 3)), np.zeros((0, 3)),
                         np.zeros((0, 6)), z, z, z, z)
        return Trace(*(np.concatenate([p[k] for p in self.parts]) for k in names))


class Collector:
    """Accumulates the batches of :func:`~.core.check_program` into a :class:`Report`."""

    def __init__(self, blocks, trace_max: int):
        B = len(blocks)
        self.blocks = blocks
        self.line = columns(blocks, "line")[0].astype(np.int64)
        if isinstance(blocks, BlockTable):          # its codes: no string per block
            codes, names = blocks.codes("kind")
        else:
            names, codes = np.unique(columns(blocks, "kind")[0].astype(str), return_inverse=True)
        self.kind = np.asarray(codes).astype(np.uint8)
        self.kind_names = tuple(str(k) for k in names)
        self.margins = np.full((5, B), np.nan)
        self.samples_per = np.zeros(B, np.int64)
        self.bound = np.zeros(B)
        self.viol: list[np.ndarray] = []
        self.worst = {k: (np.inf, _NONE) for k in FAMILIES}
        self.keeper = _TraceKeeper(trace_max)
        self.samples = 0

    def add(self, off, b, u, G, n, met, bound, feed, feed_max, lim_axis, lim_kind) -> None:
        """One batch: blocks ``off`` … ``off + len(bound) − 1``; ``b`` local block indices."""
        nb = len(bound)
        ok, reason = met.ik_ok, met.reason
        bad_stroke = (reason == kin.BELOW_HOME) | (reason == kin.BEYOND_STROKE)
        checks = [
            ("stroke", bad_stroke, met.stroke_mm),
            ("unreachable", reason == kin.NO_ROOT, met.stroke_mm),
            ("pivot", ok[:, None] & (met.pivot_deg < 0), met.pivot_deg),
            ("collision", ok[:, None] & (met.clearance_mm < 0), met.clearance_mm),
            ("singular", (ok & (met.rcond < 0))[:, None], met.rcond[:, None]),
            ("tilt", (met.tilt_deg <= 0)[:, None], met.tilt_deg[:, None]),
        ]
        rows = []
        for kind, mask, margin in checks:
            s, col, lo, hi = _groups(mask, margin, b, margin.shape[1])
            if len(s) == 0:
                continue
            r = np.zeros(len(s), VIOLATION)
            r["block"] = b[s] + off
            r["axis"], r["pair"] = _axis_pair(col, kind)
            if kind == "tilt":          # reported as unreachable: n at or beyond 90° from Z_B
                r["kind"] = KINDS.index("unreachable")
                r["detail"] = DETAILS.index("tool_axis_beyond_90deg")
            else:
                r["kind"] = KINDS.index(kind)
            if kind == "stroke":
                below = reason[s, col] == kin.BELOW_HOME
                r["detail"] = np.where(below, DETAILS.index("below_home"),
                                       DETAILS.index("beyond_stroke"))
            r["at"], r["G"], r["n"] = u[s], G[s], n[s]
            r["by"] = -margin[s, col]
            r["span"] = np.c_[u[lo], u[hi]]
            r["feed_max"] = np.nan
            r["start_G"], r["start_n"] = G[lo], n[lo]
            rows.append(r)

        starts = np.r_[0, np.nonzero(np.diff(b))[0] + 1]
        # speed warnings: the block's lowest holdable feed
        fmin = np.minimum.reduceat(feed_max, starts)
        order = np.lexsort((feed_max, b))
        worst_s = order[np.r_[True, b[order][1:] != b[order][:-1]]]
        slow = np.nonzero(np.isfinite(fmin) & (fmin < feed * (1 - FEED_REL_TOL)))[0]
        if len(slow):
            s = worst_s[slow]
            r = np.zeros(len(s), VIOLATION)
            r["block"] = slow + off
            r["kind"], r["severity"] = KINDS.index("speed"), 1
            r["detail"] = np.where(lim_kind[s], DETAILS.index("acceleration"),
                                   DETAILS.index("velocity"))
            r["axis"], r["pair"] = lim_axis[s], -1
            r["at"], r["G"], r["n"] = u[s], G[s], n[s]
            r["by"] = feed[slow] - fmin[slow]
            r["feed_max"] = fmin[slow]
            r["start_G"] = r["start_n"] = np.nan
            rows.append(r)
        if rows:
            v = np.concatenate(rows)
            self.viol.append(v[np.argsort(v["block"], kind="stable")])

        inf = np.inf
        stroke = np.where(np.isnan(met.stroke_mm), inf, met.stroke_mm)  # NaN: tilted
        fam = {
            "stroke_mm": (np.min(stroke, axis=1), np.argmin(stroke, axis=1)),
            "pivot_deg": (np.where(ok, np.min(met.pivot_deg, axis=1), inf),
                          np.argmin(met.pivot_deg, axis=1)),
            "clearance_mm": (np.where(ok, np.min(met.clearance_mm, axis=1), inf),
                             np.argmin(met.clearance_mm, axis=1)),
            "rcond": (np.where(ok, met.rcond, inf), np.zeros(len(b), int)),
        }
        sl = slice(off, off + nb)
        for j, k in enumerate(FAMILIES):
            m = np.minimum.reduceat(fam[k][0], starts)
            self.margins[j, sl] = np.where(np.isfinite(m), m, np.nan)
        self.margins[4, sl] = np.where(np.isfinite(fmin), fmin, np.nan)
        self.samples_per[sl] = np.diff(np.r_[starts, len(b)])
        self.bound[sl] = bound
        self.samples += len(b)

        for k, (v, col) in fam.items():
            s = int(np.argmin(v))
            if not v[s] < self.worst[k][0]:
                continue
            axis, pair = None, None
            if k == "clearance_mm":
                a, p = _axis_pair(col[s:s + 1], "collision")
                axis = None if a[0] < 0 else int(a[0])
                pair = None if p[0, 0] < 0 else (int(p[0, 0]), int(p[0, 1]))
            elif k != "rcond":
                axis = int(col[s])
            blk = int(b[s]) + off
            self.worst[k] = (float(v[s]), Worst(
                float(v[s]), blk, int(self.line[blk]), float(u[s]),
                tuple(float(x) for x in G[s]), tuple(float(x) for x in n[s]), axis, pair))

        nan = np.nan
        self.keeper.add({
            "block": b + off, "u": u, "G": G, "n": n, "slides": met.slides,
            "stroke_mm": np.where(np.isfinite(fam["stroke_mm"][0]), fam["stroke_mm"][0], nan),
            "pivot_deg": np.where(ok, fam["pivot_deg"][0], nan),
            "clearance_mm": np.where(ok, fam["clearance_mm"][0], nan),
            "rcond": np.where(ok, met.rcond, nan)})

    def report(self) -> Report:
        viol = np.concatenate(self.viol) if self.viol else np.zeros(0, VIOLATION)
        err = viol["block"][viol["severity"] == 0]
        feasible = np.ones(len(self.line), bool)
        feasible[err] = False
        blocks = BlockReports(self.line, self.kind, self.kind_names, feasible, self.margins,
                              self.samples_per, self.bound, viol)
        return Report(feasible=bool(feasible.all()), blocks=blocks,
                      worst={k: w for k, (_, w) in self.worst.items()}, samples=self.samples,
                      sample_bound_mm=float(np.max(self.bound)) if len(self.bound) else 0.0,
                      trace=self.keeper.trace(), trace_stride=self.keeper.stride)
