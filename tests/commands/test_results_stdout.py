"""Results on stdout, diagnostics on stderr, for every command (issue 15 item 9); --machine is
accepted where the README says every command takes it; the top-level help is for users."""
import json
from pathlib import Path

import pytest

import tiarapost.machine
from tiarapost.cli import main


@pytest.mark.parametrize("argv, expect", [
    (["machine"], "stroke"),
    (["ik", "0", "0", "1990"], "slides"),
    (["fk", "31.3", "38.25", "34.0", "33.3", "29.5", "37.6"], "iterations"),
    (["workspace", "--step", "100"], "reachable grid points"),
])
def test_result_goes_to_stdout(argv, expect, capsys):
    assert main(argv) == 0
    cap = capsys.readouterr()
    assert expect in cap.out and cap.err == ""


def test_info_and_plot_take_machine(tmp_path, capsys):
    prog = tmp_path / "p.ngc"
    prog.write_text("G21 G90 G1 X1 F600\nM2\n")
    out = tmp_path / "p.mcap"
    assert main(["compile", str(prog), "-o", str(out)]) == 0
    assert "samples" in capsys.readouterr().out          # compile's summary: stdout
    path = str(Path(tiarapost.machine.__file__).parent / "data" / "tiara.toml")
    assert main(["info", str(out), "--machine", path, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["machine_file"]["matches"] is True
    png = tmp_path / "p.png"
    assert main(["plot", str(out), "-o", str(png), "--machine", path]) == 0
    assert png.stat().st_size > 0


def test_top_level_help_is_for_users(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "argument parsing" not in out and "Hexapod" in out.replace("hexapod", "Hexapod")
    assert "stdout" in out


def test_program_errors_cite_the_n_number(tmp_path, capsys):
    prog = tmp_path / "p.ngc"
    prog.write_text("G21\nN120 G1 X1 Q\n")
    assert main(["parse", str(prog), "--json"]) == 1
    err = json.loads(capsys.readouterr().out)["error"]["errors"][0]
    assert err["line"] == 2 and err["n_number"] == 120
    assert main(["parse", str(prog)]) == 1
    assert "p.ngc:2:" in (e := capsys.readouterr().err) and "N120" in e


def test_a_signal_while_the_commands_load_is_not_a_traceback(monkeypatch, capsys):
    import signal

    from tiarapost import cli
    from tiarapost.errors import Terminated

    def slow():
        raise Terminated(signal.SIGTERM)

    monkeypatch.setattr(cli, "build_parser", slow)
    assert cli.main(["machine"]) == 128 + signal.SIGTERM
    assert "terminated by" in capsys.readouterr().err
