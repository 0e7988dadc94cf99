"""Helpers for the cartesian-mode tests: real machine, block builders, limit checks."""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from tiarapost.blocks import Block, Pose
from tiarapost.interp.base import InterpLimits
from tiarapost.kinematics import inverse
from tiarapost.machine import load_machine
from tiarapost.samples import SampleChunk

#: relative slack on |j|, |a|, |v| when re-differentiating emitted positions (round-off)
LIMIT_TOL_REL = 1e-6
#: FK round-off allowance on top of the path tolerance, mm
FK_EPS_MM = 1e-7
#: the path pieces' fields compared across batch sizes
PIECE_FIELDS = ("length", "ctrl", "block", "feed", "stop_after", "is_blend")


@lru_cache(maxsize=1)
def machine():
    return load_machine()


def limits() -> InterpLimits:
    return InterpLimits.from_machine(machine().config)


def polyline(points, feed, blend="blended", tol=0.0, normals=None, kind="linear", first=0):
    """Blocks along ``points`` (K, 3) with tool axes ``normals`` (K, 3) (default +Z)."""
    pts = np.asarray(points, dtype=float)
    ns = np.tile([0.0, 0.0, 1.0], (len(pts), 1)) if normals is None else np.asarray(normals, float)
    return [Block(index=first + i, line=first + i + 1, column=1, kind=kind,
                  start=Pose(tuple(pts[i]), tuple(ns[i])), end=Pose(tuple(pts[i + 1]),
                                                                  tuple(ns[i + 1])),
                  feed_mm_s=float(feed), blend=blend, tolerance_mm=float(tol))
            for i in range(len(pts) - 1)]


def concat(chunks) -> dict:
    chunks = list(chunks)
    out = {f: np.concatenate([getattr(c, f) for c in chunks])
           for f in ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")}
    k = np.concatenate([c.k0 + np.arange(len(c)) for c in chunks])
    out["k"] = k
    out["chunks"] = chunks
    return out


def check_limits(s: dict, lim: InterpLimits) -> tuple[float, float, float]:
    """Differentiate the emitted positions at T_s and assert |j|, |a|, |v| ≤ limits.

    Returns the peak ratios (j/J, a/A, v/V).
    """
    T = lim.sample_period_s
    assert np.array_equal(s["k"], np.arange(len(s["k"]))), "sample indices not contiguous"
    q = s["position"]
    q = np.concatenate([q[:1], q[:1], q, q[-1:], q[-1:]])       # at rest before and after
    v = (q[3:-1] - q[1:-3]) / (2 * T)
    a = (q[3:-1] - 2 * q[2:-2] + q[1:-3]) / T**2
    j = (q[4:] - 2 * q[3:-1] + 2 * q[1:-3] - q[:-4]) / (2 * T**3)
    rv = np.max(np.abs(v)) / lim.vel_mm_s
    ra = np.max(np.abs(a)) / lim.accel_mm_s2
    rj = np.max(np.abs(j)) / lim.jerk_mm_s3
    assert rv <= 1 + LIMIT_TOL_REL and ra <= 1 + LIMIT_TOL_REL and rj <= 1 + LIMIT_TOL_REL, \
        (rj, ra, rv)
    np.testing.assert_allclose(s["velocity"], v, rtol=0, atol=1e-6 * lim.vel_mm_s)
    return rj, ra, rv


def tip_speed(s: dict, T: float) -> np.ndarray:
    """Commanded tool-tip speed between consecutive samples (mm/s), (N−1,)."""
    return np.linalg.norm(np.diff(s["G"], axis=0), axis=1) / T


def joint_linear_chunks(blocks, samples_per_block: int = 2000):
    """Thesis-style joint-linear motion between the IK of block ends (geometry only).

    The FK path of a straight joint-space move does not depend on the timing law (all slides share
    the normalised progress), so a uniform progress is enough to measure the bowing.
    """
    m = machine()
    for b in blocks:
        G0, n0 = b.start.arrays()
        G1, n1 = b.end.arrays()
        q = inverse(m, np.array([G0, G1]), np.array([n0, n1])).slides
        u = np.linspace(0.0, 1.0, samples_per_block)[:, None]
        P = q[0] + u * (q[1] - q[0])
        z = np.zeros_like(P)
        N = samples_per_block
        yield SampleChunk(0, P, z, z, z, np.full(N, b.index, np.int32),
                          np.full(N, b.line, np.int32), G0 + u * (G1 - G0),
                          np.broadcast_to(n0, (N, 3)).copy())


def fk_deviation(s: dict, blocks, reach: int = 2) -> np.ndarray:
    """FK of every emitted sample: distance (mm, (N,)) of the tool tip to the nearest programmed
    segment among the sample's own block and ``reach`` blocks either side."""
    from tiarapost.kinematics import forward

    fk = forward(machine(), s["position"], s["G"], s["n"]).G
    idx = {b.index: i for i, b in enumerate(blocks)}
    A = np.array([b.start.G for b in blocks], float)
    B = np.array([b.end.G for b in blocks], float)
    own = np.array([idx.get(int(b), 0) for b in s["block"]])
    best = np.full(len(fk), np.inf)
    for o in range(-reach, reach + 1):
        k = np.clip(own + o, 0, len(blocks) - 1)
        ab = B[k] - A[k]
        l2 = np.maximum(np.einsum("nd,nd->n", ab, ab), 1e-300)
        t = np.clip(np.einsum("nd,nd->n", fk - A[k], ab) / l2, 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(fk - A[k] - t[:, None] * ab, axis=1))
    return best


def pieces_of_any_batch(blocks, batches, fields=PIECE_FIELDS, **kw):
    """The whole-program path pieces (``build_pieces(blocks, 0.001, **kw)``), asserting that
    building them in batches of each size in ``batches`` gives the same ``fields``."""
    from tiarapost.interp.path import build_pieces
    from tiarapost.interp.pieces import PieceArrays

    ref = PieceArrays.concat(list(build_pieces(blocks, 0.001, batch=len(blocks), **kw)))
    for batch in batches:
        got = PieceArrays.concat(list(build_pieces(blocks, 0.001, batch=batch, **kw)))
        for f in fields:
            np.testing.assert_allclose(getattr(got, f), getattr(ref, f), rtol=0, atol=1e-9,
                                       err_msg=f"{f}, batch {batch}")
    return ref


def assert_follows_path(blocks, tol: float) -> dict:
    """Cartesian samples of ``blocks``: every slide within its limits, FK of every sample
    within ``tol`` (+ round-off) of the programmed path, the last pose reached, rest at both
    ends. Returns the samples."""
    from tiarapost.interp.cartesian import CartesianInterpolator

    s = concat(CartesianInterpolator(machine(), limits()).generate(blocks))
    check_limits(s, limits())
    dev = fk_deviation(s, blocks)
    assert dev.max() <= tol + FK_EPS_MM, (dev.max(), int(np.argmax(dev)))
    np.testing.assert_allclose(s["G"][-1], blocks[-1].end.G, atol=1e-9)
    assert np.all(s["velocity"][0] == 0.0) and np.all(s["velocity"][-1] == 0.0)
    return s
