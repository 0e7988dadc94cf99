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
#: tool axes closer than this are one orientation for :func:`distinct_axes`
ORIENTATION_TOL_DEG = 0.5
#: at most this many orientations are intersected (farthest-point subset of the distinct ones)
MAX_ORIENTATIONS = 12
#: the 3-D views draw Z_B growing downward: Z_B points at the floor (§3.3)
Z_AXIS_LABEL = "Z_B (mm, toward the floor)"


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


def reachable_all(m: Machine, G: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(N,) True where position G is reachable with every tool axis in ``axes`` (K, 3).

    One vectorized evaluation per axis, each only on the positions still reachable with the
    axes before it (the intersection shrinks fast, so K axes cost far less than K times one).
    """
    ok = np.ones(len(G), dtype=bool)
    for a in np.atleast_2d(axes):
        idx = np.nonzero(ok)[0]
        if len(idx) == 0:
            break
        for lo in range(0, len(idx), CHUNK_POSES):
            part = idx[lo:lo + CHUNK_POSES]
            ok[part] = reachable(m, G[part], a)
    return ok


def distinct_axes(n: np.ndarray, tol_deg: float = ORIENTATION_TOL_DEG,
                  max_count: int = MAX_ORIENTATIONS) -> tuple[np.ndarray, int]:
    """The distinct tool axes among ``n`` (S, 3) and how many there were.

    Axes are merged on a grid of ``tol_deg`` in (nx, ny); when more than ``max_count`` remain,
    a farthest-point subset is kept (the untilted-most first, then each next the farthest from
    those chosen), so the extreme tilts are always among them. Returns (axes (K, 3), count).
    """
    n = np.atleast_2d(np.asarray(n, dtype=float))
    if len(n) == 0:
        return np.array([[0.0, 0.0, 1.0]]), 1
    q = np.round(n[:, :2] / np.radians(tol_deg))
    _, first = np.unique(q, axis=0, return_index=True)
    uniq = n[np.sort(first)]
    count = len(uniq)
    if count <= max_count:
        return uniq, count
    chosen = [int(np.argmax(uniq[:, 2]))]
    d = np.linalg.norm(uniq - uniq[chosen[0]], axis=1)
    while len(chosen) < max_count:
        k = int(np.argmax(d))
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(uniq - uniq[k], axis=1))
    return uniq[chosen], count


@dataclass(frozen=True)
class ProgramRegion:
    """The XY region a program can use, for the (tool axis, height) combinations it has.

    ``share`` (nx, ny): the fraction of the program's combinations reachable at each grid
    column (1: every tool axis at every height the program uses it at); ``axes`` (K, 3) the
    distinct tool axes kept (``axes_total`` before the subset), ``combos`` (C, 4) each
    combination as (nx, ny, nz, z_mm)."""

    x_mm: np.ndarray
    y_mm: np.ndarray
    share: np.ndarray
    axes: np.ndarray
    combos: np.ndarray
    axes_total: int

    @property
    def all_ok(self) -> np.ndarray:
        return self.share >= 1.0

    @property
    def z_span_mm(self) -> tuple[float, float]:
        return float(self.combos[:, 3].min()), float(self.combos[:, 3].max())


def program_region(m: Machine, G: np.ndarray, n: np.ndarray, step_mm: float = DEFAULT_STEP_MM,
                   box=BOX_MM) -> ProgramRegion:
    """:class:`ProgramRegion` of the program poses (G, n) (S, 3): each pose counts for the
    nearest of its distinct tool axes and for its height rounded to ``step_mm`` (the bin's
    lowest Z, and each axis' highest Z too); every XY grid column is evaluated at each such
    combination (one vectorized evaluation per axis)."""
    G = np.atleast_2d(np.asarray(G, dtype=float)).reshape(-1, 3)
    n = np.atleast_2d(np.asarray(n, dtype=float)).reshape(-1, 3)
    axes, total = distinct_axes(n)
    if len(G):
        order = np.argsort(G[:, 2], kind="stable")
        near = np.argmax(n[order] @ axes.T, axis=1)
        z = G[order, 2]
        key = np.c_[near, np.round(z / step_mm)]
        _, first = np.unique(key, axis=0, return_index=True)          # lowest Z of each bin
        top = np.full(len(axes), -np.inf)
        np.maximum.at(top, near, z)                                    # and each axis' highest
        used = np.isfinite(top)
        combos = np.unique(np.r_[np.c_[axes[near[first]], z[first]],
                                 np.c_[axes[used], top[used]]], axis=0)
    else:
        combos = np.c_[axes, np.full(len(axes), lowest_z(m))]
    xs = np.arange(box[0][0], box[0][1] + step_mm / 2, step_mm)
    ys = np.arange(box[1][0], box[1][1] + step_mm / 2, step_mm)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    xy = np.stack([X.ravel(), Y.ravel()], axis=1)
    count = np.zeros(len(xy))
    for a in np.unique(combos[:, :3], axis=0):
        zs = combos[np.all(combos[:, :3] == a, axis=1), 3]
        P = np.c_[np.repeat(xy, len(zs), axis=0), np.tile(zs, len(xy))]
        count += reachable(m, P, a).reshape(len(xy), len(zs)).sum(axis=1)
    return ProgramRegion(x_mm=X, y_mm=Y, share=(count / len(combos)).reshape(X.shape),
                         axes=axes, combos=combos, axes_total=total)


def xy_columns(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per distinct (x, y) of ``points`` (M, 3): (xy (C, 2), lowest Z (C,), highest Z (C,))."""
    if len(points) == 0:
        return np.empty((0, 2)), np.empty(0), np.empty(0)
    xy, inv = np.unique(points[:, :2], axis=0, return_inverse=True)
    inv = inv.ravel()
    lo = np.full(len(xy), np.inf)
    hi = np.full(len(xy), -np.inf)
    np.minimum.at(lo, inv, points[:, 2])
    np.maximum.at(hi, inv, points[:, 2])
    return xy, lo, hi


def style_3d(ax3, title: str) -> None:
    """Axis labels and orientation shared by every 3-D workspace view (Z_B drawn downward)."""
    ax3.set_xlabel("X_B (mm)")
    ax3.set_ylabel("Y_B (mm)")
    ax3.set_zlabel(Z_AXIS_LABEL)
    if not ax3.zaxis_inverted():
        ax3.invert_zaxis()
    ax3.set_title(title)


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


def figure(ws: Workspace):
    """The matplotlib figure of :func:`plot`: XY view coloured by the deepest reachable Z of
    each column (with its colour bar) and the 3-D view (Z_B drawn toward the floor)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = ws.points
    fig = plt.figure(figsize=(13, 5.8))
    ax = fig.add_subplot(1, 2, 1)
    if len(p):
        xy, _, hi = xy_columns(p)
        sc = ax.scatter(xy[:, 0], xy[:, 1], c=hi, s=4, cmap="viridis")
        fig.colorbar(sc, ax=ax, shrink=0.85, label="deepest reachable Z_B (mm)")
    ax.set_xlabel("X_B (mm)")
    ax.set_ylabel("Y_B (mm)")
    ax.set_aspect("equal")
    ax.set_title(f"Workspace, XY view (n = {np.round(ws.n, 3).tolist()}, step {ws.step_mm:g} mm)",
                 fontsize=10)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    if len(p):
        sub = p[:: max(1, len(p) // 40000)]
        ax3.scatter(sub[:, 0], sub[:, 1], sub[:, 2], c=sub[:, 2], s=1, cmap="viridis")
    style_3d(ax3, "Workspace, 3-D view")
    fig.tight_layout(rect=(0.0, 0.03, 0.98, 1.0))
    return fig


def plot(ws: Workspace, path: str) -> None:
    """XY view and 3-D view of the workspace (like thesis Figs 3.14 and 3.15), PNG, SVG or PDF,
    written atomically (:func:`tiarapost.outputs.save_figure`)."""
    import matplotlib.pyplot as plt

    from .outputs import save_figure

    fig = figure(ws)
    try:
        save_figure(fig, path, "workspace plot", dpi=110)
    finally:
        plt.close(fig)
