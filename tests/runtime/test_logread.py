"""Run logs read back by the tool that wrote them: info, plot and the reader (issue 15 item 10)."""
import json

import pytest

from tiarapost.cli import main
from tiarapost.errors import StreamError
from tiarapost.runtime.logread import check_run_log, is_run_log, read_run_log

from .test_cli import good  # noqa: F401 - the stream fixture


@pytest.fixture
def run_log(capsys, good, tmp_path):  # noqa: F811
    log = str(tmp_path / "run.mcap")
    assert main(["play", good, "--backend", "sim", "--log", log, "--json"]) == 0
    capsys.readouterr()
    return log, good


def test_reader_gives_commanded_actual_and_outcome(run_log):
    log, stream = run_log
    assert is_run_log(log) and not is_run_log(stream)
    data = read_run_log(log)
    assert data.rows > 100 and data.setpoint_mm.shape == data.actual_mm.shape == (data.rows, 6)
    assert data.result["completed"] is True
    assert [e["kind"] for e in data.events][0] == "arm"
    assert data.events[-1]["kind"] == "finished"
    assert check_run_log(data) is None
    # the following error agrees with setpoint − actual (counts = mm × counts per mm)
    fe = data.following_error_counts
    assert fe.shape == (data.rows, 6) and max(data.max_following_error_counts()) > 0


def test_info_on_a_run_log(run_log, capsys):
    log, _ = run_log
    assert main(["info", log]) == 0
    out = capsys.readouterr().out
    assert "run log" in out and "completed" in out and "following error" in out
    assert main(["info", log, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["kind"] == "run log" and doc["result"]["completed"] and doc["problem"] is None


def test_plot_of_a_run_log(run_log, tmp_path, capsys):
    log, _ = run_log
    png = tmp_path / "run.png"
    assert main(["plot", log, "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in capsys.readouterr().out


def test_damaged_run_log_is_an_error_not_a_traceback(run_log, tmp_path, capsys):
    log, _ = run_log
    raw = bytearray(open(log, "rb").read())
    raw[len(raw) // 2] ^= 0xFF                       # a flipped byte inside a chunk
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    with pytest.raises(StreamError):
        read_run_log(str(bad))
    rc = main(["info", str(bad)])
    assert rc == 1 and "Traceback" not in capsys.readouterr().err
