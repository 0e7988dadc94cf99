"""Plots of a feasibility report (PNG bytes, matplotlib Agg, imported lazily by the caller).

* :func:`workspace_figure`: the program path over the region it can use, XY and 3-D (thesis
  Figs 3.14–3.15): the workspace for the program's own tool axes and heights,
* :func:`slides_figure`: the six slide positions against their strokes along the program,
* :func:`margins_figure`: pivot-angle, clearance and conditioning margins along the program.

The x axis of the profiles is the path travelled (tool tip, plus tool-axis rotation at R_plat),
with the program's source lines on a top axis and block boundaries as faint vertical lines.
Each violation is drawn from where it starts to where it ends (shaded), its worst point marked.
"""
from __future__ import annotations

import io

import numpy as np

MAX_PLOT_POINTS = 20_000        # traces are strided down to this many points
WORKSPACE_STEP_MM = 40.0        # grid of the workspace background
AXIS_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5")
MAX_LINE_LABELS = 20            # source-line ticks on the top axis of the profiles
MAX_BOUNDARY_LINES = 400        # block boundaries drawn (all of them up to this many)
MAX_VIOLATION_MARKS = 200       # violations drawn with their start, extent and worst point
#: which margin row of :func:`margins_figure` shows each violation kind
KIND_ROW = {"stroke": 0, "unreachable": 0, "pivot": 1, "collision": 2, "singular": 3}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    _plt().close(fig)
    return buf.getvalue()


def _stride(n: int) -> slice:
    return slice(None, None, max(1, n // MAX_PLOT_POINTS))


def _progress(report, machine) -> np.ndarray:
    """(S,) path travelled up to each checked pose, mm: tool-tip distance plus tool-axis rotation
    counted at the platform radius R_plat (so pure reorientations still advance)."""
    tr = report.trace
    if len(tr.G) < 2:
        return np.zeros(len(tr.G))
    dG = np.linalg.norm(np.diff(tr.G, axis=0), axis=1)
    dth = np.arccos(np.clip(np.einsum("si,si->s", tr.n[1:], tr.n[:-1]), -1.0, 1.0))
    step = dG + float(machine.config.design["platform.R_plat"]) * dth
    return np.r_[0.0, np.cumsum(step)]


def _bad_mask(report) -> np.ndarray:
    """(S,) True at the checked poses that violate a limit (NaN margins count as violated)."""
    tr = report.trace
    with np.errstate(invalid="ignore"):
        ok = (tr.stroke_mm >= 0) & (tr.pivot_deg >= 0) & (tr.clearance_mm >= 0) & (tr.rcond >= 0)
    return ~ok


def _sample_at(report, block, u) -> np.ndarray:
    """Index of the checked pose at fraction ``u`` of ``block`` (arrays), in program order."""
    tr = report.trace
    key = tr.block + 0.5 * tr.u                      # increasing along the program
    k = np.searchsorted(key, np.asarray(block) + 0.5 * np.asarray(u))
    return np.clip(k, 0, max(len(key) - 1, 0))


def _violations(report, kinds=None):
    """The program's error violations, at most MAX_VIOLATION_MARKS: (block, violation) pairs."""
    out = [(b.index, v) for b in report.blocks for v in b.violations
           if v.severity == "error" and (kinds is None or v.kind in kinds)]
    return out[:MAX_VIOLATION_MARKS]


def violation_marks(report, kinds=None) -> dict:
    """Per error violation: sample indices where it starts, is worst and ends, and its kind."""
    vs = _violations(report, kinds)
    if not vs:
        e = np.zeros(0, int)
        return {"start": e, "worst": e, "end": e, "kind": [], "axis": []}
    b = np.array([i for i, _ in vs])
    return {"start": _sample_at(report, b, [v.span[0] for _, v in vs]),
            "worst": _sample_at(report, b, [v.at for _, v in vs]),
            "end": _sample_at(report, b, [v.span[1] for _, v in vs]),
            "kind": [v.kind for _, v in vs], "axis": [v.axis for _, v in vs]}


def line_marks(report, x: np.ndarray):
    """Where the source line changes along the program: (x of every change, x and line number
    of at most MAX_LINE_LABELS of them, evenly spread) — x the full-resolution path."""
    tr = report.trace
    if len(tr.block) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    lines = np.array([b.line for b in report.blocks])[tr.block]
    ch = np.r_[0, np.nonzero(np.diff(lines))[0] + 1]
    xc = x[ch]
    width = max(float(x[-1] - x[0]), 1e-9) / MAX_LINE_LABELS
    _, first = np.unique(np.floor((xc - x[0]) / width), return_index=True)
    return xc, xc[first], lines[ch][first]


def _mark_lines(axes, report, x, labelled) -> None:
    """Block/line boundaries on every axis, line numbers on a top axis of the ``labelled``."""
    xc, xl, labels = line_marks(report, x)
    shown = xc if len(xc) <= MAX_BOUNDARY_LINES else xl
    for ax in axes:
        for xv in shown:
            ax.axvline(xv, color="0.85", lw=0.5, zorder=0)
    for ax in labelled:
        top = ax.secondary_xaxis("top")
        top.set_xticks(xl, [str(v) for v in labels], fontsize=7)
        top.set_xlabel("source line (where its blocks start)", fontsize=8)


def _mark_violations(ax, x, y, marks, pick) -> None:
    """Shade where the picked violations hold (their union, from each start to its end);
    ▶ at each start, ✕ at each worst point."""
    if not pick:
        return
    held = np.zeros(len(x), dtype=bool)
    for j in pick:
        held[marks["start"][j]:marks["end"][j] + 1] = True
    ax.fill_between(x, 0, 1, where=held, transform=ax.get_xaxis_transform(), color="red",
                    alpha=0.12, lw=0)
    st, wo = marks["start"][pick], marks["worst"][pick]
    ax.plot(x[st], y[st], ">", color="red", ms=6, ls="", label="violation starts")
    ax.plot(x[wo], y[wo], "x", color="darkred", ms=8, mew=2, ls="", label="worst point")


def workspace_view(report, machine, step_mm: float = WORKSPACE_STEP_MM):
    """The figure of :func:`workspace_figure` and what it shows: ``(fig, info)`` with info
    ``{"axes": K used, "axes_total": distinct program axes, "combos": (axis, height)
    combinations, "tilt_max_deg", "z_mm": [lo, hi], "columns_all": XY cells reachable at all
    combinations, "points_3d": grid points reachable with all K axes}``. The XY map is
    coloured by the share of combinations reachable, with its colour bar.
    """
    from ..workspace import BOX_MM, program_region, reachable_all, style_3d

    plt = _plt()
    tr = report.trace
    reg = program_region(machine, tr.G, tr.n, step_mm=step_mm)
    tilt = np.degrees(np.arccos(np.clip(reg.axes[:, 2], -1.0, 1.0)))
    z0, z1 = reg.z_span_mm
    info = {"axes": len(reg.axes), "axes_total": reg.axes_total, "combos": len(reg.combos),
            "tilt_max_deg": float(tilt.max()), "z_mm": [z0, z1],
            "columns_all": int(reg.all_ok.sum())}
    s = _stride(len(tr.G))
    G, bad = tr.G[s], _bad_mask(report)[s]
    marks = violation_marks(report)
    fig = plt.figure(figsize=(14, 6))
    ax = fig.add_subplot(1, 2, 1)
    share = np.where(reg.share > 0, reg.share, np.nan)          # unreachable: not drawn
    sc = ax.pcolormesh(reg.x_mm, reg.y_mm, share, shading="nearest", cmap="RdYlGn",
                       vmin=0.0, vmax=1.0, alpha=0.8)
    fig.colorbar(sc, ax=ax, shrink=0.85,
                 label=f"share of the program's {len(reg.combos)} (tool axis, Z) reachable")
    ax.plot(G[:, 0], G[:, 1], "-", color="k", lw=1.4, label="program path")
    if bad.any():
        ax.plot(G[bad, 0], G[bad, 1], ".", color="red", ms=3, label="violating poses")
    if len(marks["start"]):
        ax.plot(tr.G[marks["start"], 0], tr.G[marks["start"], 1], ">", color="red", ms=6,
                label="violation starts")
        ax.plot(tr.G[marks["worst"], 0], tr.G[marks["worst"], 1], "x", color="darkred", ms=8,
                mew=2, label="violation worst")
    ax.set_xlabel("X_B (mm)")
    ax.set_ylabel("Y_B (mm)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=7)
    more = f" ({reg.axes_total} distinct)" if reg.axes_total > len(reg.axes) else ""
    ax.set_title(f"XY region for the program's tool axes and heights\n{len(reg.axes)} axes{more}, "
                 f"tilt ≤ {tilt.max():.1f}°, Z {z0:.0f}–{z1:.0f} mm", fontsize=10)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    axes_grid = [np.arange(lo, hi + step_mm / 2, step_mm) for lo, hi in BOX_MM]
    P = np.stack([a.ravel() for a in np.meshgrid(*axes_grid, indexing="ij")], axis=1)
    p = P[reachable_all(machine, P, reg.axes)]
    info["points_3d"] = int(len(p))
    if len(p):
        sub = p[:: max(1, len(p) // 5000)]
        ax3.scatter(sub[:, 0], sub[:, 1], sub[:, 2], c=sub[:, 2], s=3, cmap="viridis",
                    alpha=0.35)
    else:
        ax3.text2D(0.5, 0.5, f"no position is reachable with all {len(reg.axes)} tool axes",
                   transform=ax3.transAxes, ha="center", color="red")
    ax3.plot(G[:, 0], G[:, 1], G[:, 2], "-", color="k", lw=1.8)
    if bad.any():
        ax3.scatter(G[bad, 0], G[bad, 1], G[bad, 2], color="red", s=4)
    style_3d(ax3, f"Workspace with all {len(reg.axes)} program tool axes, 3-D")
    fig.tight_layout(rect=(0.0, 0.04, 0.98, 0.97))
    return fig, info


def workspace_figure(report, machine, step_mm: float = WORKSPACE_STEP_MM) -> bytes:
    """PNG of the program path over the workspace for its own tool axes and heights (XY: the
    region reachable at every program Z with every program tool axis; 3-D: the workspace of all
    its tool axes, Z_B drawn toward the floor like ``tiarapost workspace --plot``)."""
    return _png(workspace_view(report, machine, step_mm)[0])


def slides_figure(report, machine) -> bytes:
    """The six slide positions λ_i (mm from home) along the program, with 0 and stroke_i."""
    plt = _plt()
    tr = report.trace
    s = _stride(len(tr.u))
    xf = _progress(report, machine)
    x = xf[s]
    marks = violation_marks(report, ("stroke", "unreachable"))
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(x, tr.slides[s, i], color=AXIS_COLORS[i], lw=1)
        ax.axhline(0.0, color="k", lw=0.8, ls="--")
        ax.axhline(float(machine.stroke[i]), color="k", lw=0.8, ls="--")
        out = (tr.slides[s, i] < 0) | (tr.slides[s, i] > machine.stroke[i])
        if out.any():
            ax.plot(x[out], tr.slides[s, i][out], ".", color="red", ms=3)
        _mark_violations(ax, xf, tr.slides[:, i], marks,
                         [j for j, a in enumerate(marks["axis"]) if a == i])
        ax.set_title(f"axis {i}: stroke 0 … {machine.stroke[i]:.1f} mm", fontsize=9)
        ax.set_ylabel("λ (mm)")
    for ax in axes[-1]:
        ax.set_xlabel("path along the program (mm)")
    _mark_lines(list(axes.flat), report, xf, labelled=list(axes[0]))
    fig.tight_layout()
    return _png(fig)


def margins_figure(report, machine) -> bytes:
    """Pivot-angle, strut clearance, stroke and conditioning margins along the program, with
    block boundaries, source lines, and each violation from its start (▶) to its end, worst ✕."""
    plt = _plt()
    tr = report.trace
    s = _stride(len(tr.u))
    xf = _progress(report, machine)
    x = xf[s]
    rows = [("stroke margin (mm)", tr.stroke_mm), ("pivot-angle margin (deg)", tr.pivot_deg),
            ("strut clearance margin (mm)", tr.clearance_mm),
            ("rcond − threshold", tr.rcond)]
    marks = violation_marks(report)
    fig, axes = plt.subplots(len(rows), 1, figsize=(13, 9), sharex=True)
    for r, (ax, (label, yf)) in enumerate(zip(axes, rows)):
        y = yf[s]
        ax.plot(x, y, lw=1, color="C0")
        ax.axhline(0.0, color="red", lw=0.8, ls="--")
        neg = np.isfinite(y) & (y < 0)
        if neg.any():
            ax.plot(x[neg], y[neg], ".", color="red", ms=3)
        pick = [j for j, k in enumerate(marks["kind"]) if KIND_ROW.get(k) == r]
        _mark_violations(ax, xf, np.where(np.isfinite(yf), yf, 0.0), marks, pick)
        if pick:
            ax.legend(loc="lower right", fontsize=7)
        ax.set_ylabel(label, fontsize=9)
    _mark_lines(list(axes), report, xf, labelled=[axes[0]])
    axes[-1].set_xlabel("path along the program (mm)")
    fig.tight_layout()
    return _png(fig)
