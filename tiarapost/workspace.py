"""Nominal workspace (thesis §3.8, Figs 3.14–3.15): the tool-tip positions reachable with a given
tool axis, on a grid, vectorized.

A grid point is in the workspace when every slide has a root of eq 3.33 inside its stroke and
every platform pivot angle is within the machine's limit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import kinematics as kin
from .machine.model import Machine

DEFAULT_STEP_MM = 20.0
# search box (mm, frame B): generously beyond the thesis' X ±800, Y −800…900, Z 1959…2590
BOX_MM = ((-1200.0, 1200.0), (-1200.0, 1200.0), (1800.0, 2800.0))
CHUNK_POSES = 250_000        # poses evaluated per vectorized batch (bounds memory)
Z_BISECT_TOL_MM = 1e-6


@dataclass(frozen=True)
class Workspace:
    """Reachable grid points for one tool axis.

    Attributes
    ----------
    points : ndarray (M, 3)
        Reachable tool-tip positions, mm.
    n : ndarray (3,)
    step_mm : float
    """

    points: np.ndarray
    n: np.ndarray
    step_mm: float

    def extents(self) -> dict[str, list[float]]:
        if len(self.points) == 0:
            return {"x": [], "y": [], "z": []}
        lo, hi = self.points.min(axis=0), self.points.max(axis=0)
        return {a: [float(lo[i]), float(hi[i])] for i, a in enumerate("xyz")}


def reachable(m: Machine, G: np.ndarray, n) -> np.ndarray:
    """(N,) True where pose (G, n) is reachable: IK inside strokes and pivots within limits."""
    n = np.broadcast_to(np.asarray(n, dtype=float), G.shape)
    ik = kin.inverse(m, G, n)
    ok = ik.feasible
    if ok.any():
        idx = np.nonzero(ok)[0]
        piv = kin.pivot_angles(m, G[idx], n[idx], ik.slides[idx])
        ok[idx] = np.all(np.abs(piv) <= m.limits.pivot_max_deg, axis=(1, 2))
    return ok


def compute(m: Machine, n=(0.0, 0.0, 1.0), step_mm: float = DEFAULT_STEP_MM,
            box=BOX_MM, progress=None) -> Workspace:
    """Grid the search box at ``step_mm`` and keep the reachable points."""
    n = np.asarray(n, dtype=float) / np.linalg.norm(n)
    axes = [np.arange(lo, hi + step_mm / 2, step_mm) for lo, hi in box]
    shape = tuple(len(a) for a in axes)
    total = int(np.prod(shape))
    found = []
    for start in range(0, total, CHUNK_POSES):
        idx = np.arange(start, min(start + CHUNK_POSES, total))
        ii = np.unravel_index(idx, shape)
        G = np.stack([axes[k][ii[k]] for k in range(3)], axis=1)
        found.append(G[reachable(m, G, n)])
        if progress:
            progress(min(start + CHUNK_POSES, total), total)
    pts = np.concatenate(found) if found else np.empty((0, 3))
    return Workspace(points=pts, n=n, step_mm=float(step_mm))


def lowest_z(m: Machine, x_mm: float = 0.0, y_mm: float = 0.0, n=(0.0, 0.0, 1.0),
             z_lo: float = BOX_MM[2][0], z_hi: float | None = None) -> float:
    """Lowest reachable Z on the vertical line (x, y) by bisection (the workspace's start, §3.8)."""
    n = np.asarray(n, float)
    zs = np.arange(z_lo, BOX_MM[2][1], 1.0)
    G = np.c_[np.full_like(zs, x_mm), np.full_like(zs, y_mm), zs]
    ok = reachable(m, G, n)
    if not ok.any():
        return float("nan")
    k = int(np.argmax(ok))
    if k == 0:
        return float(zs[0])
    lo, hi = zs[k - 1], zs[k]
    while hi - lo > Z_BISECT_TOL_MM:
        mid = 0.5 * (lo + hi)
        if reachable(m, np.array([[x_mm, y_mm, mid]]), n[None])[0]:
            hi = mid
        else:
            lo = mid
    return float(hi)


def plot(ws: Workspace, path: str) -> None:
    """XY view and 3-D view of the workspace (like thesis Figs 3.14 and 3.15), PNG, SVG or PDF,
    written atomically (:func:`tiarapost.outputs.save_figure`)."""
    import matplotlib

    from .outputs import save_figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = ws.points
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1)
    if len(p):
        ax.scatter(p[:, 0], p[:, 1], c=p[:, 2], s=2, cmap="viridis")
    ax.set_xlabel("X_B (mm)")
    ax.set_ylabel("Y_B (mm)")
    ax.set_aspect("equal")
    ax.set_title(f"Workspace, XY view (n = {np.round(ws.n, 3).tolist()}, step {ws.step_mm:g} mm)")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if len(p):
        sub = p[:: max(1, len(p) // 40000)]
        ax3.scatter(sub[:, 0], sub[:, 1], sub[:, 2], c=sub[:, 2], s=1, cmap="viridis")
    ax3.set_xlabel("X_B (mm)")
    ax3.set_ylabel("Y_B (mm)")
    ax3.set_zlabel("Z_B (mm)")
    ax3.set_title("Workspace, 3-D view")
    fig.tight_layout()
    try:
        save_figure(fig, path, "workspace plot", dpi=110)
    finally:
        plt.close(fig)
