"""tiarapost check: exit codes, JSON on stdout, table on stderr, --html, --start."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from tiarapost.cli import main

pytestmark = pytest.mark.skipif(importlib.util.find_spec("tiarapost.gcode") is None,
                                reason="G-code front end not available")
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _prog(tmp_path, text):
    p = tmp_path / "p.ngc"
    p.write_text(text)
    return str(p)


def test_feasible_program_exit_0(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90 G61\nG1 Z2100 F3000\nG1 X300 Y200\nM2\n")
    assert main(["check", prog, "--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["feasible"] is True and len(doc["blocks"]) == 2
    assert "FEASIBLE" in err


def test_infeasible_program_exit_1_names_line_axis_kind(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90\nG1 Z2100 F3000\nG1 X0 Y0 Z1959\nM2\n")
    assert main(["check", prog, "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    (bad,) = [b for b in doc["blocks"] if not b["feasible"]]
    assert bad["line"] == 3
    assert [(v["kind"], v["axis"]) for v in bad["violations"]] == [("stroke", 4)]


def test_start_pose_option(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90\nG1 X10 F3000\nM2\n")
    assert main(["check", prog, "--start", "0", "0", "1959", "--json"]) == 1
    assert main(["check", prog, "--start", "0", "0", "2100", "0", "0", "1", "--json"]) == 0
    capsys.readouterr()
    assert main(["check", prog, "--start", "0", "0"]) == 2
    assert main(["check", prog, "--start", "0", "0", "2100", "0", "0", "0"]) == 2


def test_bad_input_exit_2_invalid_program_exit_1(tmp_path, capsys):
    assert main(["check", str(tmp_path / "missing.ngc")]) == 2
    assert main(["check", _prog(tmp_path, "G1 X1 Q5 F100\n")]) == 1
    assert main(["check", _prog(tmp_path, "G1 X1 F100\n"), "--machine",
                 str(tmp_path / "nope.toml")]) == 2


def test_html_option(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90\nG1 Z2100 F3000\nM2\n")
    out = tmp_path / "r.html"
    assert main(["check", prog, "--html", str(out)]) == 0
    assert out.read_text().startswith("<!DOCTYPE html>")


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*")
                                        if p.suffix in (".ngc", ".csv")))
def test_bundled_examples_are_feasible(name, capsys):
    assert main(["check", str(EXAMPLES / name), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["warnings"] == 0
