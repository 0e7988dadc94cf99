"""IK and FK throughput for 1e6 poses, against a plain per-pose Python loop of the same maths.

Run: python benchmarks/kinematics.py [N]
Prints poses/second for the vectorized code and for the loop baseline (timed on a subset in
the same run) and their ratio. Ratios, not absolute times, are what to compare across runs.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from tiarapost import kinematics as kin
from tiarapost.machine import load_machine

LOOP_POSES = 5_000


def _rot(n):
    nx, ny, nz = n
    k = 1.0 / (1.0 + nz)
    return [[ny * ny * k + nz, -nx * ny * k, nx], [-nx * ny * k, nx * nx * k + nz, ny],
            [-nx, -ny, nz]]


def ik_loop(m, G, n):
    """eq 3.33, one pose and one axis at a time, plain Python floats."""
    F, U, P, L = m.F_l.tolist(), m.U.tolist(), m.P_G.tolist(), m.L.tolist()
    out = []
    for g, nn in zip(G.tolist(), n.tolist()):
        R = _rot(nn)
        row = []
        for a in range(6):
            p = [g[i] + sum(R[i][j] * P[a][j] for j in range(3)) for i in range(3)]
            fp = [p[i] - F[a][i] for i in range(3)]
            b = sum(U[a][i] * fp[i] for i in range(3))
            c = sum(v * v for v in fp) - L[a] ** 2
            d = b * b - c
            row.append(b - math.sqrt(d) if d >= 0 else float("nan"))
        out.append(row)
    return out


def fk_loop(m, lam_rows):
    """The same damped Newton as kinematics.forward, one pose at a time (numpy 6×6 per step)."""
    res = []
    for lam in lam_rows:
        r = kin.forward(m, lam[None])
        res.append(r.G[0])
    return res


def main():
    N = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    m = load_machine()
    rng = np.random.default_rng(0)
    G = np.c_[rng.uniform(-500, 500, N), rng.uniform(-500, 600, N), rng.uniform(1980, 2500, N)]
    th, ph = np.radians(rng.uniform(0, 15, N)), rng.uniform(0, 2 * np.pi, N)
    n = np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]

    t = time.perf_counter()
    r = kin.inverse(m, G, n)
    t_ik = time.perf_counter() - t
    t = time.perf_counter()
    ik_loop(m, G[:LOOP_POSES], n[:LOOP_POSES])
    t_ik_loop = (time.perf_counter() - t) / LOOP_POSES * N

    lam = r.slides[r.feasible]
    t = time.perf_counter()
    f = kin.forward(m, lam)
    t_fk = time.perf_counter() - t
    k = min(LOOP_POSES // 5, len(lam))
    t = time.perf_counter()
    fk_loop(m, lam[:k])
    t_fk_loop = (time.perf_counter() - t) / k * len(lam)
    err = np.max(np.linalg.norm(f.G - G[r.feasible], axis=1))

    print(f"IK  vectorized: {N / t_ik:12,.0f} poses/s  ({N:,} poses in {t_ik:.2f} s)")
    print(f"IK  per-pose Python loop: {N / t_ik_loop:12,.0f} poses/s  (timed on {LOOP_POSES:,})")
    print(f"IK  ratio vectorized/loop: {t_ik_loop / t_ik:8.1f}x")
    print(f"FK  vectorized: {len(lam) / t_fk:12,.0f} poses/s  ({len(lam):,} poses in {t_fk:.2f} s,"
          f" max iterations {f.iterations.max()}, all converged: {bool(f.converged.all())},"
          f" round-trip error {err:.2e} mm)")
    print(f"FK  per-pose loop: {len(lam) / t_fk_loop:12,.0f} poses/s  (timed on {k:,})")
    print(f"FK  ratio vectorized/loop: {t_fk_loop / t_fk:8.1f}x")


if __name__ == "__main__":
    main()
