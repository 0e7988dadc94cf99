"""Helpers for the interpolator tests: thesis limits, fake inverse kinematics, block builders."""
from __future__ import annotations

import numpy as np


from tiarapost.blocks import Block, Pose
from tiarapost.interp import InterpLimits

#: §5.2.4 limits, T_s = 0.3 ms, BLU = 20 mm / 8192
THESIS = InterpLimits(jerk_mm_s3=400000.0, accel_mm_s2=10000.0, vel_mm_s=600.0,
                      sample_period_s=0.0003, blu_mm=20.0 / 8192)

#: fake IK: a fixed linear map G -> slides chosen with the Tiara's sign pattern for −Y motion
#: (axes 0–3 move negative, 4–5 positive, §5.6.2) and row norms < 0.55 so that the 235 mm/s
#: corners of the rectangle stay on the triangular-acceleration branch (Δv ≤ a²/J = 250 mm/s)
M_FAKE = 0.8 * np.array([[0.45, 0.40, -0.2],
                         [-0.45, 0.40, -0.2],
                         [0.50, 0.35, -0.2],
                         [-0.50, 0.35, -0.2],
                         [0.25, -0.55, -0.2],
                         [-0.25, -0.55, -0.2]])
N_GAIN_MM = 50.0  # slide mm per unit of tool-axis change (reorientation)


def fake_ik(G: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Linear fake inverse kinematics ``(N,3), (N,3) -> (N,6)``, mm from home."""
    dG = np.asarray(G) - [0.0, 0.0, 2000.0]
    return dG @ M_FAKE.T + N_GAIN_MM * (np.asarray(n) - [0.0, 0.0, 1.0]) @ np.abs(M_FAKE).T


def nonlinear_ik(G: np.ndarray, n: np.ndarray) -> np.ndarray:
    """A smooth nonlinear fake: strut-like lengths from six base points, minus a home length."""
    base = np.array([[600.0 * np.cos(a), 600.0 * np.sin(a), 0.0]
                     for a in np.deg2rad([10, 110, 130, 230, 250, 350])])
    P = np.asarray(G)[:, None, :] + 200.0 * np.asarray(n)[:, None, :]
    return np.linalg.norm(P - base[None], axis=2) - 2100.0


def line(i: int, a, b, feed: float, blend: str = "exact", n0=(0, 0, 1), n1=None,
         kind: str = "linear") -> Block:
    return Block(index=i, line=i + 1, column=1, kind=kind, start=Pose(tuple(map(float, a)), tuple(n0)),
                 end=Pose(tuple(map(float, b)), tuple(n1 if n1 is not None else n0)),
                 feed_mm_s=float(feed), blend=blend)


def dwell(i: int, at, seconds: float) -> Block:
    p = Pose(tuple(map(float, at)))
    return Block(index=i, line=i + 1, column=1, kind="dwell", start=p, end=p, feed_mm_s=0.0,
                 dwell_s=float(seconds))


def collect(chunks):
    """Concatenate a chunk iterator into one dict of arrays (tests only: small programs)."""
    chunks = list(chunks)
    out = {f: np.concatenate([getattr(c, f) for c in chunks])
           for f in ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")}
    out["k0"] = [c.k0 for c in chunks]
    out["sizes"] = [len(c) for c in chunks]
    return out


