"""--json always prints one JSON document, failures included (README: the command-line
contract), with the exit code of the error."""
import json

import pytest

from tiarapost.cli import main


def run(capsys, *argv):
    with_exit = None
    try:
        rc = main(list(argv))
    except SystemExit as exc:   # argparse
        rc = with_exit = exc.code
    out = capsys.readouterr()
    return rc, json.loads(out.out), out.err, with_exit


def test_program_errors_as_json(capsys, tmp_path):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G1 X1 F100\nG1 X@\nG1 Y1 Q\n")
    rc, doc, err, _ = run(capsys, "parse", str(prog), "--json")
    assert rc != 0 and doc["ok"] is False and doc["error"]["exit_code"] == rc
    errors = doc["error"]["errors"]
    assert [e["line"] for e in errors][:1] == [2] and all(e["file"] == str(prog) for e in errors)
    assert "bad.ngc:2" in err


@pytest.mark.parametrize("argv", [
    ["ik", "1", "2", "--json"],                        # our usage check
    ["ik", "1", "2", "3", "--bogus", "--json"],        # argparse's
    ["verify", "/nonexistent/x.mcap", "--json"],
])
def test_usage_and_unreadable_input_as_json(capsys, argv):
    rc, doc, err, _ = run(capsys, *argv)
    assert rc in (1, 2) and doc["ok"] is False and doc["error"]["exit_code"] == rc
    assert err and "Traceback" not in err


def test_play_of_a_missing_file_is_unreadable_input_like_verify(capsys, tmp_path):
    for cmd in ("play", "verify"):
        rc, doc, err, _ = run(capsys, cmd, str(tmp_path / "missing.mcap"), "--json")
        assert rc == 2 and doc["error"]["exit_code"] == 2 and "cannot read" in err


def test_negative_numbers_in_exponent_form_are_numbers(capsys):
    rc = main(["ik", "1e1", "-1e1", "2.1e3", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and "slides" in doc
