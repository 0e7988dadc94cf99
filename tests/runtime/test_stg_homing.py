"""Homing and play through the STG-II driver against the card emulator with simulated axes
behind it (index latch, limit/home inputs, encoders): §4.7.2 end to end on the card path."""
import json

import numpy as np
import pytest

from tiarapost.cli import main
from tiarapost.runtime import RuntimeConfig
from tiarapost.runtime.backends.card_emulator import CardEmulator
from tiarapost.runtime.backends.sim import SimBackend
from tiarapost.runtime.backends.stg import StgBackend
from tiarapost.runtime.homing import home
from tiarapost.runtime.play import run_stream

from .conftest import stream_meta

BASE = 0x300
FAST = RuntimeConfig(home_speed_mm_s=40.0)
START = [3.0, 4.0, 5.0, 3.5, 2.5, 4.5]   # inside the pre-home zone, near home to keep it short


def card_with_axes(servo, start=START):
    machine = SimBackend(servo=servo, initial_mm=start, homed=False)
    card = CardEmulator(BASE, machine=machine)
    return card, machine, StgBackend(port=card)


def test_index_latch_arms_latches_and_clears(servo):
    card, machine, drv = card_with_axes(servo)
    drv.open()
    assert card.index_enable == 0 and card.index_latch == 0      # init disarms every latch
    assert drv.index_seen(2) is False                              # first call arms
    assert card.index_enable == 1 << 2
    machine._index_flag[2] = True                                  # an index pulse passes
    machine._index_flag[3] = True                                  # not armed: not latched
    card.advance(0.0)
    assert card.index_latch == 1 << 2
    assert drv.index_seen(2) is True and card.index_latch == 0    # read clears, re-arms
    assert card.index_enable == 1 << 2 and drv.index_seen(2) is False


def test_closed_loop_homing_through_the_driver(servo):
    card, machine, drv = card_with_axes(servo)
    r = home(drv, servo, FAST)
    assert r.completed, r.events[-1]
    # home = the first index after leaving the switch = simulator x 0; the card counts from
    # where its init reset the counters (the start position)
    zero = [machine.count_offset[i] + int(np.floor(START[i] * servo.counts_per_mm))
            for i in range(6)]
    expect = [machine.count_offset[i] - zero[i] for i in range(6)]
    assert np.allclose(r.home_offset_counts, expect, atol=3)
    assert np.allclose(machine.positions_mm(), 0.0, atol=0.02)
    homed = [e["axis"] for e in r.events if e["kind"] == "homed"]
    assert homed == list(range(6))
    seq = [(e["kind"], e.get("axis")) for e in r.events if e["kind"] in ("homing", "homed")]
    for i in range(5):
        assert seq.index(("homed", i)) < seq.index(("homing", i + 1))
    assert card.brakes_hold() and not any(card.amp_enabled())


def test_homing_outside_the_pre_home_zone_stops_on_the_card(servo):
    start = list(START)
    start[1] = 30.0
    card, machine, drv = card_with_axes(servo, start)
    r = home(drv, servo, RuntimeConfig(home_speed_mm_s=80.0, pre_home_zone_mm=5.0), order=[1])
    assert r.stopped_by == "homing" and "pre-home zone" in r.events[-1]["detail"]
    assert card.brakes_hold() and not any(card.amp_enabled())
    assert all(card.dac_volts(ch) == 0.0 for ch in range(6))


def test_homed_then_play_stays_armed(servo, make_chunks):
    card, machine, drv = card_with_axes(servo)
    h = home(drv, servo, FAST, keep_armed=True)
    assert h.completed and h.core is not None and any(card.amp_enabled())
    assert not card.brakes_hold()                        # armed: the loop holds home
    r = run_stream(make_chunks(0.3, x0=0.0, amp=2.0), drv, servo, FAST, core=h.core,
                   opened=True, armed=True)
    assert r.completed and r.cycles == 1000
    assert max(r.max_following_error_counts) < 60
    assert card.brakes_hold() and not any(card.amp_enabled())


def test_armed_refusal_ends_safe(servo, make_chunks):
    card, machine, drv = card_with_axes(servo)
    h = home(drv, servo, FAST, keep_armed=True)
    r = run_stream(make_chunks(0.3, x0=50.0), drv, servo, FAST, core=h.core, opened=True,
                   armed=True)
    assert r.refused and "jog there first" in r.refused
    assert card.brakes_hold() and not any(card.amp_enabled())


@pytest.fixture
def near_home(tmp_path, make_chunks, machine_cfg):
    stream = pytest.importorskip("tiarapost.stream")
    meta = stream_meta(machine_cfg)

    def write(x0):
        path = tmp_path / f"s{x0}.mcap"
        stream.write_stream(path, make_chunks(0.3, x0=x0, amp=2.0), meta)
        return str(path)
    return write


def cli(capsys, *argv):
    rc = main([*argv, "--json"])
    out = capsys.readouterr()
    return rc, (json.loads(out.out) if out.out.strip() else None), out.err


def test_cli_home_on_the_emulated_card(capsys):
    rc, doc, _ = cli(capsys, "home", "--backend", "stg", "--stg-port", "emulate",
                     "--start", *map(str, START), "--speed", "40")
    assert rc == 0 and doc["completed"]
    assert np.allclose(doc["positions_mm"], 0.0, atol=0.02)


def test_cli_play_stg_homes_then_plays(capsys, near_home):
    rc, doc, _ = cli(capsys, "play", near_home(0.0), "--backend", "stg", "--stg-port",
                     "emulate", "--start", *map(str, START), "--home-speed", "40")
    assert rc == 0 and doc["completed"] and doc["cycles"] == 1000
    kinds = [e["kind"] for e in doc["events"]]
    assert kinds.count("homed") == 6 and kinds.count("arm") == 1   # armed once, throughout
    assert kinds.index("homed") < kinds.index("finished")


def test_cli_play_stg_approach(capsys, near_home):
    path = near_home(8.0)
    rc, doc, err = cli(capsys, "play", path, "--backend", "stg", "--stg-port", "emulate",
                       "--start", *map(str, START), "--home-speed", "40")
    assert rc == 1 and "add --approach" in doc["refused"]
    rc, doc, _ = cli(capsys, "play", path, "--backend", "stg", "--stg-port", "emulate",
                     "--start", *map(str, START), "--home-speed", "40", "--approach",
                     "--approach-speed", "40")
    assert rc == 0 and doc["completed"] and doc["cycles"] == 1000


def test_cli_without_a_card_fails_cleanly(capsys, tmp_path, near_home):
    empty = tmp_path / "not-a-port"
    empty.write_bytes(b"")
    for argv in (["home"], ["play", near_home(0.0)]):
        for port in (str(tmp_path / "absent"), str(empty)):
            rc = main([*argv, "--backend", "stg", "--stg-port", port])
            err = capsys.readouterr().err
            assert rc == 1 and "stg backend" in err and "Traceback" not in err
