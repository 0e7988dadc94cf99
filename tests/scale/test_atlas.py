"""The atlas on 2 Dask workers equals the serial atlas bit for bit; it agrees with the
one-axis workspace; its chunks hold the full 5-D result."""
import glob

import numpy as np
import pytest

from tiarapost.cli import main
from tiarapost.machine import load_machine
from tiarapost.scale.atlas import AtlasSpec, compute_atlas
from tiarapost.scale.executor import SerialExecutor
from tiarapost.workspace import reachable

SPEC = AtlasSpec(step_mm=60.0, tilt_max_deg=20.0, tilt_step_deg=10.0, azimuth_step_deg=90.0,
                 part=(-120.0, -120.0, 2100.0, 120.0, 120.0, 2220.0))
FIELDS = ("n", "angles_deg", "reachable_points", "count", "min_stroke_margin_mm",
          "min_pivot_margin_deg", "min_rcond_margin", "min_clearance_margin_mm", "part_ok")


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.fixture(scope="module")
def serial(machine):
    return compute_atlas(machine, SPEC, SerialExecutor())


def test_dask_equals_serial_bit_for_bit(machine, serial, dask2, tmp_path):
    got = compute_atlas(machine, SPEC, dask2, chunk_dir=str(tmp_path))
    for f in FIELDS:
        a, b = getattr(serial, f), getattr(got, f)
        assert a.dtype == b.dtype and np.array_equal(a, b), f
    # the chunks hold one packed bit per pose; together they give the per-position counts
    total = np.zeros(int(np.prod(SPEC.shape)), np.int64)
    for path in sorted(glob.glob(str(tmp_path / "chunk_*.npz"))):
        with np.load(path) as z:
            bits = np.unpackbits(z["reachable_bits"], axis=1)[:, :total.size]
            total += bits.sum(axis=0, dtype=np.int64)
    assert np.array_equal(total.reshape(SPEC.shape), serial.count)


def test_atlas_matches_the_one_axis_workspace(machine, serial):
    n, _ = SPEC.orientations()
    ax = SPEC.grid_axes()
    G = np.stack(np.meshgrid(*ax, indexing="ij"), axis=-1).reshape(-1, 3)
    for k in (0, len(n) - 1):
        assert serial.reachable_points[k] == int(reachable(machine, G, n[k]).sum())
    K = len(n)
    assert serial.part_ok.dtype == bool and serial.part_ok.shape == (K,)
    reach = serial.count > 0
    assert np.all(np.isfinite(serial.min_stroke_margin_mm[reach]))
    assert np.all(serial.min_stroke_margin_mm[reach] >= 0)
    assert np.all(np.isinf(serial.min_stroke_margin_mm[~reach]))


def test_margins_are_the_checkers(machine):
    """With one orientation, each per-position minimum is the checker's margin at that pose."""
    from tiarapost.check.core import CheckOptions
    from tiarapost.check.metrics import evaluate as pose_metrics

    spec = AtlasSpec(step_mm=SPEC.step_mm, tilt_max_deg=0.0)
    atlas = compute_atlas(machine, spec, SerialExecutor())
    G = np.stack(np.meshgrid(*spec.grid_axes(), indexing="ij"), axis=-1).reshape(-1, 3)
    n = np.tile([0.0, 0.0, 1.0], (len(G), 1))
    met = pose_metrics(machine, G, n, CheckOptions().envelope(machine))
    reach = atlas.count.ravel() > 0
    assert np.array_equal(reach, reachable(machine, G, n[0]))
    want = {"min_stroke_margin_mm": met.stroke_mm.min(axis=1),
            "min_pivot_margin_deg": met.pivot_deg.min(axis=1),
            "min_rcond_margin": met.rcond, "min_clearance_margin_mm": met.clearance_mm.min(axis=1)}
    for f, v in want.items():
        got = getattr(atlas, f).ravel()
        assert got.dtype == np.float32 and np.all(np.isinf(got[~reach])), f
        np.testing.assert_allclose(got[reach], v[reach], rtol=1e-6, atol=1e-5, err_msg=f)
    assert atlas.summary()["margins"]["min_rcond_margin"]["min"] == float(
        atlas.min_rcond_margin[atlas.count > 0].min())


def test_workspace_orientations_cli(tmp_path, capsys):
    out = tmp_path / "atlas.npz"
    png = tmp_path / "atlas.png"
    rc = main(["workspace", "--orientations", "20:10:90", "--step", "60", "--part",
               *map(str, SPEC.part), "--atlas", str(out), "--plot", str(png), "--json"])
    assert rc == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert doc["orientations"] == 9 and doc["part"]["feasible_orientations"] >= 1
    assert set(doc["margins"]) == {"min_stroke_margin_mm", "min_pivot_margin_deg",
                                   "min_rcond_margin", "min_clearance_margin_mm"}
    with np.load(out) as z:
        assert z["count"].shape == z["min_clearance_margin_mm"].shape == SPEC.shape
    assert png.stat().st_size > 0


@pytest.mark.parametrize("text", ["x", "1:2:3:4", "95", "30:0"])
def test_bad_orientations_are_usage_errors(text, capsys):
    assert main(["workspace", "--orientations", text, "--step", "100"]) == 2
    assert "Traceback" not in capsys.readouterr().err
