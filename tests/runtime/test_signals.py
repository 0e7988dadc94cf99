"""Every way a run can end goes through one stop path (docs/runtime.md, "How a run ends").

SIGINT, SIGTERM, SIGHUP and SIGQUIT are E-stop requests in play, home and jog: the next cycle
inhibits — brakes on, DACs 0, amplifiers off, in that order — the JSON document is printed, the
run log is complete (its result record written), and the previous handlers come back. A signal
before anything moves refuses the run; an exception in the loop stops it in the stop order."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tiarapost.cli import main
from tiarapost.commands import home as home_cmd
from tiarapost.commands import jog as jog_cmd
from tiarapost.commands import play as play_cmd
from tiarapost.commands._runtime import STOP_SIGNALS
from tiarapost.runtime.backends.card_emulator import CardEmulator
from tiarapost.runtime.log import RESULT_METADATA

from .conftest import stream_meta

SIGNAL_CYCLE = 600     # after arming (334 cycles), while moving
T = 3e-4
ALL = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT]


def signal_at(monkeypatch, module, signum=signal.SIGINT, cycle=SIGNAL_CYCLE):
    """Make ``module``'s backend raise a real ``signum`` in the process at simulator ``cycle``."""
    made = []
    real = module.make

    def make(*a, **k):
        b = real(*a, **k)
        advance = b.advance

        def advance_then_signal(dt):
            advance(dt)
            if b.cycle == cycle:
                signal.raise_signal(signum)
        b.advance = advance_then_signal
        made.append(b)
        return b
    monkeypatch.setattr(module, "make", make)
    return made


def stop_order_ok(io_log, after_t=0.05):
    """The first stop after ``after_t``: brake hold, DACs 0, amplifiers off; nothing moves
    after it."""
    i = next(k for k, (t, op, v) in enumerate(io_log) if op == "brake_hold" and v is True
             and t > after_t)
    ops = io_log[i:i + 3]
    assert [op for _, op, _ in ops] == ["brake_hold", "dac", "amp"]
    assert ops[1][2] == (0,) * 6 and ops[2][2] == (False,) * 6
    assert not any(op == "dac" and any(v) for _, op, v in io_log[i:])
    assert not any(op == "amp" and any(v) for _, op, v in io_log[i:])
    assert not any(op == "brake_hold" and not v for _, op, v in io_log[i:])


def check_estop(capsys, rc, made, signum=signal.SIGINT):
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and not doc["completed"] and doc["stopped_by"] == "estop"
    stop = next(e for e in doc["events"] if e["kind"] == "stop")
    assert stop["detail"] == signal.Signals(signum).name
    t_sig = SIGNAL_CYCLE * T
    assert t_sig < stop["t_s"] + 1e-9 <= t_sig + 2 * T      # the next cycle
    stop_order_ok(made[0].io_log)
    return doc


def read_log(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f)
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        events = [json.loads(m.data) for _s, c, m in r.iter_messages()
                  if c.topic == "/runtime/events"]
    return meta, events


@pytest.fixture
def restores_handlers():
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    yield
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


@pytest.fixture
def stream_file(tmp_path, make_chunks, machine_cfg):
    stream = pytest.importorskip("tiarapost.stream")
    meta = stream_meta(machine_cfg)

    def write(duration_s=0.6, name="p.mcap", **kw):
        path = tmp_path / name
        stream.write_stream(path, make_chunks(duration_s, **kw), meta)
        return path
    return write


@pytest.mark.parametrize("signum", ALL, ids=lambda s: signal.Signals(s).name)
def test_every_signal_stops_play_with_json_and_log(capsys, monkeypatch, restores_handlers,
                                                    stream_file, tmp_path, signum):
    path = stream_file()
    made = signal_at(monkeypatch, play_cmd, signum)
    log = tmp_path / "run.mcap"
    rc = main(["play", str(path), "--log", str(log), "--json"])
    check_estop(capsys, rc, made, signum)
    meta, events = read_log(log)
    result = meta[RESULT_METADATA]
    assert json.loads(result["completed"]) is False and result["stopped_by"] == "estop"
    assert [e["kind"] for e in events][-1] == "stop"
    assert not [p for p in os.listdir(tmp_path) if p.endswith((".tmp", ".part"))]


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM],
                         ids=lambda s: signal.Signals(s).name)
def test_signals_stop_home(capsys, monkeypatch, restores_handlers, signum):
    made = signal_at(monkeypatch, home_cmd, signum)
    rc = main(["home", "--start", "3", "4", "5", "3", "2", "4", "--speed", "40", "--json"])
    doc = check_estop(capsys, rc, made, signum)
    assert not any(e["kind"] == "homed" and e["axis"] == 5 for e in doc["events"])


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGHUP],
                         ids=lambda s: signal.Signals(s).name)
def test_signals_stop_jog(capsys, monkeypatch, restores_handlers, signum):
    made = signal_at(monkeypatch, jog_cmd, signum)
    rc = main(["jog", "--continuous", "5", "0", "0", "0", "0", "-5", "--duration", "2",
               "--json"])
    check_estop(capsys, rc, made, signum)


def test_signal_on_the_card_emulator_leaves_it_safe(capsys, monkeypatch, restores_handlers,
                                                    stream_file):
    """SIGTERM during ``play --backend stg --stg-port emulate --approach``: the last
    register writes are brakes hold (D0 high) → DACs 0 V → amplifiers off (port A)."""
    from tiarapost.runtime.backends import stg

    path = stream_file(0.6, x0=8.0, amp=2.0)
    cards, calls = [], [0]
    real_advance = CardEmulator.advance

    def advance(self, dt):
        real_advance(self, dt)
        if not cards:
            cards.append(self)
        calls[0] += 1
        if calls[0] == 19000:    # homing done (~17900 cycles at 40 mm/s): approaching
            signal.raise_signal(signal.SIGTERM)
    monkeypatch.setattr(CardEmulator, "advance", advance)
    real_init = CardEmulator.__init__           # the CLI's emulator keeps no write record
    monkeypatch.setattr(CardEmulator, "__init__",
                        lambda self, *a, **k: real_init(self, *a, **{**k, "record": True}))
    rc = main(["play", str(path), "--backend", "stg", "--stg-port", "emulate", "--start",
               "3", "4", "5", "3.5", "2.5", "4.5", "--home-speed", "40", "--approach",
               "--approach-speed", "40", "--json"])
    doc = json.loads(capsys.readouterr().out)
    card = cards[0]
    assert rc == 1 and doc["stopped_by"] == "estop", doc.get("refused")
    assert card.brakes_hold() and not any(card.amp_enabled())
    assert all(card.dac_volts(ch) == 0.0 for ch in range(8))
    # the stop sequence: the first brake-hold write after the signal, then the six DACs
    # to 0 V, then port A with every amplifier off; nothing after it releases or enables
    # (``writes`` holds offsets from the card base; counter commands left out)
    outputs = [w for w in card.writes if w[0] in (stg.PORT_D, stg.PORT_A)
               or stg.DAC_0 <= w[0] < stg.DAC_0 + 16]
    released = max(k for k, (a, v, hold) in enumerate(outputs)
                   if a == stg.PORT_D and not v & 1)    # the last brake release
    i = next(k for k in range(released, len(outputs))
             if outputs[k][0] == stg.PORT_D and outputs[k][1] & 1)
    assert outputs[i][2] and not any(w[0] == stg.PORT_A and w[1] for w in outputs[i:])
    dacs = outputs[i + 1:i + 7]
    assert [w[0] for w in dacs] == [stg.DAC_0 + 2 * ch for ch in range(6)]
    assert all(w[1] == stg.DAC_ZERO for w in dacs)
    assert outputs[i + 7][0] == stg.PORT_A and outputs[i + 7][1] == 0
    assert all(w[1] == stg.DAC_ZERO for w in outputs[i:] if stg.DAC_0 <= w[0] < stg.DAC_0 + 16)
    assert all(hold for _a, _v, hold in outputs[i:])


def test_signal_before_anything_moves_refuses(capsys, monkeypatch, restores_handlers,
                                              stream_file, tmp_path):
    """SIGTERM while the stream is being verified: refused, JSON, a complete log."""
    from tiarapost.runtime import play as rt_play

    real = rt_play.check_stream

    def check_then_term(*a, **k):
        signal.raise_signal(signal.SIGTERM)
        return real(*a, **k)
    monkeypatch.setattr(rt_play, "check_stream", check_then_term)
    log = tmp_path / "run.mcap"
    rc = main(["play", str(stream_file()), "--log", str(log), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and "SIGTERM" in doc["refused"] and doc["cycles"] == 0
    meta, _ = read_log(log)
    assert "SIGTERM" in meta[RESULT_METADATA]["refused"]


def test_signal_while_the_backend_opens_is_held_until_the_core_stops(capsys, monkeypatch,
                                                                     restores_handlers):
    """A signal that arrives before the servo core exists (e.g. during the card's init
    sequence) never interrupts an I/O sequence: it is handed to the core, whose first
    cycle inhibits."""
    real = jog_cmd.make

    def make(*a, **k):
        b = real(*a, **k)
        real_open = b.open

        def open_with_signal():
            signal.raise_signal(signal.SIGTERM)    # mid-init
            real_open()
        b.open = open_with_signal
        return b
    monkeypatch.setattr(jog_cmd, "make", make)
    rc = main(["jog", "--incremental", "1", "0", "0", "0", "0", "0", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and doc["stopped_by"] == "estop" and doc["cycles"] == 0
    kinds = [e["kind"] for e in doc["events"]]
    assert "brakes_released" not in kinds


def test_exception_in_the_loop_stops_safely(capsys, monkeypatch, restores_handlers,
                                            stream_file, tmp_path):
    made = []
    real = play_cmd.make

    def make(*a, **k):
        b = real(*a, **k)
        read = b.read

        def failing_read():
            if b.cycle == SIGNAL_CYCLE:
                raise OSError(5, "Input/output error")
            return read()
        b.read = failing_read
        made.append(b)
        return b
    monkeypatch.setattr(play_cmd, "make", make)
    log = tmp_path / "run.mcap"
    rc = main(["play", str(stream_file()), "--log", str(log), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 1 and doc["stopped_by"] == "error"
    stop = [e for e in doc["events"] if e["kind"] == "stop"][-1]
    assert "Input/output error" in stop["detail"]
    stop_order_ok(made[0].io_log)
    assert read_log(log)[0][RESULT_METADATA]["stopped_by"] == "error"


@pytest.mark.parametrize("argv, message", [
    (["--log", "/nonexistent/dir/run.mcap"], "does not exist"),
    (["--log", "."], "directory"),
    (["--start", "nan", "0", "0", "0", "0", "0"], "finite"),
    (["--fault", "limit:at=nan"], "bad value"),
    (["--fault", "limit:at=inf"], "bad value"),
])
def test_bad_motion_arguments_refused_before_anything(capsys, stream_file, argv, message):
    rc = main(["play", str(stream_file()), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err


def test_sigterm_to_a_real_process(tmp_path, stream_file):
    """``kill -TERM`` a ``tiarapost play`` process while it plays: exit 1, the JSON document
    says estop/SIGTERM, the run log is complete, no temp file is left."""
    path = stream_file(60.0, x0=100.0, amp=20.0)
    log = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tiarapost.cli", "play", str(path),
                             "--log", str(log), "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path)   # the installed package, not the checkout's sources
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:   # wait until it logs rows
            tmps = [p for p in os.listdir(tmp_path) if p.startswith(".run.mcap.")]
            if tmps and os.path.getsize(tmp_path / tmps[0]) > 100_000:
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    doc = json.loads(out)
    assert proc.returncode == 1, err
    assert doc["stopped_by"] == "estop" and doc["cycles"] > 0
    assert [e for e in doc["events"] if e["kind"] == "stop"][-1]["detail"] == "SIGTERM"
    assert read_log(log)[0][RESULT_METADATA]["stopped_by"] == "estop"
    assert not [p for p in os.listdir(tmp_path) if p.endswith((".tmp", ".part"))]


def test_a_failing_stop_step_does_not_skip_the_others(capsys, monkeypatch, restores_handlers,
                                                      stream_file):
    """The loop fails and so does the first brake command: the DACs still go to 0 and the
    amplifiers off, and the brakes are commanded again."""
    made = []
    real = play_cmd.make

    def make(*a, **k):
        b = real(*a, **k)
        read, set_brakes = b.read, b.set_brakes
        failed = []

        def failing_read():
            if b.cycle == SIGNAL_CYCLE:
                raise OSError(5, "Input/output error")
            return read()

        def brakes_fail_once(hold):
            if hold and b.cycle >= SIGNAL_CYCLE and not failed:
                failed.append(True)
                raise OSError(5, "Input/output error")
            set_brakes(hold)
        b.read, b.set_brakes = failing_read, brakes_fail_once
        made.append(b)
        return b
    monkeypatch.setattr(play_cmd, "make", make)
    rc = main(["play", str(stream_file()), "--json"])
    doc = json.loads(capsys.readouterr().out)
    b = made[0]
    assert rc == 1 and doc["stopped_by"] == "error"
    assert b.brake_hold and not any(b.enabled)
    assert [v for _t, op, v in b.io_log if op == "dac"][-1] == (0,) * 6
