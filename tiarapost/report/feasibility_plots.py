"""Plots of a feasibility report (PNG bytes, matplotlib Agg, imported lazily by the caller).

* :func:`workspace_figure`: the program path in the workspace, XY and 3-D (thesis Figs 3.14–3.15),
* :func:`slides_figure`: the six slide positions against their strokes along the program,
* :func:`margins_figure`: pivot-angle, clearance and conditioning margins along the program.

The x axis of the profiles is the path travelled (tool tip, plus tool-axis rotation at R_plat).
"""
from __future__ import annotations

import io

import numpy as np

MAX_PLOT_POINTS = 20_000        # traces are strided down to this many points
WORKSPACE_STEP_MM = 40.0        # grid of the workspace background
AXIS_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5")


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


def workspace_figure(report, machine, n=None, step_mm: float = WORKSPACE_STEP_MM) -> bytes:
    """XY and 3-D views of the program path over the workspace for tool axis ``n``.

    ``n`` defaults to the program's first tool axis (the workspace depends on it, §3.8).
    """
    from ..workspace import compute

    plt = _plt()
    tr = report.trace
    if n is None:
        n = tr.n[0] if len(tr.n) else (0.0, 0.0, 1.0)
    ws = compute(machine, n=n, step_mm=step_mm)
    p = ws.points
    s = _stride(len(tr.G))
    G, bad = tr.G[s], _bad_mask(report)[s]
    fig = plt.figure(figsize=(13, 5.5))
    ax = fig.add_subplot(1, 2, 1)
    if len(p):
        ax.scatter(p[:, 0], p[:, 1], c=p[:, 2], s=4, cmap="viridis", alpha=0.25)
        if len(G):
            # the workspace cross-section at the program's median height (it shrinks with Z)
            z = float(np.median(G[:, 2]))
            zs = np.unique(p[:, 2])
            near = p[p[:, 2] == zs[np.argmin(np.abs(zs - z))]]
            ax.scatter(near[:, 0], near[:, 1], s=6, color="C1", alpha=0.6,
                       label=f"reachable at Z = {near[0, 2]:.0f} mm")
    ax.plot(G[:, 0], G[:, 1], "-", color="k", lw=1.6, label="program path")
    if bad.any():
        ax.plot(G[bad, 0], G[bad, 1], ".", color="red", ms=3, label="violating poses")
    ax.set_xlabel("X_B (mm)")
    ax.set_ylabel("Y_B (mm)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Path in the workspace, XY (n = {np.round(ws.n, 3).tolist()})")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if len(p):
        sub = p[:: max(1, len(p) // 5000)]
        ax3.scatter(sub[:, 0], sub[:, 1], sub[:, 2], c=sub[:, 2], s=3, cmap="viridis",
                    alpha=0.15)
    ax3.plot(G[:, 0], G[:, 1], G[:, 2], "-", color="k", lw=1.8)
    if bad.any():
        ax3.scatter(G[bad, 0], G[bad, 1], G[bad, 2], color="red", s=4)
    ax3.set_xlabel("X_B (mm)")
    ax3.set_ylabel("Y_B (mm)")
    ax3.set_zlabel("Z_B (mm)")
    ax3.invert_zaxis()                      # Z_B points at the floor (§3.3)
    ax3.set_title("Path in the workspace, 3-D")
    fig.tight_layout()
    return _png(fig)


def slides_figure(report, machine) -> bytes:
    """The six slide positions λ_i (mm from home) along the program, with 0 and stroke_i."""
    plt = _plt()
    tr = report.trace
    s = _stride(len(tr.u))
    x = _progress(report, machine)[s]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    for i, ax in enumerate(axes.flat):
        ax.plot(x, tr.slides[s, i], color=AXIS_COLORS[i], lw=1)
        ax.axhline(0.0, color="k", lw=0.8, ls="--")
        ax.axhline(float(machine.stroke[i]), color="k", lw=0.8, ls="--")
        out = (tr.slides[s, i] < 0) | (tr.slides[s, i] > machine.stroke[i])
        if out.any():
            ax.plot(x[out], tr.slides[s, i][out], ".", color="red", ms=3)
        ax.set_title(f"axis {i}: stroke 0 … {machine.stroke[i]:.1f} mm", fontsize=9)
        ax.set_ylabel("λ (mm)")
    for ax in axes[-1]:
        ax.set_xlabel("path along the program (mm)")
    fig.tight_layout()
    return _png(fig)


def margins_figure(report, machine) -> bytes:
    """Pivot-angle, strut clearance, stroke and conditioning margins along the program."""
    plt = _plt()
    tr = report.trace
    s = _stride(len(tr.u))
    x = _progress(report, machine)[s]
    rows = [("stroke margin (mm)", tr.stroke_mm), ("pivot-angle margin (deg)", tr.pivot_deg),
            ("strut clearance margin (mm)", tr.clearance_mm),
            ("rcond − threshold", tr.rcond)]
    fig, axes = plt.subplots(len(rows), 1, figsize=(13, 8.5), sharex=True)
    for ax, (label, y) in zip(axes, rows):
        y = y[s]
        ax.plot(x, y, lw=1, color="C0")
        ax.axhline(0.0, color="red", lw=0.8, ls="--")
        neg = np.isfinite(y) & (y < 0)
        if neg.any():
            ax.plot(x[neg], y[neg], ".", color="red", ms=3)
        ax.set_ylabel(label, fontsize=9)
    axes[-1].set_xlabel("path along the program (mm)")
    fig.tight_layout()
    return _png(fig)
