"""Workspace extents against §3.8 (X −800…800, Y −800…900, Z from ≈1959)."""
import numpy as np
import pytest

from tiarapost import workspace as ws
from tiarapost.machine import load_machine

M = load_machine()


@pytest.fixture(scope="module")
def space():
    return ws.compute(M, (0, 0, 1), step_mm=20.0)


def test_extents_close_to_thesis(space):
    e = space.extents()
    # ours: X ±780, Y −800…860 (grid 20 mm); thesis figure: about ±800, −800…900 (docs D8)
    assert -830 <= e["x"][0] <= -760 and 760 <= e["x"][1] <= 830
    assert -830 <= e["y"][0] <= -760 and 840 <= e["y"][1] <= 920
    assert 1950 <= e["z"][0] <= 1970


def test_workspace_starts_near_1959():
    z0 = ws.lowest_z(M)
    assert abs(z0 - 1959.0) < 3.0


def test_points_are_reachable(space):
    from tiarapost import kinematics as kin

    sub = space.points[::97]
    assert kin.inverse(M, sub).feasible.all()


def test_plot_writes_png(tmp_path, space):
    out = tmp_path / "ws.png"
    ws.plot(space, str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_xy_view_colour_bar_and_3d_z_toward_the_floor(space):
    import matplotlib.pyplot as plt

    fig = ws.figure(space)
    try:
        bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
        assert len(bars) == 1 and "Z_B" in bars[0].get_ylabel()
        (ax3,) = [a for a in fig.axes if a.name == "3d"]
        assert ax3.zaxis_inverted() and ax3.get_zlabel() == ws.Z_AXIS_LABEL
    finally:
        plt.close(fig)


def test_xy_columns_deepest_z_per_column(space):
    xy, lo, hi = ws.xy_columns(space.points)
    k = np.argmin(np.linalg.norm(xy, axis=1))                   # the column at X = Y = 0
    col = space.points[np.all(space.points[:, :2] == xy[k], axis=1), 2]
    assert lo[k] == col.min() and hi[k] == col.max() and lo[k] < hi[k] - 500


def test_reachable_all_is_the_intersection_and_distinct_axes_keep_extremes():
    t = np.radians(np.linspace(0.0, 24.0, 25))              # 1° apart
    n = np.c_[np.sin(t), np.zeros_like(t), np.cos(t)]
    axes, count = ws.distinct_axes(np.repeat(n, 3, axis=0), max_count=6)
    assert count == 25 and len(axes) == 6
    assert np.isclose(axes[:, 2].max(), 1.0) and np.isclose(axes[:, 2].min(), np.cos(t[-1]))
    G = np.c_[np.linspace(-700, 700, 400), np.zeros(400), np.full(400, 2150.0)]
    both = ws.reachable_all(M, G, axes[:2])
    assert np.array_equal(both, ws.reachable(M, G, axes[0]) & ws.reachable(M, G, axes[1]))
