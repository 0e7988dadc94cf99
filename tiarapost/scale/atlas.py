"""The 5-axis workspace atlas: positions × tool orientations, with margins (issue 17).

The workspace of thesis §3.8 is a grid of tool-tip positions for *one* tool axis. The atlas
takes a set of orientations — tilt θ from the Z_B axis in [0, ``tilt_max_deg``] at
``tilt_step_deg``, azimuth φ at ``azimuth_step_deg`` (n = (sin θ cos φ, sin θ sin φ, cos θ)) —
and evaluates every (position, orientation) pose: IK inside the strokes (eq 3.33) and every
Cardan pivot within its limit (eqs 3.34–3.37), as :func:`tiarapost.workspace.reachable` does.
At each reachable pose the checker's margins (:func:`tiarapost.check.metrics.evaluate`, default
spindle envelope of :class:`tiarapost.check.core.CheckOptions`) are taken: stroke, pivot,
singularity (rcond of the Jacobian − ``singularity_min_rcond``) and strut clearance (the
smallest of the 15 strut pairs and 6 strut–spindle gaps − ``min_strut_clearance_mm``). The
last two may be negative: reachable, but the checker would refuse the pose.

Work is cut into chunks of orientations (:func:`tasks`); each chunk is reduced *where it is
computed* (a worker) to per-position arrays — how many of the chunk's orientations reach it,
the smallest of each margin over them — and per-orientation figures (reachable volume, whether
a given part box is reachable whole). With ``chunk_dir`` each chunk also writes its full 5-D
slice (one packed bit per pose) as ``chunk_NNNNN.npz``. The client only sums integers and takes
minima, so the atlas is bit-for-bit the same on every executor.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..errors import UsageError
from ..workspace import BOX_MM, CHUNK_POSES

#: orientation chunks per worker: enough for the load to balance, few enough to be cheap
CHUNKS_PER_WORKER = 4
NO_MARGIN = np.float32(np.inf)
MM3_PER_M3 = 1e9
#: the per-position minima: Atlas attribute, its label in summaries and plots
MARGINS = (("min_stroke_margin_mm", "stroke (mm)"), ("min_pivot_margin_deg", "pivot (°)"),
           ("min_rcond_margin", "singularity (rcond − limit)"),
           ("min_clearance_margin_mm", "strut clearance (mm)"))


@dataclass(frozen=True)
class AtlasSpec:
    """What to evaluate. ``part`` = (x0, y0, z0, x1, y1, z1) mm, frame B, or ``None``."""

    step_mm: float = 20.0
    tilt_max_deg: float = 30.0
    tilt_step_deg: float = 10.0
    azimuth_step_deg: float = 45.0
    box: tuple = BOX_MM
    part: tuple | None = None

    def __post_init__(self):
        for name in ("step_mm", "tilt_step_deg", "azimuth_step_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise UsageError(f"atlas: {name} must be a number > 0, got {v!r}")
        if not (math.isfinite(self.tilt_max_deg) and 0 <= self.tilt_max_deg < 90):
            raise UsageError(f"atlas: the largest tilt must be in [0, 90) degrees, "
                             f"got {self.tilt_max_deg!r}")
        if self.part is not None:
            p = tuple(float(v) for v in self.part)
            if len(p) != 6 or not all(map(math.isfinite, p)):
                raise UsageError("atlas: --part needs 6 finite numbers X0 Y0 Z0 X1 Y1 Z1")
            object.__setattr__(self, "part", p)

    def grid_axes(self) -> list[np.ndarray]:
        """The position grid's X, Y, Z coordinates (mm)."""
        return [np.arange(lo, hi + self.step_mm / 2, self.step_mm) for lo, hi in self.box]

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(len(a) for a in self.grid_axes())

    def orientations(self) -> tuple[np.ndarray, np.ndarray]:
        """(n (K, 3) unit tool axes, angles (K, 2) = (tilt, azimuth) in degrees)."""
        tilts = np.arange(0.0, self.tilt_max_deg + self.tilt_step_deg / 2, self.tilt_step_deg)
        tilts = tilts[tilts <= self.tilt_max_deg + 1e-9]
        ang = []
        for t in tilts:
            if t == 0.0:
                ang.append((0.0, 0.0))
                continue
            for a in np.arange(0.0, 360.0 - 1e-9, self.azimuth_step_deg):
                ang.append((float(t), float(a)))
        ang = np.array(ang)
        th, ph = np.radians(ang[:, 0]), np.radians(ang[:, 1])
        n = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=1)
        return n, ang

    @property
    def poses(self) -> int:
        return int(np.prod(self.shape)) * len(self.orientations()[0])


@dataclass(frozen=True)
class Atlas:
    """The reduced atlas.

    Attributes
    ----------
    spec : AtlasSpec
    n : ndarray (K, 3), angles_deg : ndarray (K, 2)
        The orientations and their (tilt, azimuth).
    reachable_points : ndarray (K,) int64
        Reachable grid positions per orientation (× step³ = volume).
    count : ndarray (nx, ny, nz) uint16
        How many orientations reach each position.
    min_stroke_margin_mm, min_pivot_margin_deg, min_rcond_margin, min_clearance_margin_mm :
        ndarray (nx, ny, nz) float32
        Smallest slide-stroke, pivot-angle, singularity and strut-clearance margin over the
        orientations that reach the position (inf where none does); see :data:`MARGINS`.
    part_ok : ndarray (K,) bool or None
        Whether every grid position inside ``spec.part`` is reachable with that orientation.
    """

    spec: AtlasSpec
    n: np.ndarray
    angles_deg: np.ndarray
    reachable_points: np.ndarray
    count: np.ndarray
    min_stroke_margin_mm: np.ndarray
    min_pivot_margin_deg: np.ndarray
    min_rcond_margin: np.ndarray
    min_clearance_margin_mm: np.ndarray
    part_ok: np.ndarray | None

    @property
    def volume_mm3(self) -> np.ndarray:
        return self.reachable_points * self.spec.step_mm ** 3

    def summary(self) -> dict:
        K = len(self.n)
        doc = {"orientations": K, "positions": int(self.count.size), "poses": K * int(self.count.size),
               "step_mm": self.spec.step_mm,
               "volume_mm3": {"min": float(self.volume_mm3.min()),
                              "max": float(self.volume_mm3.max())},
               "all_orientations_points": int((self.count == K).sum()),
               "any_orientation_points": int((self.count > 0).sum()),
               "margins": self._margin_summary(),
               "per_orientation": [{"tilt_deg": float(a[0]), "azimuth_deg": float(a[1]),
                                    "volume_mm3": float(v)}
                                   for a, v in zip(self.angles_deg, self.volume_mm3)]}
        if self.part_ok is not None:
            doc["part"] = {"box_mm": list(self.spec.part),
                           "feasible_orientations": int(self.part_ok.sum()),
                           "largest_feasible_tilt_deg": (
                               float(self.angles_deg[self.part_ok, 0].max())
                               if self.part_ok.any() else None)}
        return doc

    def _margin_summary(self) -> dict:
        """Per margin: its smallest value over the reachable positions, and how many of them
        have a negative minimum (some orientation that reaches them violates that limit)."""
        reach = self.count > 0
        out = {}
        for field, _ in MARGINS:
            v = getattr(self, field)[reach]
            out[field] = {"min": float(v.min()) if v.size else None,
                          "negative_points": int((v < 0).sum())}
        return out

    def save(self, path) -> None:
        """All arrays in one ``.npz`` (written to a temp name and renamed)."""
        from ..outputs import atomic_output

        with atomic_output(path, "wb", what="atlas") as fh:
            np.savez_compressed(
                fh, n=self.n, angles_deg=self.angles_deg, reachable_points=self.reachable_points,
                count=self.count, **{f: getattr(self, f) for f, _ in MARGINS},
                part_ok=self.part_ok if self.part_ok is not None else np.zeros(0, bool),
                grid_x=self.spec.grid_axes()[0], grid_y=self.spec.grid_axes()[1],
                grid_z=self.spec.grid_axes()[2])


@dataclass(frozen=True)
class _Task:
    machine: object
    spec: AtlasSpec
    first: int
    n: np.ndarray           # (k, 3) this chunk's orientations
    chunk_dir: str | None


def tasks(machine, spec: AtlasSpec, workers: int, chunk_dir: str | None = None) -> list[_Task]:
    """The orientation chunks of the atlas, ``CHUNKS_PER_WORKER`` per worker."""
    n, _ = spec.orientations()
    per = max(1, -(-len(n) // (CHUNKS_PER_WORKER * max(1, workers))))
    return [_Task(machine, spec, i, n[i:i + per], chunk_dir) for i in range(0, len(n), per)]


def _positions(spec: AtlasSpec, lo: int, hi: int) -> np.ndarray:
    ax = spec.grid_axes()
    ii = np.unravel_index(np.arange(lo, hi), spec.shape)
    return np.stack([ax[k][ii[k]] for k in range(3)], axis=1)


def _part_mask(spec: AtlasSpec) -> np.ndarray | None:
    if spec.part is None:
        return None
    ax = spec.grid_axes()
    x0, y0, z0, x1, y1, z1 = spec.part
    sel = [(a >= min(u, v) - 1e-9) & (a <= max(u, v) + 1e-9)
           for a, u, v in zip(ax, (x0, y0, z0), (x1, y1, z1))]
    return (sel[0][:, None, None] & sel[1][None, :, None] & sel[2][None, None, :]).ravel()


def _pose_margins(m, envelope, G, n) -> tuple[np.ndarray, np.ndarray]:
    """(indices of the reachable poses, their margins (k, 4) in :data:`MARGINS` order)."""
    from ..check.metrics import evaluate as pose_metrics

    idx = np.nonzero(kin.inverse(m, G, n).feasible)[0]
    met = pose_metrics(m, G[idx], n[idx], envelope)
    mar = np.stack([met.stroke_mm.min(axis=1), met.pivot_deg.min(axis=1), met.rcond,
                    met.clearance_mm.min(axis=1)], axis=1)
    good = mar[:, 1] >= 0
    return idx[good], mar[good]


def evaluate(task: _Task) -> dict:
    """One chunk, reduced (runs on a worker)."""
    from ..check.core import CheckOptions

    m, spec = task.machine, task.spec
    envelope = CheckOptions().envelope(m)
    total = int(np.prod(spec.shape))
    count = np.zeros(total, np.uint16)
    mins = np.full((total, len(MARGINS)), NO_MARGIN, np.float32)
    part = _part_mask(spec)
    reach_pts, part_ok, masks = [], [], []
    for a in task.n:
        ok = np.zeros(total, bool)
        for lo in range(0, total, CHUNK_POSES):
            G = _positions(spec, lo, min(lo + CHUNK_POSES, total))
            idx, mar = _pose_margins(m, envelope, G, np.broadcast_to(a, G.shape))
            gi = lo + idx
            ok[gi] = True
            mins[gi] = np.minimum(mins[gi], mar.astype(np.float32))
        count += ok
        reach_pts.append(int(ok.sum()))
        part_ok.append(bool(ok[part].all()) if part is not None else False)
        if task.chunk_dir:
            masks.append(np.packbits(ok))
    if task.chunk_dir:
        _write_chunk(task, masks)
    return {"first": task.first, "count": count, "mins": mins,
            "reachable_points": np.array(reach_pts, np.int64), "part_ok": np.array(part_ok)}


def _write_chunk(task: _Task, masks) -> None:
    path = os.path.join(task.chunk_dir, f"chunk_{task.first:05d}.npz")
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, first=task.first, n=task.n, reachable_bits=np.array(masks),
                            shape=np.array(task.spec.shape))
    os.replace(tmp, path)


def compute_atlas(machine, spec: AtlasSpec, executor, chunk_dir: str | None = None,
                  progress=None) -> Atlas:
    """The atlas of ``machine`` for ``spec`` on ``executor`` (:mod:`tiarapost.scale.executor`)."""
    if chunk_dir:
        os.makedirs(chunk_dir, exist_ok=True)
    n, ang = spec.orientations()
    total = int(np.prod(spec.shape))
    count = np.zeros(total, np.uint16)
    mins = np.full((total, len(MARGINS)), NO_MARGIN, np.float32)
    reach, part_ok = [], []
    for r in executor.map(evaluate, tasks(machine, spec, executor.workers, chunk_dir), progress):
        count += r["count"]
        np.minimum(mins, r["mins"], out=mins)
        reach.append(r["reachable_points"])
        part_ok.append(r["part_ok"])
    shape = spec.shape
    return Atlas(spec=spec, n=n, angles_deg=ang, reachable_points=np.concatenate(reach),
                 count=count.reshape(shape),
                 **{f: np.ascontiguousarray(mins[:, k]).reshape(shape)
                    for k, (f, _) in enumerate(MARGINS)},
                 part_ok=np.concatenate(part_ok) if spec.part is not None else None)


def plot_atlas(atlas: Atlas, path: str) -> None:
    """Reachable volume per orientation (polar: tilt radius, azimuth angle), the XY map of the
    share of orientations reachable and the XY maps of the four smallest margins, at the Z with
    the most positions that every orientation reaches."""
    from ..outputs import save_figure

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    K = len(atlas.n)
    fig = plt.figure(figsize=(15, 9))
    ax1 = fig.add_subplot(2, 3, 1, projection="polar")
    th, r = np.radians(atlas.angles_deg[:, 1]), atlas.angles_deg[:, 0]
    sc = ax1.scatter(th, r, c=atlas.volume_mm3 / MM3_PER_M3, cmap="viridis", s=60)
    if atlas.part_ok is not None and not atlas.part_ok.all():
        bad = ~atlas.part_ok
        ax1.scatter(th[bad], r[bad], marker="x", color="tab:red", s=70, lw=1.5)
    ax1.set_title("reachable volume per orientation (m³)\nradius: tilt (°), angle: azimuth"
                  + ("; ×: the part box is not reachable whole" if atlas.part_ok is not None
                     else ""), fontsize="small")
    fig.colorbar(sc, ax=ax1, shrink=0.8, label="m³")
    kz = int(np.argmax((atlas.count == K).sum(axis=(0, 1)))) if (atlas.count == K).any() \
        else int(np.argmax(atlas.count.sum(axis=(0, 1))))
    xs, ys, zs = atlas.spec.grid_axes()
    extent = (xs[0], xs[-1], ys[0], ys[-1])
    reach = atlas.count[:, :, kz] > 0
    maps = [(atlas.count[:, :, kz] / K, "share of orientations reachable", "magma", 0, 1)]
    for field, label in MARGINS:
        v = np.where(reach, getattr(atlas, field)[:, :, kz], np.nan)
        lo, hi = (np.nanmin(v), np.nanmax(v)) if reach.any() else (0.0, 1.0)
        if lo < 0 < hi:                 # a violated limit: diverging, centred on zero
            top = max(-lo, hi)
            maps.append((v, f"smallest margin: {label}", "RdBu", -top, top))
        else:
            maps.append((v, f"smallest margin: {label}", "viridis", lo, hi))
    for k, (v, label, cmap, lo, hi) in enumerate(maps):
        ax = fig.add_subplot(2, 3, k + 2)
        im = ax.imshow(v.T, origin="lower", cmap=cmap, vmin=lo, vmax=hi, extent=extent,
                       aspect="equal")
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.set_xlabel("X_B (mm)")
        ax.set_ylabel("Y_B (mm)")
        ax.set_title(label, fontsize="small")
    fig.suptitle(f"Z_B = {zs[kz]:.0f} mm, {K} orientations, step {atlas.spec.step_mm:g} mm; "
                 "margins: the smallest over the orientations that reach the position",
                 fontsize="medium")
    fig.tight_layout()
    try:
        save_figure(fig, path, "atlas plot", dpi=110)
    finally:
        plt.close(fig)
