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
