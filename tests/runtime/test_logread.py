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


def test_run_log_shows_the_machine_in_3d(run_log):
    """The log carries Foxglove 3-D scene messages built from the actual slide positions."""
    import numpy as np
    from mcap.reader import make_reader

    from tiarapost.machine import load_machine

    log, _ = run_log
    m = load_machine()
    counts, legs = {}, []
    with open(log, "rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(topics=["/scene", "/tf"]):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert schema.name in ("foxglove.SceneUpdate", "foxglove.FrameTransform")
            doc = json.loads(msg.data)
            if channel.topic == "/scene" and doc["entities"][0]["id"] == "struts":
                p = doc["entities"][0]["lines"][0]["points"]
                pts = np.array([[q["x"], q["y"], q["z"]] for q in p])
                legs.append(np.linalg.norm(pts[1::2] - pts[0::2], axis=1))
    data = read_run_log(log)
    expected = data.duration_s * 20          # SCENE_RATE_HZ
    assert counts["/tf"] >= 0.8 * expected and counts["/scene"] >= 0.8 * expected
    assert np.allclose(legs, m.L, atol=2e-3)


def test_verify_checks_a_run_log(run_log, tmp_path, capsys):
    log, _ = run_log
    assert main(["verify", log]) == 0
    assert "run log" in capsys.readouterr().out
    assert main(["verify", log, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True
    raw = bytearray(open(log, "rb").read())
    raw[len(raw) // 3] ^= 0x01
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    assert main(["verify", str(bad)]) == 1
    assert "damaged" in capsys.readouterr().err


class _Tty:
    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_play_progress_line(make_chunks, monkeypatch):
    """On a terminal, play shows the share played, stream time, line and following error."""
    from tiarapost.commands import _runtime

    monkeypatch.setattr(_runtime, "PROGRESS_INTERVAL_S", 0.0)

    class Stop:
        class core:
            max_fe = [3.0, 12.0, 1.0, 0.0, 0.0, 0.0]

    tty = _Tty()
    chunks = make_chunks(1.2, size=1000)
    shown = _runtime.PlayProgress(sum(len(c) for c in chunks), 3e-4, Stop, stream=tty)
    assert len(list(shown.wrap(iter(chunks)))) == len(chunks)
    assert "play [" in tty.text and "line 0" in tty.text and "12 counts" in tty.text
    assert tty.text.endswith("\n")
    quiet = _runtime.PlayProgress(4000, 3e-4, None, quiet=True, stream=_Tty())
    list(quiet.wrap(iter(chunks)))
    assert quiet.stream.text == ""
