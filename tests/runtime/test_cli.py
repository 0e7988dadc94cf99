"""tiarapost play / home / jog end to end (streams written with tiarapost.stream)."""
import dataclasses
import json

import pytest

from tiarapost.cli import main
from tiarapost.machine import load_machine_config

from .conftest import stream_meta

stream = pytest.importorskip("tiarapost.stream")


def write(path, chunks, machine_hash, period=3e-4):
    meta = stream_meta(load_machine_config(), period_s=period)
    meta = dataclasses.replace(meta, machine_hash=machine_hash)
    stream.write_stream(path, chunks, meta)
    return str(path)


@pytest.fixture
def good(tmp_path, make_chunks, machine_cfg):
    return write(tmp_path / "p.mcap", make_chunks(0.4), machine_cfg.hash)


def play(capsys, *argv):
    rc = main(["play", *argv, "--json"])
    out = capsys.readouterr().out
    return rc, (json.loads(out) if out.strip() else None)


def test_play_completes_and_reports(capsys, good):
    rc, doc = play(capsys, good, "--backend", "sim")
    assert rc == 0 and doc["completed"] and doc["stopped_by"] is None
    assert doc["cycles"] == 1333 and doc["deadline_misses"] == 0
    assert len(doc["max_following_error_counts"]) == 6
    assert set(doc["loop_cost_us"]) == {"p50", "p99"}


@pytest.mark.parametrize("spec,stopped_by", [
    ("amp_fault:axis=2:at=0.15", "amp_fault"), ("limit:axis=1:at=0.15", "limit"),
    ("estop:at=0.15", "estop"), ("deadline:at=0.15", "deadline"),
    ("limit_flicker:axis=0", None)])
def test_play_fault_injection(capsys, good, spec, stopped_by):
    rc, doc = play(capsys, good, "--fault", spec)
    assert doc["stopped_by"] == stopped_by
    assert rc == (0 if stopped_by is None else 1)


def test_play_refuses_wrong_machine(capsys, tmp_path, make_chunks):
    path = write(tmp_path / "x.mcap", make_chunks(0.2), "f" * 64)
    rc, doc = play(capsys, path)
    assert rc == 1 and "stream was compiled for machine" in doc["refused"]
    assert doc["cycles"] == 0


def test_play_refuses_a_damaged_file(capsys, good):
    data = bytearray(open(good, "rb").read())
    data[len(data) // 2] ^= 0xFF
    open(good, "wb").write(bytes(data))
    rc, doc = play(capsys, good)
    assert rc == 1 and "not verified" in doc["refused"]


def test_play_refuses_a_far_start(capsys, good):
    rc, doc = play(capsys, good, "--start", "100", "100", "100", "100", "100", "103")
    assert rc == 1 and "omit --start" in doc["refused"]


def test_play_writes_a_log(capsys, good, tmp_path):
    from mcap.reader import make_reader

    log = tmp_path / "run.mcap"
    rc, doc = play(capsys, good, "--log", str(log), "--fault", "amp_fault:axis=3:at=0.2")
    assert rc == 1 and log.exists() and not (tmp_path / "run.mcap.part").exists()
    with open(log, "rb") as f:
        msgs = [(ch.topic, json.loads(m.data)) for _, ch, m in make_reader(f).iter_messages()]
    servo = [d for t, d in msgs if t == "/runtime/servo"]
    events = [d for t, d in msgs if t == "/runtime/events"]
    assert len(servo) > 50 and {"actual_mm", "following_error_counts", "dac_codes",
                                "inputs", "brakes_hold"} <= set(servo[0])
    stop = [e for e in events if e["kind"] == "stop"]
    assert stop and stop[0]["reason"] == "amp_fault" and stop[0]["axis"] == 3


def test_bad_usage_exit_2(capsys, good):
    assert main(["play", good, "--fault", "meteor"]) == 2
    assert main(["play", good, "--backend", "stg", "--fault", "limit"]) == 2


def test_stg_without_the_card_fails_cleanly(capsys, good, tmp_path):
    rc = main(["play", good, "--backend", "stg", "--stg-port", str(tmp_path / "noport")])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot open" in err and "Traceback" not in err


def test_home_and_jog_commands(capsys):
    assert main(["home", "--start", "3", "4", "5", "3", "2", "4", "--speed", "40",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["completed"]
    assert main(["home", "--mode", "open_loop"]) == 1
    assert "refused" in capsys.readouterr().err
    assert main(["jog", "--incremental", "1", "0", "0", "0", "0", "-1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["completed"]
    assert main(["jog", "--absolute", "0", "0", "0", "0", "0", "900", "--json"]) == 1


def test_a_stop_says_which_watchdog_where_and_the_state_it_left(capsys, good):
    rc = main(["play", good, "--fault", "limit:axis=1:at=0.15", "-q"])
    out = capsys.readouterr().out.strip()
    assert rc == 1
    assert out.startswith("stopped by limit (axis 1, max) at t = 0.15")
    assert "brakes on, DACs 0, amplifiers off; slides at " in out and out.endswith(" mm")
    main(["play", good, "--fault", "estop:at=0.15", "-q"])
    out = capsys.readouterr().out
    assert "axis None" not in out and "estop at t = " in out


def test_a_homing_stop_says_its_positions_are_not_from_home(capsys):
    """Before homing the encoders count from where the slides started, not from home."""
    rc = main(["home", "--start", "300", "300", "300", "300", "300", "300", "-q"])
    out = capsys.readouterr().out
    assert rc == 1 and "stopped by homing (axis 0, " in out
    assert out.strip().endswith("mm from where they started (not homed)")


def test_the_stop_line_of_a_hal_run_shows_what_hal_recorded():
    from tiarapost.commands._runtime import stop_line

    doc = {"stopped_by": "following_error", "events": [
        {"kind": "stop", "t_s": 1.5, "sample": 10, "axis": 2, "detail": "900 counts",
         "actual_mm": [1.0] * 6, "hal_outputs": {"amplifiers_on": False, "brakes_hold": True,
                                                 "stream_enable": False, "dac_V": [0.0] * 6}}]}
    line = stop_line(doc)
    assert line.startswith("stopped by following_error (axis 2, 900 counts) at t = 1.5 s, "
                           "sample 10; HAL then: brakes on, DACs ≤ 0 V, amplifiers off")
