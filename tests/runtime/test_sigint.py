"""Ctrl-C (SIGINT) is an E-stop request in play, home and jog: the next cycle inhibits —
brakes on, DACs 0, amplifiers off, in that order — and the previous handler comes back."""
import json
import signal

import pytest

from tiarapost.cli import main
from tiarapost.commands import home as home_cmd
from tiarapost.commands import jog as jog_cmd
from tiarapost.commands import play as play_cmd

SIGINT_CYCLE = 600     # after arming (334 cycles), while moving


def interrupt_at(monkeypatch, module, cycle=SIGINT_CYCLE):
    """Make ``module``'s backend raise a real SIGINT in the process at simulator ``cycle``."""
    made = []
    real = module.make

    def make(*a, **k):
        b = real(*a, **k)
        advance = b.advance

        def advance_then_interrupt(dt):
            advance(dt)
            if b.cycle == cycle:
                signal.raise_signal(signal.SIGINT)
        b.advance = advance_then_interrupt
        made.append(b)
        return b
    monkeypatch.setattr(module, "make", make)
    return made


def check_estop(capsys, rc, made):
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and not doc["completed"] and doc["stopped_by"] == "estop"
    stop = next(e for e in doc["events"] if e["kind"] == "stop")
    b = made[0]
    t_int = SIGINT_CYCLE * 3e-4
    assert t_int < stop["t_s"] + 1e-9 <= t_int + 2 * 3e-4      # the next cycle
    i = next(k for k, (t, op, v) in enumerate(b.io_log) if op == "brake_hold" and v is True
             and t > 0.05)
    ops = b.io_log[i:i + 3]
    assert [op for _, op, _ in ops] == ["brake_hold", "dac", "amp"]
    assert ops[1][2] == (0,) * 6 and ops[2][2] == (False,) * 6
    assert not any(op == "dac" and any(v) for _, op, v in b.io_log[i:])   # nothing moves after
    return doc


@pytest.fixture
def restores_handler():
    before = signal.getsignal(signal.SIGINT)
    yield
    assert signal.getsignal(signal.SIGINT) is before


def test_ctrl_c_stops_home(capsys, monkeypatch, restores_handler):
    made = interrupt_at(monkeypatch, home_cmd)
    rc = main(["home", "--start", "3", "4", "5", "3", "2", "4", "--speed", "40", "--json"])
    doc = check_estop(capsys, rc, made)
    assert not any(e["kind"] == "homed" and e["axis"] == 5 for e in doc["events"])


def test_ctrl_c_stops_jog(capsys, monkeypatch, restores_handler):
    made = interrupt_at(monkeypatch, jog_cmd)
    rc = main(["jog", "--continuous", "5", "0", "0", "0", "0", "-5", "--duration", "2",
               "--json"])
    check_estop(capsys, rc, made)


def test_ctrl_c_stops_play(capsys, monkeypatch, restores_handler, tmp_path, make_chunks,
                           machine_cfg):
    stream = pytest.importorskip("tiarapost.stream")
    meta = stream.StreamMeta(sample_period_s=3e-4, jerk_mm_s3=1e9, accel_mm_s2=1e7,
                             vel_mm_s=1e5, interpolation="joint", machine_hash=machine_cfg.hash,
                             program_hash="0" * 64, program_name="test")
    path = tmp_path / "p.mcap"
    stream.write_stream(path, make_chunks(0.6), meta)
    made = interrupt_at(monkeypatch, play_cmd)
    rc = main(["play", str(path), "--json"])
    check_estop(capsys, rc, made)


def test_ctrl_c_before_anything_moves_is_an_ordinary_interrupt(monkeypatch,
                                                               restores_handler):
    from tiarapost.commands._runtime import EStopOnSigint

    with pytest.raises(KeyboardInterrupt):
        with EStopOnSigint():
            signal.raise_signal(signal.SIGINT)
