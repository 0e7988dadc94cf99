"""`tiarapost compile` on the bundled examples: exit codes, JSON summary, verify/info/plot."""
import json
from pathlib import Path

import pytest

from tiarapost.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("example", ["rectangle_blended.ngc", "rectangle_blended.csv",
                                     "five_axis.ngc", "repeatability_xb.ngc"])
@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_examples_compile_and_verify(capsys, tmp_path, example, mode):
    out = tmp_path / "o.mcap"
    code, doc, err = run(capsys, "compile", EXAMPLES / example, "-o", out,
                         "--interpolation", mode, "--json")
    assert code == 0, err
    d = json.loads(doc)
    assert d["compiled"] and d["samples"] > 0 and d["interpolation"] == mode
    assert set(d["deviation"]) >= {"max_mm", "block", "line"}
    if mode == "cartesian":   # path tolerance, or the program's G64 P corner rounding
        p = {"five_axis.ngc": 0.02}.get(example, 0.0)
        assert d["deviation"]["max_mm"] <= max(1e-3, p)
    assert len(d["blocks"]) > 0 and "feed_achieved_mm_s" in d["blocks"][0]
    assert run(capsys, "verify", out)[0] == 0
    code, info, _ = run(capsys, "info", out, "--json")
    assert code == 0 and json.loads(info)["samples"] == d["samples"]


def test_infeasible_exit_1_nothing_written(capsys, tmp_path):
    prog = tmp_path / "far.ngc"
    prog.write_text("G90 G21\nG1 X0 Y0 Z2800 F3000\nM2\n")
    out = tmp_path / "far.mcap"
    code, doc, _ = run(capsys, "compile", prog, "-o", out, "--json")
    assert code == 1 and not out.exists()
    assert json.loads(doc)["report"]["feasible"] is False
    code, _, err = run(capsys, "compile", prog, "-o", out, "--force", "--interpolation", "joint")
    assert code == 0 and out.exists() and "--force" in err


def test_program_error_exit_1(capsys, tmp_path):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G1 X10 Q5\n")
    code, _, err = run(capsys, "compile", prog, "-o", tmp_path / "x.mcap")
    assert code == 1 and "bad.ngc:1:" in err and "Traceback" not in err


def test_time_bound_reported_and_respected(capsys, tmp_path):
    """The cartesian program is never faster than the toppra (jerk-free) bound on its own path."""
    out = tmp_path / "r.mcap"
    code, doc, _ = run(capsys, "compile", EXAMPLES / "repeatability_xb.ngc", "-o", out,
                       "--time-bound", "--json")
    tb = json.loads(doc)["time_bound"]
    assert code == 0 and tb["lower_bound_s"] > 0
    assert tb["program_time_s"] >= 0.99 * tb["lower_bound_s"]     # toppra grid: ≈1 % slack
