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
    assert doc["feasible"] is True and doc["blocks_total"] == 2 and "blocks" not in doc
    assert doc["flagged_blocks"] == [] and doc["flagged_total"] == 0
    assert "FEASIBLE" not in out and err == ""          # --json: the document only
    assert main(["check", prog]) == 0
    assert "FEASIBLE" in capsys.readouterr().out         # the table is the result: stdout
    assert main(["check", prog, "--json", "--blocks"]) == 0
    assert len(json.loads(capsys.readouterr().out)["blocks"]) == 2


def test_blocks_json_file_has_every_block(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90\nG1 Z2100 F3000\nG1 X0 Y0 Z1959\nG1 Z2100\nM2\n")
    out = tmp_path / "blocks.json"
    assert main(["check", prog, "--json", "--blocks-json", str(out)]) == 1
    doc = json.loads(capsys.readouterr().out)
    rows = json.loads(out.read_text())
    assert [r["index"] for r in rows] == [0, 1, 2] and doc["blocks_total"] == 3
    assert doc["infeasible_blocks"] == 2 == doc["flagged_total"]
    assert [b["line"] for b in doc["flagged_blocks"]] == [3, 4]


def test_infeasible_program_exit_1_names_line_axis_kind(tmp_path, capsys):
    prog = _prog(tmp_path, "G21 G90\nG1 Z2100 F3000\nG1 X0 Y0 Z1959\nM2\n")
    assert main(["check", prog, "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    (bad,) = [b for b in doc["flagged_blocks"] if not b["feasible"]]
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
    assert main(["check", _prog(tmp_path, "G1 X F100\n")]) == 1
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
