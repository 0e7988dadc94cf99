"""Turn the checked samples into the :class:`~.report.Report` tree (grouping vectorized)."""
from __future__ import annotations

import numpy as np

from .. import kinematics as kin
from .metrics import PAIRS
from .report import UNITS, BlockReport, Margins, Report, Trace, Violation, Worst

FEED_REL_TOL = 1e-9        # a feed within this relative margin of the holdable one is fine
N_PAIRS = len(PAIRS)


def _groups(mask, margin, b, K):
    """Per (block, column) with any masked sample: worst sample, first and last u index."""
    s, col = np.nonzero(mask)
    if len(s) == 0:
        return []
    key = b[s] * K + col
    order = np.lexsort((margin[s, col], key))
    ks = key[order]
    first = np.r_[True, ks[1:] != ks[:-1]]
    starts = np.nonzero(first)[0]
    s_sorted = s[order]
    lo = np.minimum.reduceat(s_sorted, starts)
    hi = np.maximum.reduceat(s_sorted, starts)
    return list(zip(s_sorted[starts].tolist(), col[order][starts].tolist(), lo.tolist(),
                    hi.tolist()))


def _where(col, kind):
    if kind == "collision":
        if col < N_PAIRS:
            return None, (int(PAIRS[col, 0]), int(PAIRS[col, 1]))
        return col - N_PAIRS, None
    if kind in ("singular", "tilt"):
        return None, None
    return int(col), None


def _tup(a):
    return tuple(float(x) for x in a)


def _assemble(m, blocks, path, b, u, G, n, met, bound, feed, feed_max, lim_axis, lim_kind, opt):
    B = len(blocks)
    if B == 0:
        empty = Trace(b, u, G, n, np.zeros((0, 6)), *(np.zeros(0),) * 4)
        none = Worst(None, None, None, None, None, None)
        return Report(True, (), {k: none for k in ("stroke_mm", "pivot_deg", "clearance_mm",
                                                    "rcond")}, 0, 0.0, empty)
    ok = met.ik_ok
    reason = met.reason
    bad_stroke = (reason == kin.BELOW_HOME) | (reason == kin.BEYOND_STROKE)
    checks = [
        ("stroke", bad_stroke, met.stroke_mm),
        ("unreachable", reason == kin.NO_ROOT, met.stroke_mm),
        ("pivot", ok[:, None] & (met.pivot_deg < 0), met.pivot_deg),
        ("collision", ok[:, None] & (met.clearance_mm < 0), met.clearance_mm),
        ("singular", (ok & (met.rcond < 0))[:, None], met.rcond[:, None]),
        ("tilt", (met.tilt_deg <= 0)[:, None], met.tilt_deg[:, None]),
    ]
    per_block: dict[int, list[Violation]] = {}
    for kind, mask, margin in checks:
        for s, col, lo, hi in _groups(mask, margin, b, margin.shape[1]):
            axis, pair = _where(col, kind)
            detail, unit = None, UNITS.get(kind, "deg")
            if kind == "tilt":          # reported as unreachable: n at or beyond 90° from Z_B
                kind, detail = "unreachable", "tool_axis_beyond_90deg"
            elif kind == "stroke":
                detail = kin.REASONS[int(reason[s, col])]
                detail = "below_home" if detail == "below_home" else "beyond_stroke"
            per_block.setdefault(int(b[s]), []).append(Violation(
                kind=kind, axis=axis, pair=pair, at=float(u[s]), G=_tup(G[s]), n=_tup(n[s]),
                by=float(-margin[s, col]), unit=unit, detail=detail,
                span=(float(u[lo]), float(u[hi])), start_G=_tup(G[lo]), start_n=_tup(n[lo])))

    starts = np.r_[0, np.nonzero(np.diff(b))[0] + 1]
    counts = np.diff(np.r_[starts, len(b)])

    # speed warnings: the block's lowest holdable feed
    fmin = np.minimum.reduceat(feed_max, starts)
    order = np.lexsort((feed_max, b))
    worst_s = order[np.r_[True, b[order][1:] != b[order][:-1]]]
    slow = np.nonzero(np.isfinite(fmin) & (fmin < feed * (1 - FEED_REL_TOL)))[0]
    for blk in slow.tolist():
        s = int(worst_s[blk])
        per_block.setdefault(blk, []).append(Violation(
            kind="speed", axis=int(lim_axis[s]), pair=None, at=float(u[s]), G=_tup(G[s]),
            n=_tup(n[s]), by=float(feed[blk] - fmin[blk]), unit=UNITS["speed"],
            severity="warning", detail="acceleration" if lim_kind[s] else "velocity",
            feed_max_mm_s=float(fmin[blk])))

    inf = np.inf
    stroke = np.where(np.isnan(met.stroke_mm), inf, met.stroke_mm)     # NaN: tilted, not evaluated
    fam = {
        "stroke_mm": (np.min(stroke, axis=1), np.argmin(stroke, axis=1)),
        "pivot_deg": (np.where(ok, np.min(met.pivot_deg, axis=1), inf),
                      np.argmin(met.pivot_deg, axis=1)),
        "clearance_mm": (np.where(ok, np.min(met.clearance_mm, axis=1), inf),
                         np.argmin(met.clearance_mm, axis=1)),
        "rcond": (np.where(ok, met.rcond, inf), np.zeros(len(b), int)),
    }
    mins = {k: np.minimum.reduceat(v, starts) for k, (v, _) in fam.items()}

    # plain Python lists (NaN for "not evaluated") keep the per-block loop cheap
    cols = [np.where(np.isfinite(mins[k]), mins[k], np.nan).tolist()
            for k in ("stroke_mm", "pivot_deg", "clearance_mm", "rcond")]
    cols.append(np.where(np.isfinite(fmin), fmin, np.nan).tolist())
    lines, kinds = [int(x.line) for x in blocks], [x.kind for x in blocks]
    counts_l, bound_l = counts.tolist(), bound.tolist()
    reports = []
    for i in range(B):
        viol = tuple(per_block.get(i, ()))
        margins = Margins(*(c[i] if c[i] == c[i] else None for c in cols))
        reports.append(BlockReport(
            index=i, line=lines[i], kind=kinds[i],
            feasible=not any(v.severity == "error" for v in viol), violations=viol,
            margins=margins, samples=counts_l[i], sample_bound_mm=bound_l[i]))

    worst = {}
    for k, (v, col) in fam.items():
        s = int(np.argmin(v))
        if not np.isfinite(v[s]):
            worst[k] = Worst(None, None, None, None, None, None)
            continue
        axis, pair = (_where(int(col[s]), "collision") if k == "clearance_mm" else
                      (None, None) if k == "rcond" else (int(col[s]), None))
        worst[k] = Worst(float(v[s]), int(b[s]), int(blocks[int(b[s])].line), float(u[s]),
                         _tup(G[s]), _tup(n[s]), axis, pair)

    nan = np.nan
    trace = Trace(block=b, u=u, G=G, n=n, slides=met.slides,
                  stroke_mm=np.where(np.isfinite(fam["stroke_mm"][0]), fam["stroke_mm"][0], nan),
                  pivot_deg=np.where(ok, fam["pivot_deg"][0], nan),
                  clearance_mm=np.where(ok, fam["clearance_mm"][0], nan),
                  rcond=np.where(ok, met.rcond, nan))
    feasible = all(r.feasible for r in reports)
    return Report(feasible=feasible, blocks=tuple(reports), worst=worst, samples=int(len(b)),
                  sample_bound_mm=float(np.max(bound)), trace=trace)
