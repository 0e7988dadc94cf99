"""``tiarapost parse``."""
import json
from pathlib import Path

import pytest

from tiarapost.cli import main

EX = Path(__file__).resolve().parents[2] / "examples"


def test_json_schema(capsys):
    assert main(["parse", str(EX / "straightness.ngc"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"blocks"} and len(doc["blocks"]) == 24
    b = doc["blocks"][1]
    assert set(b) == {"line", "start", "end", "feed", "kind", "blend", "tolerance", "dwell"}
    assert b["start"] == {"G": [0.0, -100.0, 2064.0], "n": [0.0, 0.0, 1.0]}
    assert b["kind"] == "linear" and b["feed"] == 20.0 and b["blend"] == "exact"
    assert doc["blocks"][2]["kind"] == "dwell" and doc["blocks"][2]["dwell"] == 0.05


def test_summary_and_table(capsys):
    assert main(["parse", str(EX / "circle.ngc"), "--summary"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.count("\n") == 0 and "1056 blocks" in out and "mm path" in out and "lines/s" in out
    assert main(["parse", str(EX / "rectangle_blended.csv")]) == 0
    out = capsys.readouterr().out
    assert "blended" in out and out.strip().endswith("mm path")


def test_start_chordal_and_setup(tmp_path, capsys):
    prog = tmp_path / "p.ngc"
    prog.write_text("G55 G1 X0 Y0 Z0 F600\nG54 G2 X11 Y2 Z2000 I5 J0\n")
    setup = tmp_path / "setup.toml"
    setup.write_text("[work_offsets]\nG55 = [1.0, 2.0, 2003.0]\n")
    assert main(["parse", str(prog), "--json", "--start", "5", "5", "2000", "0", "0", "1",
                 "--setup", str(setup), "--chordal-tolerance", "0.5"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["blocks"][0]["start"]["G"] == [5.0, 5.0, 2000.0]
    assert doc["blocks"][0]["end"]["G"] == [1.0, 2.0, 2003.0]
    assert len(doc["blocks"]) > 2


@pytest.mark.parametrize("args", [["--start", "1", "2"], ["--chordal-tolerance", "0"],
                                  ["--start", "0", "0", "1990", "0", "0", "0"]])
def test_usage_errors(args, capsys):
    assert main(["parse", str(EX / "circle.ngc"), *args]) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_program_errors_exit_1_unreadable_exit_2(tmp_path, capsys):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G1 X1\nG0 G1 X2\nG1 X\n")
    assert main(["parse", str(prog)]) == 1
    err = capsys.readouterr().err
    assert f"{prog}:1:1: error: cannot do G1 with zero feed rate" in err
    assert f"{prog}:2:4: error: two G codes" in err and f"{prog}:3:5:" in err and "^" in err
    assert main(["parse", str(tmp_path / "missing.ngc")]) == 2
    assert main(["parse", str(tmp_path / "missing.ngc"), "--summary"]) == 2
    bad_setup = tmp_path / "s.toml"
    bad_setup.write_text("[work_offsets]\nG55 = [1, 2]\n")
    assert main(["parse", str(EX / "circle.ngc"), "--setup", str(bad_setup)]) == 2
    assert "work_offsets.G55" in capsys.readouterr().err
