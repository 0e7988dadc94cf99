"""Cartesian mode on hypothesis-generated CAM-like chains: short blocks sampling a smooth
curve (random chord lengths, a sharp corner or two, slowly tilting tool axis) — the smoothed
path stays within P of the programmed blocks under FK of every sample, every slide within its
J, a, v, and the program ends at its last pose."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from cartesian_helpers import assert_follows_path, limits, pieces_of_any_batch, polyline


@st.composite
def chain(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(8, 120))
    step = draw(st.sampled_from([0.2, 0.5, 1.0, 3.0]))
    h = step * rng.uniform(0.5, 1.5, n)
    s = np.r_[0.0, np.cumsum(h)]
    amp = draw(st.floats(0.0, 10.0))
    period = draw(st.floats(10.0, 200.0))
    heading = rng.uniform(0, 2 * np.pi)
    x = s * np.cos(heading) - 50.0
    y = s * np.sin(heading) + amp * np.sin(2 * np.pi * s / period)
    z = 2064.0 + amp * np.cos(2 * np.pi * s / period) * draw(st.sampled_from([0.0, 1.0]))
    pts = np.c_[x, y, z]
    if draw(st.booleans()):                               # a sharp corner somewhere
        k = int(rng.integers(1, n))
        pts[k:, 1] += (pts[k:, 0] - pts[k, 0]) * 0.8
    tilt = np.radians(draw(st.floats(0.0, 0.1))) * np.arange(n + 1)
    tilt = np.clip(tilt, 0.0, np.radians(10.0))
    normals = np.c_[np.sin(tilt), np.zeros_like(tilt), np.cos(tilt)]
    feed = draw(st.sampled_from([20.0, 50.0, 150.0, 300.0]))
    tol = draw(st.sampled_from([0.001, 0.01, 0.05]))
    return polyline(pts, feed, tol=tol, normals=normals), tol


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chain())
def test_smoothed_chains_within_tolerance_and_limits(case):
    blocks, tol = case
    assert_follows_path(blocks, tol)


@st.composite
def cam_chain(draw):
    """A CAM chord chain as 3D_Chips has them: vertices rounded to 1 µm, chords of 0.1–1.5 mm
    with chords of a few µm among them, a row-end turn, G64 P0.01 or P0.1."""
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    n = draw(st.integers(20, 90))
    h = rng.uniform(0.1, 1.5, n)
    tiny = rng.random(n) < 0.15
    h[tiny] = rng.uniform(0.004, 0.03, int(tiny.sum()))
    s = np.r_[0.0, np.cumsum(h)]
    R = draw(st.floats(3.0, 20.0))
    pts = np.c_[R * np.sin(s / R) - 40.0, 10.0 * np.ones_like(s), 2064.0 + R * np.cos(s / R)]
    if draw(st.booleans()):                               # a row end: a 90° turn
        k = int(rng.integers(2, n - 2))
        pts[k:, 1] += pts[k:, 0] - pts[k, 0]
        pts[k:, 0] = pts[k, 0]
    pts = np.round(pts, 3)
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 0.0]
    tol = draw(st.sampled_from([0.01, 0.1]))
    return polyline(pts[keep], 75.0, tol=tol), tol


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cam_chain())
def test_cam_chords_relocated_within_tolerance_and_batches(case):
    """Tiny chords collapse and chain vertices move (path.py, smooth.relocate_vertices): the
    pieces do not depend on the batch size, FK of every sample stays within P of the
    programmed chords, every slide within its limits."""
    blocks, tol = case
    pieces_of_any_batch(blocks, (1, 3, 7), limits=limits())
    assert_follows_path(blocks, tol)


def test_relocation_moves_vertices_and_collapses_tiny_chords():
    """On a rounded chord chain with µm chords at P0.1 the vertices move (≤ 0.3 P) and the
    tiny chords get no piece of their own."""
    from tiarapost.interp.path import build_pieces
    from tiarapost.interp.pieces import PieceArrays
    from tiarapost.interp.smooth import RELOC_FRACTION

    s = np.r_[0.0, np.cumsum(np.tile([0.25, 0.6, 0.01, 0.3], 20))]
    pts = np.round(np.c_[8.0 * np.sin(s / 8.0), np.zeros_like(s), 2064.0 + 8.0 * np.cos(s / 8.0)],
                   3)
    blocks = polyline(pts, 75.0, tol=0.1)
    pa = PieceArrays.concat(list(build_pieces(blocks, 0.001, limits=limits())))
    tiny = [b.index for b in blocks if np.linalg.norm(np.subtract(b.end.G, b.start.G)) < 0.05]
    assert tiny and not np.isin(pa.block, tiny).any()
    starts = pa.ctrl[:, 0, :3]
    a, ab = pts[:-1], np.diff(pts, axis=0)
    t = np.clip(np.einsum("psi,si->ps", starts[:, None, :] - a[None], ab)
                / np.einsum("si,si->s", ab, ab), 0.0, 1.0)
    to_line = np.linalg.norm(starts[:, None, :] - a[None] - t[..., None] * ab[None], axis=2)
    assert to_line.min(axis=1).max() <= 0.5 * 0.01 / 2 + RELOC_FRACTION * 0.1 + 1e-9
    to_vertex = np.min(np.linalg.norm(starts[:, None, :] - pts[None, :, :], axis=2), axis=1)
    moved = (to_vertex > 1e-6) & (to_vertex < 0.05) & pa.is_blend
    assert moved.sum() > 10
