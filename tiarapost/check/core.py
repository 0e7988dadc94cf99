"""check_program: feasibility of every block along its whole path (docs/feasibility.md).

Path of a block (the one the cartesian interpolator follows): G(u) = G0 + u (G1 − G0),
n(u) = normalise((1 − u) n0 + u n1), u ∈ [0, 1].

Sampling bound. Each block is sampled at uniform u. At every sample the second derivative
λ_uu = d²λ/du² is measured (central difference of the IK at u ± h). Between two samples Δu apart
the slide position cannot leave the chord through its two sampled values by more than
``SAFETY · max|λ_uu| · Δu² / 8`` (the linear-interpolation remainder), so a stroke violation
hiding between samples is at most that deep. Blocks whose bound exceeds ``sample_tol_mm`` are
resampled until it does not (up to ``MAX_INTERVALS``); the bound achieved is reported per block.
Around each block's sampled minimum of every margin family that comes within ``REFINE_BAND`` of its
limit, a few vectorized golden-section steps locate the minimum between samples.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kinematics as kin
from ..blocks import Block
from ..blocktable import BlockTable, columns
from ..errors import UsageError
from ..machine.model import Machine
from .assemble import Collector
from .metrics import Envelope, PoseMetrics, evaluate, safe_axes
from .report import Report

SAFETY = 2.0               # factor on the sampled max |λ_uu| in the between-sample bound
MAX_INTERVALS = 4096       # per block
RESAMPLE_PASSES = 2
H_ACC_MM = 1.0             # step along the path of the λ_uu central difference
H_ROT_U = 1e-6             # u step of the finite difference for the platform angular velocity
LEN_EPS_MM = 1e-9          # shorter blocks have no feed-driven speed demand
GOLDEN_STEPS = 12          # bracket shrinks to 0.618^12 ≈ 0.3 % of two sample intervals
BATCH_BLOCKS = 4096        # blocks whose path arrays are built at once
BATCH_POSES = 16384        # first-pass poses checked at once (≈ 1 KB of temporaries each)
TRACE_MAX_POSES = 100_000  # the report's trace keeps every k-th pose beyond 2× this
REFINE_BAND = {"stroke": 5.0, "pivot": 2.0, "clearance": 5.0, "rcond": 0.05}
FAMILIES = ("stroke", "pivot", "clearance", "rcond")
MARGIN_KEYS = {"stroke": "stroke_mm", "pivot": "pivot_deg", "clearance": "clearance_mm",
               "rcond": "rcond"}


@dataclass(frozen=True)
class CheckOptions:
    """Sampling and envelope settings of :func:`check_program`.

    step_mm, step_deg : first-pass sample spacing along the path and in tool-axis angle.
    sample_tol_mm : the largest allowed between-sample bound on λ (module docstring).
    spindle_radius_mm, spindle_z_from_mm, spindle_z_to_mm : the envelope capsule
        (:class:`~.metrics.Envelope`); ``spindle_z_to_mm`` None = the platform joint plane.
    dynamics : check slide speed/acceleration demanded by the programmed feed.
    refine : golden-section refinement of near-limit minima.
    """

    step_mm: float = 10.0
    step_deg: float = 1.0
    sample_tol_mm: float = 0.01
    spindle_radius_mm: float = 100.0
    spindle_z_from_mm: float = 0.0
    spindle_z_to_mm: float | None = None
    dynamics: bool = True
    refine: bool = True

    def envelope(self, m: Machine) -> Envelope:
        z_to = float(np.mean(m.P_G[:, 2])) if self.spindle_z_to_mm is None \
            else self.spindle_z_to_mm
        return Envelope(self.spindle_radius_mm, self.spindle_z_from_mm, z_to)


@dataclass(frozen=True)
class _Path:
    G0: np.ndarray
    dG: np.ndarray
    n0: np.ndarray
    n1: np.ndarray
    length: np.ndarray
    h_u: np.ndarray          # u step of the λ_uu difference, per block
    moving: np.ndarray       # block has a path (not a dwell / zero move)

    def slice(self, i: int, j: int) -> "_Path":
        return _Path(*(getattr(self, f)[i:j] for f in _Path.__dataclass_fields__))

    def pose(self, b, u):
        G = self.G0[b] + u[:, None] * self.dG[b]
        n = (1.0 - u)[:, None] * self.n0[b] + u[:, None] * self.n1[b]
        # |n| per component (as np.linalg.norm sums the squares, 3× faster on rows of 3)
        nn = np.sqrt(n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1] + n[:, 2] * n[:, 2])[:, None]
        return G, n / np.where(nn > 0, nn, 1.0)


def _block_arrays(m: Machine, G0, G1, n0, n1) -> _Path:
    """The paths of blocks with start/end poses ``G0``, ``G1``, ``n0``, ``n1`` (B, 3)."""
    for a in (G0, G1, n0, n1):
        if not np.all(np.isfinite(a)):
            raise UsageError("check_program: block poses must be finite")
    nn0, nn1 = np.linalg.norm(n0, axis=1), np.linalg.norm(n1, axis=1)
    if np.any(nn0 == 0) or np.any(nn1 == 0):
        raise UsageError("check_program: tool axes must be non-zero")
    n0, n1 = n0 / nn0[:, None], n1 / nn1[:, None]
    length = np.linalg.norm(G1 - G0, axis=1)
    ang = np.arccos(np.clip(np.einsum("bi,bi->b", n0, n1), -1, 1))
    R_plat = float(m.config.design["platform.R_plat"])
    reach = np.maximum(length, ang * R_plat)
    moving = reach > LEN_EPS_MM
    h_u = np.clip(H_ACC_MM / np.where(moving, reach, 1.0), 1e-7, 0.1)
    return _Path(G0, G1 - G0, n0, n1, length, h_u, moving)


def _intervals(path: _Path, opt: CheckOptions) -> np.ndarray:
    ang_deg = np.degrees(np.arccos(np.clip(np.einsum("bi,bi->b", path.n0, path.n1), -1, 1)))
    k = np.maximum(np.ceil(path.length / opt.step_mm), np.ceil(ang_deg / opt.step_deg))
    return np.where(path.moving, np.clip(k, 1, MAX_INTERVALS), 0).astype(np.int64)


def _grid(which: np.ndarray, k: np.ndarray):
    """Samples u = 0, 1/k … 1 of blocks ``which`` with ``k`` intervals each (0 → one sample)."""
    counts = k + 1
    b = np.repeat(which, counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    j = np.arange(len(b)) - start
    u = j / np.maximum(np.repeat(k, counts), 1)
    return b, u


def _inverse(m, G, n):
    """IK with over-tilted axes replaced (metrics.safe_axes); such poses are masked later."""
    return kin.inverse(m, G, safe_axes(n)[0])


def _omega_u(path: _Path, b, u, n):
    """Platform angular velocity per unit u, (S, 3): vee(dR/du · Rᵀ) by central difference
    (``n`` the tool axes at ``u``)."""
    n_lo = safe_axes(path.pose(b, u - H_ROT_U)[1])[0]
    n_hi = safe_axes(path.pose(b, u + H_ROT_U)[1])[0]
    n = safe_axes(n)[0]
    W = np.einsum("sij,skj->sik", kin.platform_rotation(n_hi) - kin.platform_rotation(n_lo),
                  kin.platform_rotation(n)) / (2 * H_ROT_U)
    return 0.5 * np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0],
                           W[:, 1, 0] - W[:, 0, 1]], axis=1)


def _lam_uu(m, path: _Path, b, u, lam):
    h = path.h_u[b]
    lo = _inverse(m, *path.pose(b, u - h)).slides
    hi = _inverse(m, *path.pose(b, u + h)).slides
    d2 = (hi - 2 * lam + lo) / (h * h)[:, None]
    return np.where(path.moving[b][:, None], d2, 0.0)


def _seg_max(values, b, nblocks):
    out = np.zeros(nblocks)
    np.maximum.at(out, b, values)
    return out


def _seg_argmin(values, b):
    """Index (into values) of the minimum of each block present in ``b`` → (blocks, idx)."""
    if not len(b):
        return b, b
    order = np.lexsort((values, b))
    first = np.concatenate([[True], b[order][1:] != b[order][:-1]])
    return b[order][first], order[first]


def check_program(machine: Machine, blocks, *, options: CheckOptions | None = None) -> Report:
    """Check every block of a program along its whole path.

    The blocks are checked in batches (at most ``BATCH_BLOCKS`` blocks and, after the first
    sampling pass, about ``BATCH_POSES`` poses each); only what the report needs is kept
    between batches (:class:`~.assemble.Collector`), so memory does not grow with the poses.

    Parameters
    ----------
    machine : Machine
    blocks : sequence of :class:`tiarapost.blocks.Block` (a tuple, or a
        :class:`~tiarapost.blocktable.BlockTable` for long programs)
    options : CheckOptions, optional

    Returns
    -------
    Report
        ``report.feasible`` / ``report.return_code``; per-block violations and margins.
    """
    opt = options or CheckOptions()
    if not isinstance(blocks, BlockTable):      # a BlockTable holds Blocks only
        blocks = blocks if isinstance(blocks, (list, tuple)) else list(blocks)
    if not isinstance(blocks, BlockTable) and not all(isinstance(x, Block) for x in blocks):
        raise UsageError("check_program: expected a sequence of tiarapost.blocks.Block")
    env = opt.envelope(machine)
    col = Collector(blocks, TRACE_MAX_POSES)
    # the poses and feeds as arrays (a BlockTable's own: no Block is made)
    G0, G1, n0, n1, feeds = columns(blocks, "start.G", "end.G", "start.n", "end.n", "feed_mm_s")
    feeds = feeds.astype(float, copy=False)
    for lo in range(0, len(blocks), BATCH_BLOCKS):
        hi = min(lo + BATCH_BLOCKS, len(blocks))
        path = _block_arrays(machine, G0[lo:hi], G1[lo:hi], n0[lo:hi], n1[lo:hi])
        k = _intervals(path, opt)
        cum = np.cumsum(k + 1)
        i = 0
        while i < hi - lo:              # sub-batches of about BATCH_POSES first-pass poses
            j = max(int(np.searchsorted(cum, cum[i] - (k[i] + 1) + BATCH_POSES, "right")),
                    i + 1)
            part = path.slice(i, j)
            col.add(lo + i, *_check_batch(machine, part, k[i:j].copy(), feeds[lo + i:lo + j],
                                          env, opt))
            i = j
    return col.report()


def _check_batch(m: Machine, path: _Path, k: np.ndarray, feed: np.ndarray, env, opt):
    """Sample, refine and measure one batch of blocks → the arrays of ``Collector.add``."""
    B = len(k)
    # -- sampling with the λ curvature bound ---------------------------------------------------
    todo = np.arange(B)
    bound = np.zeros(B)
    # (b, u, G, n, λ_uu, the IK) of each block's samples, from the pass that made them final:
    # the margins, the refinement and the dynamics below work on these (computed once)
    parts = []
    for _pass in range(RESAMPLE_PASSES + 1):
        b, u = _grid(todo, k[todo])
        Gs, ns = path.pose(b, u)
        ik = _inverse(m, Gs, ns)
        d2 = _lam_uu(m, path, b, u, ik.slides)
        # curvature over the IK-feasible samples: the bound certifies feasible stretches
        feas = ik.feasible & (safe_axes(ns)[1] > 0)
        M2 = _seg_max(np.where(feas, np.max(np.abs(d2), axis=1), 0.0), b, B)[todo]
        du = 1.0 / np.maximum(k[todo], 1)
        bound[todo] = SAFETY * M2 * du * du / 8.0
        over = bound[todo] > opt.sample_tol_mm
        capped = k[todo] >= MAX_INTERVALS
        redo = todo[over & ~capped]
        last = _pass == RESAMPLE_PASSES or len(redo) == 0
        final = slice(None) if last else ~np.isin(b, redo)
        parts.append(tuple(x[final] for x in (b, u, Gs, ns, d2, ik.slides, ik.reason, ik.by_mm,
                                               ik.margin_mm)))
        if last:
            break
        need = np.ceil(np.sqrt(SAFETY * M2[over & ~capped] / (8.0 * opt.sample_tol_mm)))
        k[redo] = np.clip(np.maximum(need, k[redo] + 1), 1, MAX_INTERVALS).astype(np.int64)
        todo = redo
    # in block order, as _grid(np.arange(B), k) (each block's samples come from one pass)
    cols = [np.concatenate(x) for x in zip(*parts)]
    if len(parts) > 1:
        order = np.argsort(cols[0], kind="stable")
        cols = [x[order] for x in cols]
    b, u, G, n, d2 = cols[:5]

    # -- refinement of near-limit minima (golden section, vectorized over candidates) ----------
    met = evaluate(m, G, n, env, ik=kin.IKResult(*cols[5:]))
    if opt.refine:
        rb, ru = _refine(m, path, env, b, u, met, k)
        if len(rb):
            Gr, nr = path.pose(rb, ru)
            mr = evaluate(m, Gr, nr, env)
            d2r = _lam_uu(m, path, rb, ru, mr.slides)
            b, u = np.concatenate([b, rb]), np.concatenate([u, ru])
            order = np.lexsort((u, b))
            b, u = b[order], u[order]
            G, n, d2 = (np.concatenate([x, y])[order] for x, y in ((G, Gr), (n, nr), (d2, d2r)))
            met = PoseMetrics(*(None if getattr(met, f) is None else
                                np.concatenate([getattr(met, f), getattr(mr, f)])[order]
                                for f in PoseMetrics.__dataclass_fields__))

    # -- dynamics: slide speed = J · twist at the programmed feed, acceleration F² λ_ss ---------
    feed_max = np.full(len(b), np.inf)
    lim_axis = np.zeros(len(b), dtype=int)
    lim_kind = np.zeros(len(b), dtype=bool)      # True: acceleration limits
    if opt.dynamics:
        mov = path.moving[b] & (path.length[b] > LEN_EPS_MM)
        twist = np.concatenate([path.dG[b], _omega_u(path, b, u, n)], axis=1)
        lam_u = np.einsum("sij,sj->si", met.J, twist)
        lam_uu = d2                             # λ_uu of the sampling pass, at these samples
        L = np.where(mov, path.length[b], 1.0)[:, None]
        lam_s, lam_ss = np.abs(lam_u) / L, np.abs(lam_uu) / (L * L)
        dyn = m.dynamics
        with np.errstate(divide="ignore", over="ignore"):    # a subnormal λ_s: inf, no warning
            fv = np.where(lam_s > 0, dyn.vel_mm_s / lam_s, np.inf)
            fa = np.where(lam_ss > 0, np.sqrt(dyn.accel_mm_s2 / lam_ss), np.inf)
        f = np.minimum(fv, fa)
        lim_axis = np.argmin(f, axis=1)
        lim_kind = np.take_along_axis(fa < fv, lim_axis[:, None], 1)[:, 0]
        feed_max = np.where(mov & met.ik_ok, np.min(f, axis=1), np.inf)
    return b, u, G, n, met, bound, feed, feed_max, lim_axis, lim_kind


def _family_min(met, fam):
    ok = met.ik_ok
    if fam == "stroke":
        return np.min(met.stroke_mm, axis=1)
    v = {"pivot": lambda: np.min(met.pivot_deg, axis=1),
         "clearance": lambda: np.min(met.clearance_mm, axis=1),
         "rcond": lambda: met.rcond}[fam]()
    return np.where(ok, v, np.inf)


def _refine(m, path, env, b, u, met, k):
    """Golden-section search around sampled minima within REFINE_BAND → extra samples (b, u)."""
    cb, lo, hi, fams = [], [], [], []
    for fam in FAMILIES:
        v = _family_min(met, fam)
        # only the blocks with a sample within the band can have their minimum there
        near = np.zeros(len(k), bool)
        near[b[v < REFINE_BAND[fam]]] = True
        s = np.flatnonzero(near[b])
        blk, idx = _seg_argmin(v[s], b[s])
        idx = s[idx]
        sel = (v[idx] < REFINE_BAND[fam]) & (k[blk] > 0)
        blk, idx = blk[sel], idx[sel]
        du = 1.0 / np.maximum(k[blk], 1)
        cb.append(blk)
        lo.append(np.maximum(u[idx] - du, 0.0))
        hi.append(np.minimum(u[idx] + du, 1.0))
        fams.append(np.full(len(blk), FAMILIES.index(fam)))
    cb, a, c, fam = (np.concatenate(x) for x in (cb, lo, hi, fams))
    if len(cb) == 0:
        return cb, a
    gr = (np.sqrt(5.0) - 1.0) / 2.0

    def f(uu):
        mm = evaluate(m, *path.pose(cb, uu), env)
        vals = np.stack([_family_min(mm, x) for x in FAMILIES], axis=1)
        return np.take_along_axis(vals, fam[:, None], 1)[:, 0]

    x1, x2 = c - gr * (c - a), a + gr * (c - a)
    f1, f2 = f(x1), f(x2)
    for _ in range(GOLDEN_STEPS):
        left = f1 < f2                               # minimum in [a, x2]
        c = np.where(left, x2, c)
        a = np.where(left, a, x1)
        nx1 = np.where(left, c - gr * (c - a), x2)
        nx2 = np.where(left, x1, a + gr * (c - a))
        fnew = f(np.where(left, nx1, nx2))
        f1, f2 = np.where(left, fnew, f2), np.where(left, f1, fnew)
        x1, x2 = nx1, nx2
    best = np.where(f1 < f2, x1, x2)
    return cb, best
