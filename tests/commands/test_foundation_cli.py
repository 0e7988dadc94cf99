"""The machine/ik/fk/workspace commands: JSON contract, exit codes, no tracebacks."""
import json

import numpy as np
import pytest

from tiarapost.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_machine_json(capsys):
    code, out, _ = run(capsys, "machine", "--json")
    doc = json.loads(out)
    assert code == 0
    assert set(f"A.{i}" for i in range(1, 24)) <= set(doc["tables"])
    assert np.array(doc["tables"]["A.8"]).shape == (6, 3)
    assert len(doc["tables"]["A.10"]) == 6
    for key in ("slide_joint_home", "slide_axis", "platform_joint"):
        assert np.array(doc[key]).shape == (6, 3)
    assert len(doc["leg_length"]) == 6 and len(doc["stroke"]) == 6


def test_ik_feasible_and_not(capsys):
    code, out, _ = run(capsys, "ik", "0", "0", "1990", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["feasible"] and len(doc["slides"]) == 6
    assert np.array(doc["pivot_angles_deg"]).shape == (6, 2)
    code, out, _ = run(capsys, "ik", "0", "0", "1900", "0", "0", "1", "--json")
    doc = json.loads(out)
    assert code == 1 and not doc["feasible"]
    assert {v["kind"] for v in doc["violations"]} == {"below_home"}
    assert all(v["by_mm"] > 0 for v in doc["violations"])


def test_fk_round_trip(capsys):
    _, out, _ = run(capsys, "ik", "120", "-40", "2200", "--json")
    slides = [str(v) for v in json.loads(out)["slides"]]
    code, out, _ = run(capsys, "fk", *slides, "--json")
    doc = json.loads(out)
    assert code == 0 and np.allclose(doc["G"], [120, -40, 2200], atol=1e-6)
    assert doc["iterations"] >= 1 and doc["residual_mm"] < 1e-8


def test_workspace_json(capsys, tmp_path):
    png = tmp_path / "w.png"
    code, out, _ = run(capsys, "workspace", "--step", "60", "--json", "--plot", str(png))
    doc = json.loads(out)
    assert code == 0 and doc["points"] > 100 and len(doc["x"]) == 2
    assert png.exists()


@pytest.mark.parametrize("argv", [
    ["ik", "1", "2"], ["ik", "a", "b", "c"], ["fk", "1", "2", "3"], ["workspace", "--step", "0"],
    ["machine", "--machine", "/nonexistent.toml"], ["bogus"], [],
])
def test_bad_usage_exit_2(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as e:
        code = e.code
    _, err = capsys.readouterr()
    assert code == 2
    assert "Traceback" not in err
