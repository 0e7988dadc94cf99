"""Closed-loop homing from the pre-home zone (§4.7.2) and jogging (§4.9) on the simulator."""
import numpy as np
import pytest

from tiarapost.runtime import RuntimeConfig
from tiarapost.runtime.backends.sim import SimBackend
from tiarapost.runtime.faults import FaultSpec
from tiarapost.runtime.homing import home
from tiarapost.runtime.jog import jog, jog_profile

FAST = RuntimeConfig(home_speed_mm_s=40.0)
START = [3.0, 4.0, 5.0, 3.5, 2.5, 4.5]   # inside the pre-home zone, near home to keep it short


def test_homing_finds_every_home_one_axis_at_a_time(servo):
    b = SimBackend(servo=servo, initial_mm=START, homed=False)
    r = home(b, servo, FAST)
    assert r.completed, r.events[-1]
    # home = the first index pulse after the home switch = x 0 of the simulator
    # within 3 counts (7 µm) at this fast test speed: the count is read the cycle after the
    # index pulse; at the default 5 mm/s it is within 1 count
    assert np.allclose(r.home_offset_counts, b.count_offset, atol=3)
    assert np.allclose(b.positions_mm(), 0.0, atol=0.02)
    homed = [e["axis"] for e in r.events if e["kind"] == "homed"]
    assert homed == list(range(6))
    # one at a time: each axis starts seeking only after the previous one is homed
    seq = [(e["kind"], e.get("axis")) for e in r.events if e["kind"] in ("homing", "homed")]
    for i in range(5):
        assert seq.index(("homed", i)) < seq.index(("homing", i + 1))


def test_homing_outside_the_pre_home_zone_stops(servo):
    rc = RuntimeConfig(home_speed_mm_s=80.0, pre_home_zone_mm=5.0)
    start = list(START)
    start[1] = 30.0
    b = SimBackend(servo=servo, initial_mm=start, homed=False)
    r = home(b, servo, rc, order=[1])
    assert r.stopped_by == "homing" and "pre-home zone" in r.events[-1]["detail"]


def test_other_limit_switch_during_homing_stops(servo):
    b = SimBackend(servo=servo, initial_mm=START, homed=False,
                   faults=(FaultSpec("limit", 4, 0.1),))
    r = home(b, servo, FAST, faults=b.faults)
    assert r.stopped_by == "limit"
    assert next(e for e in r.events if e["kind"] == "stop")["axis"] == 4


@pytest.mark.parametrize("mode,values,expect", [
    ("absolute", [101, 99, 102, 100, 98, 100.5], [101, 99, 102, 100, 98, 100.5]),
    ("incremental", [1, -1, 2, 0, -2, 0.5], [101, 99, 102, 100, 98, 100.5]),
])
def test_jog_moves_to_target(servo, mode, values, expect):
    b = SimBackend(servo=servo, initial_mm=[100.0] * 6)
    r = jog(b, servo, mode, values, speed_mm_s=20.0)
    assert r.completed
    # within the brake clearance after the motors let go (gravity side)
    assert np.allclose(b.positions_mm(), expect, atol=1.05)
    assert max(r.max_following_error_counts) < 2048


def test_jog_continuous(servo):
    T = servo.sample_period_s
    pos = jog_profile([100.0] * 6, "continuous", [5, 0, 0, 0, 0, -5], T, duration_s=0.3)
    assert pos[-1][0] == pytest.approx(100 + 5 * (0.3 + 0.2), abs=0.01)
    b = SimBackend(servo=servo, initial_mm=[100.0] * 6)
    r = jog(b, servo, "continuous", [5, 0, 0, 0, 0, -5], duration_s=0.3)
    assert r.completed and b.positions_mm()[0] > 101.5 and b.positions_mm()[5] < 98.5


def test_jog_outside_soft_limits_refused(servo):
    b = SimBackend(servo=servo, initial_mm=[100.0] * 6)
    r = jog(b, servo, "absolute", [100, 100, 100, 100, 100, 800])
    assert r.refused and "axis 5" in r.refused
    assert not any(op == "dac" for _, op, _ in b.io_log)


def test_home_result_carries_cycles_and_max_following_error(capsys):
    """Issue 15 item 4: `home` printed "completed:  cycles; max following error (counts) ". It
    now says it homed, in how long, and where the slides are."""
    from tiarapost.cli import main

    assert main(["home"]) == 0
    out, err = capsys.readouterr()
    err = out + err                      # results may move to stdout (issue 15 item 9)
    import re
    m = re.search(r"homed: all six axes in [\d.]+ s \((\d+) cycles\); slides at [-\d. ]+ mm "
                  r"from home; max following error \(counts\) \[([^\]]+)\]", err)
    assert m, err
    assert int(m.group(1)) > 0 and len(m.group(2).split(",")) == 6
    assert main(["home", "--json"]) == 0
    import json
    doc = json.loads(capsys.readouterr().out)
    assert doc["cycles"] > 0 and len(doc["max_following_error_counts"]) == 6
    assert all(e > 0 for e in doc["max_following_error_counts"])
