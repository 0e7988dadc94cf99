"""Feasibility checker throughput: poses checked per second on a 100,000-block program.

Baseline, measured in the same run: a per-pose Python loop of the same maths (the metrics of
``tiarapost.check.metrics.evaluate`` plus the two extra IK solutions of the λ_uu difference, one
pose at a time) on a subset of the same poses.

    /work/venv/bin/python benchmarks/check.py [--blocks 100000] [--baseline-poses 2000]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from tiarapost import kinematics as kin
from tiarapost.blocks import Block, Pose
from tiarapost.check import CheckOptions, check_program
from tiarapost.check.metrics import evaluate
from tiarapost.machine import load_machine


def raster_program(n_blocks: int, seg_mm: float = 2.0, z_mm: float = 2150.0):
    """A CAM-like 5-axis raster: seg_mm chords zig-zagging over ±300 mm, tool axis tilting ±8°."""
    k = np.arange(n_blocks + 1)
    per_row = int(600 / seg_mm)
    row, col = divmod(k, per_row)
    x = np.where(row % 2 == 0, col, per_row - col) * seg_mm - 300.0
    y = (row % 60) * 10.0 - 300.0
    th = np.radians(8.0) * np.sin(k / 500.0)
    G = np.c_[x, y, np.full_like(x, z_mm)]
    n = np.c_[np.sin(th), np.zeros_like(th), np.cos(th)]
    return [Block(index=i, line=i + 1, column=1, kind="linear",
                  start=Pose(tuple(G[i]), tuple(n[i])), end=Pose(tuple(G[i + 1]), tuple(n[i + 1])),
                  feed_mm_s=50.0) for i in range(n_blocks)]


def per_pose_loop(m, G, n, env, h_mm=1.0):
    """The same maths, one pose per call (the baseline)."""
    for i in range(len(G)):
        g, nn = G[i:i + 1], n[i:i + 1]
        evaluate(m, g, nn, env)
        kin.inverse(m, g + h_mm * np.array([[1.0, 0, 0]]), nn)
        kin.inverse(m, g - h_mm * np.array([[1.0, 0, 0]]), nn)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=100_000)
    ap.add_argument("--baseline-poses", type=int, default=2000)
    args = ap.parse_args()
    m = load_machine()
    t0 = time.perf_counter()
    blocks = raster_program(args.blocks)
    t_gen = time.perf_counter() - t0

    t0 = time.perf_counter()
    r = check_program(m, blocks)
    t_vec = time.perf_counter() - t0
    rate_vec = r.samples / t_vec

    tr = r.trace
    idx = np.linspace(0, len(tr.G) - 1, args.baseline_poses).astype(int)
    env = CheckOptions().envelope(m)
    t0 = time.perf_counter()
    per_pose_loop(m, tr.G[idx], tr.n[idx], env)
    t_loop = time.perf_counter() - t0
    rate_loop = len(idx) / t_loop

    print(f"program: {args.blocks} blocks (generated in {t_gen:.2f} s), feasible={r.feasible}, "
          f"{r.samples} poses checked, sampling bound {r.sample_bound_mm:.3g} mm")
    print(f"check_program (vectorized): {t_vec:.2f} s = {rate_vec:,.0f} poses/s "
          f"({args.blocks / t_vec:,.0f} blocks/s)")
    print(f"per-pose Python loop:       {t_loop:.2f} s for {len(idx)} poses = "
          f"{rate_loop:,.0f} poses/s")
    print(f"ratio vectorized / loop: {rate_vec / rate_loop:.1f}x "
          "(the vectorized figure includes resampling, refinement, dynamics and the report)")


if __name__ == "__main__":
    main()
