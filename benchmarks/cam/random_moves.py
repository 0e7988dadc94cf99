"""Random short moves (issue 12): why path-exact mode cannot reach 1.10 × joint mode on them.

Run: ``python benchmarks/cam/random_moves.py [--n 1000] [--seed 0] [--tol 0.01]``

The program: ``n`` G1 moves of 0.2–2 mm in random 3-D directions at F3000, G64 P``tol``, from
(0, 0, 2064) (written by :func:`random_moves`; not in the acceptance set, which is CAM paths).
It prints, in one run: cartesian (default) time; joint-mode time in G64 and in G61 (the
jerk-limited rest-to-rest optimum on the same moves) and joint mode's FK deviation of every
sample; the toppra bound (no jerk limit); and :func:`path_exact_estimate_s`, an *optimistic*
time for any planner that stays within P of the path (below).

**The estimate.** At a corner turning by θ the velocity component along
w = (t1 − t2)/|t1 − t2| must reverse, from +v sin(θ/2) to −v sin(θ/2): Δv = 2 v sin(θ/2). With
that coordinate's jerk limit J_w = J / |∂q/∂x · w|_∞ (the slides' J through the IK Jacobian
at the vertex) the reversal takes at least T = 2 √(Δv / J_w), and a symmetric reversal leaves
the straight line by Δv T / 8 along w, which must fit between the tube's outer edge (P beyond
the vertex) and its inner one (P / cos(θ/2) inside): Δv^{3/2} / (4 √J_w) ≤ P (1 + 1/cos(θ/2))
(generous: the two edges are not both usable). So v_corner ≤ Δv / (2 sin(θ/2)), and the corner
itself is taken to cost no time. Between corners each move is the 1-D time-optimal
jerk-limited profile (ruckig) from one corner speed to the next along the move, with the
slides' v, a, j limits mapped the same way and the feed. The estimate is optimistic (a real turn
takes ≈ 12 ms at a 90° corner, here none) and not a proof: the corner speed is that of a
symmetric reversal. The measured numbers are in docs/interpolation_cartesian.md §3d.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

Z0 = 2064.0


def random_moves(seed: int = 0, n: int = 1000, mode: str = "G64 P0.01") -> str:
    rng = np.random.default_rng(seed)
    p = np.array([0.0, 0.0, Z0])
    out = ["G21 G90 G94 G17", mode, f"G0 X0 Y0 Z{Z0:g}", f"G1 X0 Y0 Z{Z0:g} F3000"]
    for _ in range(n):
        d = rng.normal(size=3)
        p = p + d / np.linalg.norm(d) * rng.uniform(0.2, 2.0)
        out.append(f"X{p[0]:.4f} Y{p[1]:.4f} Z{p[2]:.4f}")
    return "\n".join(out + ["M2", ""])


def _slide_gain(machine, X: np.ndarray, u: np.ndarray, h_mm: float = 1e-3) -> np.ndarray:
    """|∂q/∂x · u|_∞ (N,) at tool tips X (N, 3), axis +Z, directions u (N, 3)."""
    from tiarapost.kinematics import inverse_slides

    n = np.tile([0.0, 0.0, 1.0], (len(X), 1))
    dq = inverse_slides(machine, X + h_mm * u, n) - inverse_slides(machine, X - h_mm * u, n)
    return np.max(np.abs(dq), axis=1) / (2 * h_mm)


def corner_speed_mm_s(theta: np.ndarray, tol_mm: float, jerk_w: np.ndarray) -> np.ndarray:
    """Upper estimate of the speed (mm/s) through corners turning ``theta`` (rad) within
    ``tol_mm`` under the jerk limit ``jerk_w`` (mm/s³) across the corner (module docstring)."""
    half = 0.5 * np.asarray(theta, float)
    room = tol_mm * (1.0 + 1.0 / np.maximum(np.cos(half), 1e-9))
    dv = (4.0 * np.sqrt(jerk_w) * room) ** (2.0 / 3.0)
    return dv / np.maximum(2.0 * np.sin(half), 1e-12)


def path_exact_estimate_s(machine, blocks, tol_mm: float) -> float:
    """Optimistic program time (s) of any motion within ``tol_mm`` of the moves ``blocks``
    (module docstring): corners at :func:`corner_speed_mm_s` at no cost, moves 1-D
    time-optimal (ruckig) between them, rest at both ends."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    mv = [b for b in blocks if b.kind == "linear"]
    A = np.array([b.start.G for b in mv])
    B = np.array([b.end.G for b in mv])
    L = np.linalg.norm(B - A, axis=1)
    keep = L > 1e-9
    A, B, L = A[keep], B[keep], L[keep]
    F = np.array([b.feed_mm_s for b in mv])[keep]
    u = (B - A) / L[:, None]
    dyn = machine.dynamics
    g = _slide_gain(machine, 0.5 * (A + B), u)
    cos_t = np.clip(np.einsum("ni,ni->n", u[:-1], u[1:]), -1.0, 1.0)
    theta = np.arccos(cos_t)
    w = u[:-1] - u[1:]
    w = w / np.maximum(np.linalg.norm(w, axis=1), 1e-12)[:, None]
    gw = _slide_gain(machine, B[:-1], w)
    vc = np.minimum.reduce([corner_speed_mm_s(theta, tol_mm, dyn.jerk_mm_s3 / gw),
                            F[:-1], F[1:], dyn.vel_mm_s / g[:-1], dyn.vel_mm_s / g[1:]])
    vc = np.r_[0.0, vc, 0.0]
    otg, total = Ruckig(1), 0.0
    for i in range(len(L)):
        inp = InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [vc[i]], [0.0]
        inp.target_position, inp.target_velocity, inp.target_acceleration = \
            [L[i]], [vc[i + 1]], [0.0]
        inp.max_velocity = [min(F[i], dyn.vel_mm_s / g[i])]
        inp.max_acceleration = [dyn.accel_mm_s2 / g[i]]
        inp.max_jerk = [dyn.jerk_mm_s3 / g[i]]
        tr = Trajectory(1)
        if otg.calculate(inp, tr) not in (Result.Working, Result.Finished):
            raise RuntimeError(f"ruckig failed on move {i}")
        total += tr.duration
    return total


def main() -> None:
    from tiarapost.gcode import GcodeSettings, parse_program
    from tiarapost.interp import CartesianInterpolator, InterpLimits, JointInterpolator
    from tiarapost.interp.bound import lower_bound_s
    from tiarapost.interp.deviation import path_deviation
    from tiarapost.kinematics import inverse
    from tiarapost.machine import load_machine

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tol", type=float, default=0.01)
    args = ap.parse_args()
    m = load_machine()
    lim = InterpLimits.from_machine(m.config)
    st = GcodeSettings.from_machine(m.config)

    def blocks(mode):
        return list(parse_program(random_moves(args.seed, args.n, mode), st, name="r").blocks)

    def joint(bl):
        ji = JointInterpolator(lambda G, n: inverse(m, G, n).slides, lim)
        return ji, list(ji.generate(bl))

    g64 = blocks(f"G64 P{args.tol:g}")
    t0 = time.perf_counter()
    ci = CartesianInterpolator(m, lim)
    cc = list(ci.generate(g64))
    wall = time.perf_counter() - t0
    ji, cj = joint(g64)
    j61, _ = joint(blocks("G61"))
    dev_j = path_deviation(m, cj, g64).max_mm
    dev_c = path_deviation(m, cc, g64).max_mm
    tb = lower_bound_s(m, g64, lim, m.program.path_tolerance_mm)
    est = path_exact_estimate_s(m, g64, args.tol)
    tc, tj = ci.summary.duration_s, ji.summary.duration_s
    print(f"{args.n} random moves 0.2-2 mm, F3000, G64 P{args.tol:g} (seed {args.seed})")
    print(f"  cartesian (default)          {tc:8.2f} s  = {tc / tj:.2f} x joint G64, "
          f"{tc / tb:.2f} x toppra bound; deviation {dev_c:.4f} mm; generate {tc / wall:.0f}x RT")
    print(f"  joint G64                    {tj:8.2f} s  deviation {dev_j:.3f} mm "
          f"({dev_j / args.tol:.0f} x P)")
    print(f"  joint G61 (stop at every corner, jerk-limited optimum) {j61.summary.duration_s:8.2f} s")
    print(f"  toppra bound (no jerk)       {tb:8.2f} s")
    print(f"  path-exact estimate within P {est:8.2f} s  = {est / tj:.2f} x joint G64 "
          f"(optimistic: 1.10 x joint G64 = {1.1 * tj:.2f} s)")


if __name__ == "__main__":
    main()
