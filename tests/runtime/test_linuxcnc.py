"""play --backend linuxcnc and hal-config through LinuxCNC's real HAL (POSIX mode, as root via
RTAPI_UID in a private IPC namespace); skipped where LinuxCNC is not installed.

POSIX non-real-time HAL is not real-time: on a loaded 2-core machine the servo thread starts
late (periods up to ~10 ms measured here) and catches up. The simulated plant integrates with
the nominal period, so the run itself is unaffected; what the tests tolerate is wall-clock slack
only: no test asserts a time, a run may take seconds longer than its stream.
"""
import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from tiarapost import stream
from tiarapost.runtime.hal import config as hc
from tiarapost.runtime.hal.session import HAL_PROCESS_NAMES, HalSession, available, hal_processes

from .conftest import T, _chunks, at_rest_shape, stream_meta

pytestmark = pytest.mark.skipif(available() is not None, reason=available() or "")
B = hc.BIT
CPM = 409.6
#: the HAL simulation has no friction, stiction or encoder quantisation: it follows within a
#: count where the built-in simulator needs ~20; both must stay far inside the 2048-count limit
HAL_FE_BOUND_COUNTS = 10.0
#: halsampler prints floats with 6 decimals: "sample-exact" is equality to that print
PRINT_TOL_MM = 5e-7 + 1e-9
AMP = np.array([20.0, -15.0, 10.0, 12.0, -8.0, 25.0])


@pytest.fixture(autouse=True)
def no_hal_left(tmp_path, monkeypatch):   # tmp_path first: its base is not under d
    """Each test's HAL sessions live under their own TMPDIR (traversable by RTAPI_UID's
    user); none of their programs may be left running afterwards."""
    d = tempfile.mkdtemp(prefix="tiarapost-test-hal-")
    os.chmod(d, 0o755)
    monkeypatch.setenv("TMPDIR", d)
    monkeypatch.setattr(tempfile, "tempdir", d)
    yield
    deadline = time.monotonic() + 5.0
    while _left(d) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = _left(d)
    shutil.rmtree(d, ignore_errors=True)
    assert left == []


def _left(d):
    """HAL programs still running from a tiarapost session under ``d``."""
    return hal_processes(f"{d}/tiarapost-hal-", names=HAL_PROCESS_NAMES, prefix=True)


def _write(path, machine, duration_s):
    t = np.arange(int(round(duration_s / T))) * T
    pos = 100.0 + at_rest_shape(t, 1.0)[:, None] * AMP
    stream.write_stream(path, _chunks(pos), stream_meta(machine))
    return pos


@pytest.fixture(scope="module")
def machine():
    from tiarapost.machine import load_machine

    return load_machine()


@pytest.fixture
def short(tmp_path, machine):
    path = tmp_path / "s.mcap"
    return path, _write(path, machine, 1.5)


def _play(tmp_path, mcap, *extra):
    r = subprocess.run([sys.executable, "-m", "tiarapost", "play", str(mcap), "--backend",
                        "linuxcnc", "--json", "--hal-samples", str(tmp_path / "rows.txt"), *extra],
                       cwd=tmp_path, capture_output=True, timeout=120)
    assert r.stdout, r.stderr.decode()
    return r.returncode, json.loads(r.stdout), np.loadtxt(tmp_path / "rows.txt", comments="#",
                                                          ndmin=2)


def _live(rows):
    st = rows[:, 19].astype(np.int64)
    return ((st & B["tiara-enable"]) != 0) & ((st & B["tiara-run"]) != 0)


def test_hal_config_files_load(tmp_path):
    """Both variants written by the CLI load in halcmd; the real one, with no E-stop input
    netted, keeps the latch in its stop state."""
    out = tmp_path / "cfg"
    out.mkdir()
    for extra in ([], ["--simulate"]):
        r = subprocess.run([sys.executable, "-m", "tiarapost", "hal-config", "-o", str(out),
                            *extra], cwd=tmp_path, capture_output=True, timeout=60)
        assert r.returncode == 0, r.stderr.decode()
    assert sorted(os.listdir(out)) == ["tiara-sim.hal", "tiara-sim.ini", "tiara.hal", "tiara.ini"]
    for hal, ini in ((hc.HAL_FILE, hc.INI_FILE), (hc.SIM_HAL_FILE, hc.SIM_INI_FILE)):
        s = HalSession(str(out / hal), str(out / ini))
        try:
            s.start()
            enable, estop = s.values("tiara-enable", "tiara-estop-ok")
            gain = float(s.values("pid.1.Pgain", kind="getp")[0])
        finally:
            s.close()
        assert enable == "FALSE"
        assert estop == ("TRUE" if hal == hc.SIM_HAL_FILE else "FALSE")
        assert gain == pytest.approx(0.0033 * CPM)   # Table 4.1 Kp, in V/mm


def test_play_is_sample_exact_and_follows(tmp_path, short, machine):
    """Every stream sample reaches the pid commands once, in order, equal to the stream; the
    simulated HAL axes follow within the bound, as the built-in simulator does."""
    from tiarapost.runtime import RuntimeConfig
    from tiarapost.runtime.backends.sim import SimBackend
    from tiarapost.runtime.play import run_stream

    mcap, pos = short
    code, doc, rows = _play(tmp_path, mcap, "--log", str(tmp_path / "run.mcap"))
    assert code == 0 and doc["completed"], (doc["refused"], doc["stopped_by"], doc["events"])
    with stream.open_stream(mcap) as reader:   # the setpoints as the stream holds them
        sp = np.concatenate([c.position for c in reader.chunks()])
    live = _live(rows)
    k = rows[live, 18].astype(int)
    played = k[k >= 0]
    assert np.array_equal(played, np.arange(len(pos)))
    assert np.abs(rows[live][k >= 0, 0:6] - sp).max() <= PRINT_TOL_MM
    assert doc["cycles"] == len(pos)
    hal_fe = max(doc["max_following_error_counts"])
    sim = run_stream(_chunks(pos), SimBackend(servo=machine.servo, initial_mm=pos[0]),
                     machine.servo, RuntimeConfig(stroke_mm=tuple(machine.stroke)))
    assert sim.completed
    assert hal_fe <= HAL_FE_BOUND_COUNTS and max(sim.max_following_error_counts) < 100
    kinds = [e["kind"] for e in doc["events"]]
    assert kinds == ["arm", "brakes_released", "finished"]
    # the end: brakes on while holding, then amplifiers off and DACs 0 in the last row played
    st = rows[:, 19].astype(np.int64)
    last = np.flatnonzero((st & B["tiara-enable"]) != 0)[-1]
    assert not st[last] & B["tiara-amp-enable"] and not st[last] & B["tiara-brake-release"]
    assert np.all(rows[last, 12:18] == 0)
    from tiarapost.runtime.logread import check_run_log, read_run_log

    log = read_run_log(str(tmp_path / "run.mcap"))   # what halsampler saw, every 10th period
    assert check_run_log(log) is None and log.result["completed"] is True
    assert log.rows == pytest.approx((len(pos) + 3 * 167) / 10, abs=2)
    assert max(log.max_following_error_counts()) <= hal_fe + 0.1
    assert log.amplifiers_on.all() and log.brakes_hold[0] and not log.brakes_hold.all()
    hal = doc["realtime"]["hal"]
    assert hal["rows_sampled"] >= len(pos) and hal["sampler_overruns"] == 0


def _stop_row(rows):
    """Index of the row where the latch dropped (the first not-enabled row after the run)."""
    en = (rows[:, 19].astype(np.int64) & B["tiara-enable"]) != 0
    first = np.flatnonzero(en)[0]
    return first + np.flatnonzero(~en[first:])[0]


def test_amplifier_fault_on_a_hal_pin_stops_within_one_period(tmp_path, short):
    """The fault is set by ``halcmd sets`` from another process, so it can land in the middle
    of a period, after the safety chain has run: the latch then drops the next period (a
    driver writes its inputs at the top of the thread: on hardware, the same period)."""
    code, doc, rows = _play(tmp_path, short[0], "--fault", "amp_fault:axis=2:at=0.4")
    assert code == 1 and doc["stopped_by"] == "amp_fault"
    stop = next(e for e in doc["events"] if e["kind"] == "stop")
    assert stop["axis"] == 2
    j = _stop_row(rows)
    st = rows[:, 19].astype(np.int64)
    seen = np.flatnonzero(st & B["tiara-amp-fault-2"])[0]
    assert j - seen in (0, 1)
    for name in ("tiara-enable", "tiara-amp-enable", "tiara-brake-release"):
        assert not st[j] & B[name], name
    assert np.all(rows[j, 12:18] == 0)          # DACs 0 in the period of detection
    assert stop["hal_outputs"] == {"amplifiers_on": False, "brakes_hold": True,
                                   "stream_enable": False, "dac_V": [0.0] * 6}


def test_following_error_stops(tmp_path, short):
    """A 6 mm encoder jump on axis 3 (over the 5 mm limit) latches the stop."""
    code, doc, rows = _play(tmp_path, short[0], "--fault", "following_error:axis=3:at=0.3")
    assert code == 1 and doc["stopped_by"] == "following_error"
    stop = next(e for e in doc["events"] if e["kind"] == "stop")
    assert stop["axis"] == 3
    j = _stop_row(rows)
    assert abs(rows[j, 3] - rows[j, 9]) * CPM > 2048
    assert not rows[j, 19].astype(np.int64) & B["tiara-amp-enable"]


@contextlib.contextmanager
def _playing_armed(tmp_path, mcap):
    """``play --backend linuxcnc`` of ``mcap`` in a child, given once the sampled rows show
    the run going; killed at the end of the block if it is still running, whatever failed."""
    p = subprocess.Popen([sys.executable, "-m", "tiarapost", "play", str(mcap), "--backend",
                          "linuxcnc", "--json", "--hal-samples", str(tmp_path / "rows.txt")],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            tmp = [f for f in os.listdir(tmp_path) if f.startswith(".rows.txt.")]
            if tmp and _armed(tmp_path / tmp[0]):
                break
            assert p.poll() is None, p.communicate()
            time.sleep(0.05)
        yield p
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_sigterm_leaves_the_hal_outputs_safe(tmp_path, machine):
    mcap = tmp_path / "long.mcap"
    _write(mcap, machine, 8.0)
    with _playing_armed(tmp_path, mcap) as p:
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    doc = json.loads(out)
    assert p.returncode == 1 and doc["stopped_by"] == "estop", err.decode()
    stop = next(e for e in doc["events"] if e["kind"] == "stop")
    assert stop["detail"] == "SIGTERM"
    assert stop["hal_outputs"]["amplifiers_on"] is False
    assert stop["hal_outputs"]["brakes_hold"] is True
    rows = np.loadtxt(tmp_path / "rows.txt", comments="#", ndmin=2)
    j = _stop_row(rows)
    assert rows[j, 19].astype(np.int64) & B["tiara-stop-request"]
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".rows.txt.")]   # committed


#: how long the starvation test stops play: longer than the FIFO's rows last (4.9 s)
STARVE_S = 1.3 * hc.STREAM_DEPTH * T


def test_a_starved_play_does_not_underrun(tmp_path, machine):
    """``play`` itself gets no CPU (SIGSTOP) for longer than the FIFO holds: only C programs
    feed HAL, so the run completes sample-exact, no sampler row lost; play catches up."""
    mcap = tmp_path / "long.mcap"
    pos = _write(mcap, machine, 9.0)
    with _playing_armed(tmp_path, mcap) as p:
        p.send_signal(signal.SIGSTOP)
        time.sleep(STARVE_S)
        p.send_signal(signal.SIGCONT)
        out, err = p.communicate(timeout=120)
    doc = json.loads(out)
    assert p.returncode == 0 and doc["completed"], (doc["stopped_by"], doc["events"])
    rows = np.loadtxt(tmp_path / "rows.txt", comments="#", ndmin=2)
    k = rows[_live(rows), 18].astype(int)
    assert np.array_equal(k[k >= 0], np.arange(len(pos)))
    assert doc["realtime"]["hal"]["sampler_overruns"] == 0


def _armed(path) -> bool:
    try:
        lines = path.read_bytes().splitlines()[1:-1]
    except OSError:
        return False
    return any(int(ln.split()[-1]) & B["tiara-brake-release"] for ln in lines[-50:] if ln.strip())


#: the FIFO depth of the underrun test: 0.6 s of rows, so the starved feed runs dry quickly
UNDERRUN_DEPTH = 2048


def test_underrun_stops_the_run(machine):
    """halstreamer starved (SIGSTOP once it has filled the FIFO): the servo thread finds the
    FIFO empty while the run bit is up and latches the stop itself — no jump, no hold with
    the brakes released."""
    from tiarapost.commands._runtime import drive
    from tiarapost.runtime import RuntimeConfig
    from tiarapost.runtime.linuxcnc import HalBackend, play_on_hal

    n = 3 * UNDERRUN_DEPTH
    pos = 100.0 + at_rest_shape(np.arange(n) * T, 1.0)[:, None] * AMP
    with tempfile.TemporaryDirectory() as d:
        hc.write_config(d, machine, simulate=True)
        ini = os.path.join(d, hc.SIM_INI_FILE)
        with open(ini) as f:
            text = f.read().replace(f"STREAM_DEPTH = {hc.STREAM_DEPTH}",
                                    f"STREAM_DEPTH = {UNDERRUN_DEPTH}")
        with open(ini, "w") as f:
            f.write(text)
        backend = HalBackend(HalSession(os.path.join(d, hc.SIM_HAL_FILE), ini))
        starved = []

        def starve():   # SIGSTOP halstreamer once the FIFO is (nearly) full
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not starved:
                p = next((p for p in backend.procs if "halstreamer" in p.args), None)
                if p is not None and p.poll() is None and int(backend.session.values(
                        "streamer.0.curr-depth", kind="getp")[0]) >= 0.9 * UNDERRUN_DEPTH:
                    os.kill(p.pid, signal.SIGSTOP)
                    starved.append(p.pid)
                time.sleep(0.02)

        import threading

        th = threading.Thread(target=starve, daemon=True)
        th.start()
        rc = RuntimeConfig(stroke_mm=tuple(machine.stroke))
        chunks = _chunks(pos)
        res = drive(backend, lambda stop: play_on_hal(backend, stop, machine, rc, chunks[0],
                                                      iter(chunks), expected=n))
        th.join()
    assert starved
    assert res.stopped_by == "stream" and not res.completed, (res.refused, res.events)
    stop = next(e for e in res.events if e["kind"] == "stop")
    assert "underrun" in stop["detail"]
    assert stop["hal_outputs"]["amplifiers_on"] is False
    assert stop["hal_outputs"]["brakes_hold"] is True
    assert stop["hal_outputs"]["dac_V"] == [0.0] * 6
    assert 0 < res.cycles < UNDERRUN_DEPTH


def test_hal_attach_plays_and_leaves_the_users_hal_safe(tmp_path, short, machine):
    """``--hal-attach`` on a HAL instance the user started: the run completes sample-exact;
    afterwards only the user's own HAL process runs (nothing play started is left, no
    halstreamer/halsampler component stays registered), the FIFO is empty and the outputs are
    in the safe state, the latch in its stop state."""
    mcap, pos = short
    cfg = tmp_path / "cfg"
    cfg.mkdir()
    hc.write_config(cfg, machine, simulate=True)
    user = HalSession(str(cfg / hc.SIM_HAL_FILE), str(cfg / hc.SIM_INI_FILE))
    user.start()
    try:
        fifo = user.env["RTAPI_FIFO_PATH"]
        user.cmd(*(f"setp sim-fb.{i}.offset {float(pos[0, i])!r}" for i in range(6)))
        before = hal_processes(fifo, names=HAL_PROCESS_NAMES)
        assert [name for _, name in before] == ["rtapi_app"]
        r = subprocess.run(user.prefix + [sys.executable, "-m", "tiarapost", "play", str(mcap),
                                          "--backend", "linuxcnc", "--hal-attach", "--json",
                                          "--hal-samples", str(tmp_path / "rows.txt")],
                           cwd=tmp_path, env=user.env, capture_output=True, timeout=120)
        doc = json.loads(r.stdout)
        assert r.returncode == 0 and doc["completed"], (doc["refused"], r.stderr.decode())
        rows = np.loadtxt(tmp_path / "rows.txt", comments="#", ndmin=2)
        live = _live(rows)
        k = rows[live, 18].astype(int)
        assert np.array_equal(k[k >= 0], np.arange(len(pos)))
        with stream.open_stream(mcap) as reader:
            sp = np.concatenate([c.position for c in reader.chunks()])
        assert np.abs(rows[live][k >= 0, 0:6] - sp).max() <= PRINT_TOL_MM
        deadline = time.monotonic() + 5.0
        while hal_processes(fifo, names=HAL_PROCESS_NAMES) != before and \
                time.monotonic() < deadline:
            time.sleep(0.05)
        assert hal_processes(fifo, names=HAL_PROCESS_NAMES) == before
        comps = user.cmd("show comp")
        assert "halstreamer" not in comps and "halsampler" not in comps
        assert int(user.values("streamer.0.curr-depth", kind="getp")[0]) == 0
        names = ("tiara-enable", "tiara-amp-enable", "tiara-brake-release", "tiara-brake-hold",
                 "tiara-stop-request")
        assert user.values(*names) == ["FALSE", "FALSE", "FALSE", "TRUE", "TRUE"]
        assert [float(v) for v in user.values(*(f"tiara-dac-{i}" for i in range(6)))] == \
            [0.0] * 6
    finally:
        user.close()


def test_a_stream_with_a_gap_is_refused_before_hal_starts(machine, monkeypatch):
    """The rows file is written whole before HAL starts: a missing sample is a refusal with
    nothing started (no halcmd run, no HAL instance), not a stop in the middle of the run."""
    from tiarapost.commands._runtime import drive
    from tiarapost.runtime import RuntimeConfig
    from tiarapost.runtime.linuxcnc import HalBackend, play_on_hal

    pos = 100.0 + at_rest_shape(np.arange(2000) * T, 1.0)[:, None] * AMP
    chunks = _chunks(pos)
    del chunks[2]   # samples 1000-1499
    session = HalSession("never-loaded.hal")
    monkeypatch.setattr(session, "start", lambda: pytest.fail("HAL started"))
    monkeypatch.setattr(session, "cmd", lambda *a, **k: pytest.fail("halcmd run"))
    backend = HalBackend(session)
    rc = RuntimeConfig(stroke_mm=tuple(machine.stroke))
    res = drive(backend, lambda stop: play_on_hal(backend, stop, machine, rc, chunks[0],
                                                  iter(chunks), expected=len(pos)))
    assert res.refused and "sample 1000 missing" in res.refused and res.cycles == 0
    assert not os.path.exists(backend.workdir)
