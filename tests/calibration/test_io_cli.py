import json

import numpy as np
import pytest

from tiarapost import cli
from tiarapost.calibration import io, measure
from tiarapost.calibration import params as P
from tiarapost.errors import UsageError
from tiarapost.machine import bundled_machine_path, load_machine

M = load_machine()


def test_machine_file_round_trip(tmp_path):
    truth = measure.perturbed_machine(M, np.random.default_rng(1))
    out = tmp_path / "true.toml"
    io.write_machine_file(out, bundled_machine_path(), truth, "test")
    m2 = load_machine(out)
    for a in ("F_l", "U", "P_G", "L"):
        assert np.array_equal(getattr(m2, a), getattr(truth, a))
    assert np.array_equal(m2.stroke, M.stroke)
    # rewriting replaces the [overrides] table instead of adding a second one
    out2 = tmp_path / "again.toml"
    io.write_machine_file(out2, out, M)
    text = out2.read_text()
    assert text.count("[overrides]") == 1
    assert np.allclose(load_machine(out2).F_l, M.F_l)
    assert not list(tmp_path.glob(".*"))          # no temp files left


def test_measurement_csv_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    meas = io.Measurements(rng.uniform(0, 300, (4, 6)), rng.normal(size=(4, 3)), None)
    p = tmp_path / "m.csv"
    io.write_measurements(p, meas)
    back = io.read_measurements(p)
    assert back.dofs == 3 and np.array_equal(back.slides, meas.slides)


@pytest.mark.parametrize("text, msg", [
    ("", "empty"),
    ("l0,l1,l2,l3,l4,l5,x,y\n", "missing column"),
    ("l0,l1,l2,l3,l4,l5,x,y,z\n1,2,3,4,5,6,7,8,oops\n", ":2:"),
    ("l0,l1,l2,l3,l4,l5,x,y,z,nx,ny\n1,2,3,4,5,6,7,8,9,0,0\n", "or none"),
    ("l0,l1,l2,l3,l4,l5,x,y,z,nx,ny,nz\n1,2,3,4,5,6,7,8,9,0,0,2\n", "unit vector"),
])
def test_bad_measurement_files(tmp_path, text, msg):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(UsageError, match=msg):
        io.read_measurements(p)


def test_cli_plan_simulate_calibrate(tmp_path, capsys):
    poses, truth, meas, cal = (str(tmp_path / f) for f in ("p.csv", "t.toml", "m.csv", "c.toml"))
    assert cli.main(["calibration-plan", "-n", "40", "-o", poses, "--seed", "3", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rank"] == 53
    assert cli.main(["simulate-measurements", poses, "--truth", truth, "--perturb", "0.05", "1",
                     "1", "--noise", "0.01", "-o", meas, "--seed", "4"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert cli.main(["calibrate", meas, "-o", cal, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["residual_rms_mm"]["before"] > 1 and doc["residual_rms_mm"]["after"] < 0.015
    assert len(doc["parameters"]) == 54
    t, c = load_machine(truth), load_machine(cal)
    th = P.offsets(M, t) - P.offsets(M, c)
    assert np.abs(th[8::9]).max() < 0.5               # leg lengths recovered (1 mm errors)
    # the text report is the result: stdout
    assert cli.main(["calibrate", meas, "-o", cal]) == 0
    assert "condition" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    assert cli.main(["calibrate", str(tmp_path / "none.csv"), "-o", str(tmp_path / "x.toml")]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert not (tmp_path / "x.toml").exists()
    assert cli.main(["calibration-plan", "-n", "3", "-o", str(tmp_path / "p.csv")]) == 2
