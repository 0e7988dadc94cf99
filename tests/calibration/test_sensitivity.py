import json

import numpy as np

from tiarapost import cli
from tiarapost.calibration import sensitivity as S
from tiarapost.machine import load_machine

M = load_machine()


def _table():
    G, n = S.rectangle_path()
    return S.table61(M, G, n)


def test_rectangle_reachable_and_second_third_blocks_along_minus_y():
    G, n = S.rectangle_path()
    from tiarapost.workspace import reachable

    assert reachable(M, G, n).all()
    c = np.asarray(S.RECT_CORNERS_XY_MM, float)
    d = np.diff(c, axis=0)
    assert np.all(d[1:3, 0] == 0) and np.all(d[1:3, 1] < 0)
    assert len(d) == 11          # a starting block from the origin, then the 10-block rectangle


def test_table61_cases_and_ranking():
    res = {r.case: r for r in _table()}
    assert all(r.converged for r in res.values())
    # case 1: our forward kinematics reproduces the programmed path (thesis: 1 mm)
    assert res[1].max_position_mm < 1e-8
    joint = max(res[2].all_legs_max_position_mm.max(), res[3].all_legs_max_position_mm.max())
    # slide orientation is the worst error source (thesis: the most significant factor)
    orient = max(res[c].all_legs_max_position_mm.max() for c in (5, 6, 7))
    assert orient > res[4].all_legs_max_position_mm.max() > joint
    # platform and slide joint errors of equal size are equivalent to first order
    assert np.allclose(res[2].all_legs_max_position_mm, res[3].all_legs_max_position_mm, rtol=0.02)
    rank = [s for s, _ in S.ranking(list(res.values()))]
    assert rank[0] == "slide_axis"


def test_error_map_null_space_is_the_gauge():
    from tiarapost.calibration.plan import random_reachable

    G, n = random_reachable(M, 120, np.random.default_rng(0))
    for dofs, k in ((3, 3), (5, 1)):
        e = S.error_map(M, G, n, dofs)
        assert e["rank"] == 54 - k
        assert e["gauge_residual"] < 1e-8
        assert e["condition"] < 1e4
    # the weakest observable direction: leg length against the slide home offset along z
    e = S.error_map(M, G, n, 5)
    names = [nm for nm, _ in S.describe(e["weakest"][0], 4)]
    assert any(nm.endswith(".L") for nm in names) and any(nm.endswith("F_l.z") for nm in names)


def test_cli_json(capsys, tmp_path):
    out = tmp_path / "s.png"
    assert cli.main(["sensitivity", "--json", "--poses", "60", "--plot", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["cases"]) == 7 and doc["ranking"][0]["source"] == "slide_axis"
    assert doc["error_map"]["measure_5d"]["rank"] == 53
    assert out.stat().st_size > 1000


def test_cli_program_path(tmp_path, capsys):
    p = tmp_path / "line.ngc"
    p.write_text("G90 G21\nG1 X0 Y0 Z2064 F600\nG1 X-100 Y50 Z2064\nM2\n")
    assert cli.main(["sensitivity", str(p), "--json", "--poses", "40"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["path"] == str(p)


def test_default_path_is_the_bundled_rectangle_example():
    from pathlib import Path

    from tiarapost.calibration.sensitivity import RECT_CORNERS_XY_MM, RECT_Z_MM
    from tiarapost.gcode import GcodeSettings, load_program
    from tiarapost.machine import load_machine_config

    ex = Path(__file__).resolve().parents[2] / "examples" / "rectangle_blended.ngc"
    moves = [b for b in load_program(ex, GcodeSettings.from_machine(load_machine_config())).blocks
             if b.kind != "rapid"]
    corners = [moves[0].start.G[:2]] + [b.end.G[:2] for b in moves]
    assert [tuple(map(float, c)) for c in RECT_CORNERS_XY_MM] == corners
    assert all(b.end.G[2] == RECT_Z_MM for b in moves)
