"""Batch compile on 2 Dask workers writes the same streams, bit for bit, as the serial batch;
a bad program fails alone; an unreachable scheduler is a clear usage error."""
import hashlib
import json
import shutil
from pathlib import Path

import pytest

from tiarapost.cli import main
from tiarapost.scale import batch
from tiarapost.scale.executor import SerialExecutor

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def programs(tmp_path_factory):
    d = tmp_path_factory.mktemp("progs")
    for name in ("circle.ngc", "helix.ngc"):
        shutil.copy(EXAMPLES / name, d / name)
    (d / "broken.ngc").write_text("G21 G90\nG1 X1 Q\nM2\n")
    return [str(d / n) for n in ("circle.ngc", "helix.ngc", "broken.ngc")]


def _digests(out_dir):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(out_dir).glob("*.mcap"))}


def test_batch_compile_dask_equals_serial(programs, dask2, tmp_path):
    a, b = tmp_path / "serial", tmp_path / "dask"
    a.mkdir(), b.mkdir()
    ra = list(SerialExecutor().map(batch.run_item, batch.items("compile", programs, str(a))))
    rb = list(dask2.map(batch.run_item, batch.items("compile", programs, str(b))))
    assert [r.exit_code for r in ra] == [r.exit_code for r in rb] == [0, 0, 1]
    da, db = _digests(a), _digests(b)
    assert set(da) == {"circle.mcap", "helix.mcap"} and da == db
    doc = batch.summarize(rb)
    assert doc["ok"] == 2 and doc["failed"] == 1
    assert "Q" in doc["results"][2]["error"]


def test_batch_check_cli(programs, capsys):
    rc = main(["batch", "check", *programs, "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and doc["programs"] == 3 and doc["ok"] == 2
    assert [r["ok"] for r in doc["results"]] == [True, True, False]


def test_batch_compile_needs_an_output_dir(programs, tmp_path, capsys):
    assert main(["batch", "compile", *programs]) == 2
    assert main(["batch", "compile", programs[0], programs[0], "-o", str(tmp_path)]) == 2
    assert "same stream" in capsys.readouterr().err


def test_unreachable_scheduler_is_a_usage_error(monkeypatch, capsys, programs):
    from tiarapost.scale import executor

    monkeypatch.setattr(executor, "CONNECT_TIMEOUT_S", 1.0)
    rc = main(["batch", "check", programs[0], "--scheduler", "tcp://127.0.0.1:9", "--json"])
    assert rc == 2
    doc = json.loads(capsys.readouterr().out)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in doc["error"]["message"]


def test_batch_table_is_one_line_a_program(programs, tmp_path, capsys):
    """An error is its first line (and how many more), an infeasible program its counts and
    the work-offset hint (check.placement); the JSON rows carry the same."""
    at_zero = tmp_path / "at_zero.ngc"
    at_zero.write_text("G21 G90\nG0 X-20 Y-20 Z5\nG1 Z-2 F600\nG1 X20\nG1 Y20\nM2\n")
    two_bad = tmp_path / "two_bad.ngc"
    two_bad.write_text("G21 G90\nG1 X1 Q\nG1 X2 Q\nM2\n")
    progs = [programs[0], str(at_zero), str(two_bad)]
    assert main(["batch", "check", *progs]) == 1
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 + len(progs) + 1                 # header, a row each, the total
    assert "infeasible: 4 of 4 blocks (first at line 2); a work offset of (0, 0, " in out[2]
    assert "reaches all its poses" in out[2]
    assert out[3].split()[-1] == "more)" and "line 2:" in out[3]
    assert main(["batch", "check", *progs, "--json"]) == 1
    rows = json.loads(capsys.readouterr().out)["results"]
    assert "placement" not in rows[0] and rows[1]["placement"]["share_after"] == 1.0
    assert rows[1]["error"].startswith("infeasible: 4 of 4") and "\n" not in rows[2]["error"]


def test_batch_passes_the_program_options_to_every_program(tmp_path, capsys):
    """--setup, --tool-table(-units), --subroutine-path, --chordal-tolerance and (compile)
    --path-tolerance reach each program's command, their files by absolute path."""
    at_zero = tmp_path / "at_zero.ngc"
    at_zero.write_text("G21 G90\nG0 X-20 Y-20 Z5\nT1 M6 G43\nG1 Z-2 F600\nG1 X20\nG1 Y20\nM2\n")
    setup = tmp_path / "setup.toml"
    setup.write_text("[work_offsets]\nG54 = [0, 0, 2300]\n")
    table = tmp_path / "tool.tbl"
    table.write_text("T1 P1 Z1 D0.25\n")
    assert main(["batch", "check", str(at_zero), "--json"]) == 1
    capsys.readouterr()
    argv = ["batch", "check", str(at_zero), "--setup", str(setup), "--tool-table", str(table),
            "--tool-table-units", "inch", "--subroutine-path", str(tmp_path)]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] == 1
    (item,) = batch.items("check", [str(at_zero)], None, ("--setup", str(setup)))
    assert item.argv[-2:] == ("--setup", str(setup))
    out = tmp_path / "out"
    out.mkdir()
    assert main(["batch", "compile", str(at_zero), "-o", str(out), "--setup", str(setup),
                 "--path-tolerance", "0.01", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["ok"]
