"""Commanded path deviation, both modes: forward kinematics of *every* emitted setpoint vs the
program, measured as the samples stream past (bounded memory).

The programmed path is the polyline of the blocks' tool-tip moves (frame B, mm). A sample
attributed to block ``b`` is compared with the segments of ``b`` and of its neighbouring motion
blocks (cartesian corner blends and joint-mode blends cross block boundaries); the distance to
the nearest of these is ≥ the distance to the whole polyline, so the reported maximum is an
upper bound of the true one, never below it.

Forward kinematics (eq 6.2) starts from the sample's commanded pose. First the six leg-length
residuals of the commanded pose are evaluated for the whole chunk, axis-major like the IK hot
path (≈ 0.2 µs a sample). Where every residual is ≤ :data:`FK_EXACT_MM` the commanded pose *is*
the forward-kinematics solution of the slides to that residual (cartesian mode, whose slides are
the IK of the commanded pose: residuals ≈ 1e-12 mm); a Newton step from it would move the tool
tip by ≈ ‖J⁻¹‖·1e-9 mm, far below any tolerance. Every other sample (joint mode, whose slides
bow away from the commanded straight line) is solved by a vectorised Newton from there until its
residual is ≤ ``FK_EXACT_MM`` too (3 steps from mm away), and any that does not get there by
the damped Newton of :func:`tiarapost.kinematics.forward`. See docs/interpolation_cartesian.md §3.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..blocks import Block
from ..samples import SampleChunk

#: FK evaluated in batches of this many samples (bounded memory)
FK_BATCH = 65536
#: leg-length residual (mm) of the commanded pose under which it is taken as the FK solution
FK_EXACT_MM = 1e-9
#: undamped Newton steps tried from the commanded pose before the damped solver
FK_NEWTON_ITER = 4
#: a tip this close (mm) to its own block's segment is not compared with the neighbours' (its
#: distance to the polyline is at most this much smaller than reported)
ON_SEGMENT_MM = 1e-9


@dataclass(frozen=True)
class DeviationReport:
    """Tool-tip deviation of emitted setpoints from the programmed path.

    Attributes
    ----------
    max_mm : float
        Largest distance from FK(setpoint) to the programmed polyline (mm) over the samples
        measured.
    at_block, at_line : int
        Block index and program line where it occurs (−1 if there are no samples).
    at_sample : int
        Stream index of that sample (``k0`` of its chunk + position; for an array source, its
        row).
    per_block_max : ndarray (B,)
        Largest deviation of the samples attributed to each input block (NaN if none), in the
        order of the ``blocks`` argument.
    fk_unconverged : int
        Samples whose forward kinematics did not converge (counted, excluded).
    samples : int
        Samples measured.
    newton_samples : int
        Samples whose commanded pose was not an FK solution (residual > ``FK_EXACT_MM``) and
        were solved by Newton.
    """

    max_mm: float
    at_block: int
    at_line: int
    at_sample: int
    per_block_max: np.ndarray
    fk_unconverged: int
    samples: int
    newton_samples: int = 0

    def to_dict(self, sample_period_s: float | None = None) -> dict:
        """JSON-ready summary (``time_s`` of the sample if ``sample_period_s`` is given)."""
        k = self.at_sample
        out = {"max_mm": float(self.max_mm), "block": int(self.at_block),
               "line": int(self.at_line), "sample": int(k),
               "fk_unconverged": int(self.fk_unconverged), "samples_measured": int(self.samples),
               "fk_newton_samples": int(self.newton_samples),
               "per_block_max_mm": [None if not np.isfinite(x) else float(x)
                                    for x in self.per_block_max]}
        if sample_period_s is not None and k >= 0:
            out["time_s"] = float(k * sample_period_s)
        return out


def _commanded_rotation(n: np.ndarray) -> list:
    """Eq 3.20's rotation of unit tool axes n (N, 3) as a 3 × 3 nested list of (N,) arrays."""
    from ..machine.chain import Z_ANTIPODE_MIN

    zx, zy = n[:, 0], n[:, 1]
    zz = np.maximum(n[:, 2], -1.0 + Z_ANTIPODE_MIN)
    k = 1.0 / (1.0 + zz)
    return [[zy * zy * k + zz, -zx * zy * k, zx], [-zx * zy * k, zx * zx * k + zz, zy],
            [-zx, -zy, zz]]


def _legs(machine, R, g, S):
    """Platform joints relative to the platform centre r = R·P_G and the leg vectors
    d = G + r − S, each three (6, N) coordinate arrays."""
    P = machine.P_G.T[:, :, None]
    r = [R[a][0] * P[0] + R[a][1] * P[1] + R[a][2] * P[2] for a in range(3)]
    return r, [g[a] + r[a] - S[a] for a in range(3)]


def _slide_joints(machine, slides: np.ndarray) -> list:
    """S_i = F_l,i + λ_i U_i (eq 3.30) as three (6, N) coordinate arrays."""
    lam = slides.T
    return [machine.F_l.T[a][:, None] + lam * machine.U.T[a][:, None] for a in range(3)]


def leg_residual_mm(machine, slides: np.ndarray, G: np.ndarray, n: np.ndarray) -> np.ndarray:
    """max_i | |P_i(G, n) − S_i(λ)| − L_i | (N,): how far the pose (G, n) with eq 3.20's
    orientation is from being the forward kinematics of ``slides``. ``n`` must be unit vectors
    (a non-unit n only makes the residual larger). Axis-major like the IK hot path."""
    from ..kinematics import _fp

    x, y, z = _fp(machine, G, n)                                # FP = P − F_l, (6, N) each
    lam = slides.T
    U = machine.U.T[:, :, None]
    x = x - lam * U[0]
    y = y - lam * U[1]
    z = z - lam * U[2]
    f = np.sqrt(x * x + y * y + z * z) - machine.L[:, None]
    return np.max(np.abs(f), axis=0)


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x of A x = b for symmetric positive definite A (m, m, N) and b (m, N), vectorised over
    N (Cholesky; A is overwritten)."""
    m = A.shape[0]
    for k in range(m):
        A[k, k] = np.sqrt(A[k, k])
        A[k + 1:, k] /= A[k, k]
        A[k + 1:, k + 1:] -= A[k + 1:, k][:, None] * A[k + 1:, k][None, :]
    y = b.copy()
    for k in range(m):
        if k:
            y[k] -= np.einsum("jn,jn->n", A[k, :k], y[:k])
        y[k] /= A[k, k]
    for k in range(m - 1, -1, -1):
        if k < m - 1:
            y[k] -= np.einsum("jn,jn->n", A[k + 1:, k], y[k + 1:])
        y[k] /= A[k, k]
    return y


def _newton_tip(machine, slides, G, n):
    """Undamped Newton on eq 6.2 from the commanded pose, axis-major, up to
    ``FK_NEWTON_ITER`` steps (fewer once every residual is ≤ ``FK_EXACT_MM``): the tool tip
    (N, 3) and the final leg residual (N,). Unknowns G and R (R ← exp([δω]) R); the 6 × 6 step
    is solved through the normal equations by a vectorised Cholesky (no per-sample LAPACK
    call). Samples left above ``FK_EXACT_MM`` go to the damped :func:`kinematics.forward`."""
    R = _commanded_rotation(n)
    g = [G[:, 0], G[:, 1], G[:, 2]]
    S = _slide_joints(machine, slides)
    L = machine.L[:, None]
    for it in range(FK_NEWTON_ITER + 1):
        r, d = _legs(machine, R, g, S)
        ln = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        f = ln - L
        res = np.max(np.abs(f), axis=0)
        if it == FK_NEWTON_ITER or not np.any(res > FK_EXACT_MM):
            break
        # the step in float32: it only needs a few digits (the next residual, in float64,
        # is the certificate), and the 6 × 6 algebra is memory-bound
        inv = (1.0 / ln).astype(np.float32)
        u = [d[a].astype(np.float32) * inv for a in range(3)]
        r = [x.astype(np.float32) for x in r]
        Jt = np.stack([u[0], u[1], u[2], r[1] * u[2] - r[2] * u[1], r[2] * u[0] - r[0] * u[2],
                       r[0] * u[1] - r[1] * u[0]])               # (unknown, leg, N): Jᵀ
        JtJ = np.empty((6, 6, Jt.shape[2]), dtype=np.float32)
        for a in range(6):                              # symmetric: 21 of the 36 products
            for b in range(a, 6):
                JtJ[a, b] = JtJ[b, a] = np.einsum("in,in->n", Jt[a], Jt[b])
        step = _spd_solve(JtJ, -np.einsum("ain,in->an", Jt, f.astype(np.float32)))
        step = step.astype(float)
        g = [g[a] + step[a] for a in range(3)]
        wx, wy, wz = step[3], step[4], step[5]
        th2 = wx * wx + wy * wy + wz * wz
        th = np.sqrt(th2)
        small = th < 1e-4
        s = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / np.where(small, 1.0, th))
        c = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
        E = [[1 - c * (wy * wy + wz * wz), -s * wz + c * wx * wy, s * wy + c * wx * wz],
             [s * wz + c * wx * wy, 1 - c * (wx * wx + wz * wz), -s * wx + c * wy * wz],
             [-s * wy + c * wx * wz, s * wx + c * wy * wz, 1 - c * (wx * wx + wy * wy)]]
        R = [[E[a][0] * R[0][b] + E[a][1] * R[1][b] + E[a][2] * R[2][b] for b in range(3)]
             for a in range(3)]
    return np.stack(g, axis=1), res


def _segment_distance(P: np.ndarray, A: np.ndarray, AB: np.ndarray,
                      inv_L2: np.ndarray) -> np.ndarray:
    """Distance of points P (N, 3) to segments A + t·AB, t ∈ [0, 1] (inv_L2 = 1/|AB|², 0 for a
    point)."""
    AP = P - A
    t = np.clip(np.einsum("ni,ni->n", AP, AB) * inv_L2, 0.0, 1.0)
    R = AP - t[:, None] * AB
    return np.sqrt(np.einsum("ni,ni->n", R, R))


class DeviationMeter:
    """Streaming FK deviation: :meth:`add` every chunk as it goes to the writer, then
    :meth:`report`. Memory: a few arrays per block, nothing per sample beyond one chunk.

    ``stored`` maps slide positions (N, 6) to the values the stream stores (its quantisation),
    so that the deviation is that of what the machine will be sent.
    """

    def __init__(self, machine, blocks: Iterable[Block], stored=None):
        self.machine = machine
        self.stored = stored
        blocks = list(blocks)
        B = self.B = len(blocks)
        A0 = np.array([b.start.G for b in blocks], dtype=float).reshape(B, 3)
        A1 = np.array([b.end.G for b in blocks], dtype=float).reshape(B, 3)
        self.A0, self.AB = A0, A1 - A0
        L2 = np.einsum("ni,ni->n", self.AB, self.AB)
        self.inv_L2 = np.where(L2 > 0, 1.0 / np.where(L2 > 0, L2, 1.0), 0.0)
        motion = np.array([b.kind != "dwell" for b in blocks], dtype=bool)
        pos = np.arange(B)
        if B:
            prev_m = np.r_[-1, np.maximum.accumulate(np.where(motion, pos, -1))[:-1]]
            nxt_m = np.r_[np.minimum.accumulate(np.where(motion, pos, B)[::-1])[::-1][1:], B]
            self.prev_m = np.where(prev_m < 0, pos, prev_m)
            self.nxt_m = np.where(nxt_m >= B, pos, nxt_m)
        else:
            self.prev_m = self.nxt_m = pos
        self.index = np.array([b.index for b in blocks], dtype=np.int64)
        self.order = np.argsort(self.index, kind="stable")
        self.sorted_index = self.index[self.order]
        self.lines = np.array([b.line for b in blocks], dtype=np.int64)
        self.per = np.full(B, np.nan)
        self.best, self.at = -1.0, (-1, -1, -1)
        self.bad = self.count = self.newton = 0

    def add(self, position: np.ndarray, G: np.ndarray, n: np.ndarray, block: np.ndarray,
            k0: int = 0, step: int = 1) -> None:
        """Measure samples: slides (N, 6), commanded pose G, n (N, 3), block index (N,); sample
        ``i`` is stream sample ``k0 + i·step``."""
        if not self.B or not len(position):
            return
        for i in range(0, len(position), FK_BATCH):
            s = slice(i, i + FK_BATCH)
            self._add(position[s], G[s], n[s], block[s], k0 + i * step, step)

    def add_chunk(self, chunk: SampleChunk, stride: int = 1) -> None:
        s = slice(None, None, max(1, int(stride)))
        self.add(chunk.position[s], chunk.G[s], chunk.n[s], chunk.block[s], chunk.k0, s.step)

    def _fk_tip(self, P, G, n):
        """FK tool tip (N, 3) and converged flags: the commanded pose where it is an FK solution
        to ``FK_EXACT_MM``, else the vectorised Newton from it, else the damped one."""
        from ..kinematics import forward

        P = np.asarray(P, dtype=float)
        if self.stored is not None:
            P = self.stored(P)
        G = G0 = np.asarray(G, dtype=float)
        n = np.asarray(n, dtype=float)
        if self.stored is None:
            with np.errstate(invalid="ignore", over="ignore"):
                res = leg_residual_mm(self.machine, P, G, n)
            far = np.flatnonzero(~(res <= FK_EXACT_MM))     # NaN too
        else:       # stored (quantised) slides are never exactly the IK of the commanded pose
            far = np.arange(len(P))
        ok = np.ones(len(P), dtype=bool)
        if far.size:
            self.newton += int(far.size)
            G = G.copy()
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                G[far], res_far = _newton_tip(self.machine, P[far], G[far], n[far])
            hard = far[~(res_far <= FK_EXACT_MM)]
            if hard.size:                       # damped Newton from the commanded pose
                fk = forward(self.machine, P[hard], G0[hard], n[hard])
                G[hard] = fk.G
                ok[hard] = fk.converged
        return G, ok

    def _add(self, P, G, n, blk, k0, step) -> None:
        tip, ok = self._fk_tip(P, G, n)
        self.bad += int(np.sum(~ok))
        self.count += len(P)
        j = np.clip(np.searchsorted(self.sorted_index, blk), 0, self.B - 1)
        bi = self.order[j]
        d = _segment_distance(tip, self.A0[bi], self.AB[bi], self.inv_L2[bi])
        near = np.flatnonzero(d > ON_SEGMENT_MM)        # blends, bowing: try the neighbours
        if near.size:
            b, t = bi[near], tip[near]
            for c in (self.prev_m[b], self.nxt_m[b]):
                d[near] = np.minimum(d[near], _segment_distance(t, self.A0[c], self.AB[c],
                                                                self.inv_L2[c]))
        d = np.where(ok, d, 0.0)
        # per-block maxima over runs of equal block (samples arrive in block order)
        start = np.flatnonzero(np.r_[True, bi[1:] != bi[:-1]])
        np.fmax.at(self.per, bi[start], np.maximum.reduceat(d, start))
        i = int(np.argmax(d))
        if d[i] > self.best:
            self.best = float(d[i])
            self.at = (int(self.index[bi[i]]), int(self.lines[bi[i]]), int(k0 + i * step))

    def report(self) -> DeviationReport:
        return DeviationReport(max(self.best, 0.0), self.at[0], self.at[1], self.at[2],
                               self.per.copy(), self.bad, self.count, self.newton)


def path_deviation(machine, source: Iterable[SampleChunk] | np.ndarray, blocks: list[Block],
                   stride: int = 1, *, sample_block: np.ndarray | None = None,
                   commanded_G: np.ndarray | None = None,
                   commanded_n: np.ndarray | None = None) -> DeviationReport:
    """Measure how far FK of emitted slide setpoints lies from the programmed path.

    Parameters
    ----------
    machine : Machine
    source : iterable of SampleChunk, or ndarray (N, 6)
        The emitted samples; with an array of slide positions also give ``sample_block`` (N,)
        and the commanded pose ``commanded_G``, ``commanded_n`` (N, 3) (FK warm start).
    blocks : sequence of Block
        The program's blocks, as given to the interpolator.
    stride : int
        Measure every ``stride``-th sample (1 = all; the compiler measures all).
    """
    meter = DeviationMeter(machine, blocks)
    step = max(1, int(stride))
    if isinstance(source, np.ndarray) or (isinstance(source, (list, tuple)) and source
                                          and not isinstance(source[0], SampleChunk)):
        s = slice(None, None, step)
        meter.add(np.asarray(source, dtype=float).reshape(-1, 6)[s],
                  np.asarray(commanded_G, dtype=float)[s], np.asarray(commanded_n, dtype=float)[s],
                  np.asarray(sample_block)[s], 0, step)
    else:
        for ch in source:
            meter.add_chunk(ch, step)
    return meter.report()
