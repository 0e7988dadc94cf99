"""Every watchdog of the safety chain, proven by fault injection into the simulator."""
import math

import numpy as np
import pytest

from tiarapost.errors import StreamError
from tiarapost.runtime import RuntimeConfig, run_stream
from tiarapost.runtime.backends.sim import SimBackend
from tiarapost.runtime.faults import EXPECTED_STOP, FaultSpec, parse_fault
from tiarapost.runtime.homing import home
from tiarapost.errors import RuntimeFault, UsageError

T = 3e-4
AT = 0.2   # fault time, s of run time (after arming ≈ 0.1 s)
T_FAULT = math.ceil(AT / T - 1e-9) * T   # the first cycle boundary at which it is present


def run(servo, chunks, faults=(), rc=None, x0=100.0, **kw):
    b = SimBackend(servo=servo, initial_mm=[x0] * 6, faults=faults)
    r = run_stream(chunks, b, servo, rc, faults=faults, **kw)
    return b, r


def stop_event(r):
    return next(e for e in r.events if e["kind"] == "stop")


def assert_safe_stop_order(b, t_stop):
    """Brakes on, DACs 0, amplifiers off — consecutive, in the same cycle, nothing after."""
    i = next(k for k, (t, op, v) in enumerate(b.io_log) if t == t_stop and op == "brake_hold"
             and v is True)
    ops = b.io_log[i:i + 3]
    assert [op for _, op, _ in ops] == ["brake_hold", "dac", "amp"]
    assert ops[1][2] == (0,) * 6 and ops[2][2] == (False,) * 6
    assert all(t == t_stop for t, _, _ in ops)
    assert len(b.io_log) == i + 3


@pytest.mark.parametrize("kind,latency_cycles", [
    ("limit", 4), ("amp_fault", 1), ("estop", 1), ("deadline", 5)])
def test_watchdog_inhibits_within_one_cycle_of_detection(servo, make_chunks, kind,
                                                          latency_cycles):
    f = FaultSpec(kind, axis=2, at_s=AT)
    b, r = run(servo, make_chunks(0.6), (f,))
    assert not r.completed and r.stopped_by == kind == EXPECTED_STOP[kind]
    ev = stop_event(r)
    # detection: amp fault / E-stop on the next read; limit after the 3-cycle debounce;
    # deadline once the budget (3 misses) is exceeded
    assert AT - 1e-9 <= ev["t_s"] <= T_FAULT + latency_cycles * T + 1e-9
    assert_safe_stop_order(b, b.t)
    if kind in ("limit", "amp_fault"):
        assert ev["axis"] == 2


def test_following_error_jam(servo, make_chunks):
    b, r = run(servo, make_chunks(0.6, amp=20.0), (FaultSpec("following_error", 3, AT),))
    assert r.stopped_by == "following_error" and stop_event(r)["axis"] == 3
    assert_safe_stop_order(b, b.t)


def test_encoder_glitch_trips_following_error_at_once(servo, make_chunks):
    b, r = run(servo, make_chunks(0.6), (FaultSpec("encoder_glitch", 1, AT),))
    assert r.stopped_by == "following_error" and stop_event(r)["axis"] == 1
    assert stop_event(r)["t_s"] <= T_FAULT + T + 1e-9


def test_soft_limit(servo, chunks_from_positions):
    n = 1500
    pos = np.full((n, 6), 1.0)
    pos[:, 4] = np.linspace(1.0, -2.0, n)          # below 0 − 0.5 mm margin, switch at −3
    b, r = run(servo, chunks_from_positions(pos), x0=1.0,
               rc=RuntimeConfig(following_error_limit_mm=50.0))
    assert r.stopped_by == "soft_limit" and stop_event(r)["axis"] == 4
    assert b.positions_mm()[4] > -1.0


def test_flickering_limit_line_does_not_stop_a_good_run(servo, make_chunks):
    b, r = run(servo, make_chunks(0.5), (FaultSpec("limit_flicker", 0, 0.0),))
    assert r.completed and r.stopped_by is None


def test_flicker_does_not_hide_a_real_trip(servo, make_chunks):
    faults = (FaultSpec("limit_flicker", 0, 0.0), FaultSpec("limit", 0, AT))
    b, r = run(servo, make_chunks(0.6), faults)
    assert r.stopped_by == "limit" and stop_event(r)["axis"] == 0


def test_stream_ends_early(servo, make_chunks):
    chunks = make_chunks(0.3)
    b, r = run(servo, chunks, expected_samples=2 * sum(len(c) for c in chunks))
    assert r.stopped_by == "stream" and "ended after" in stop_event(r)["detail"]
    assert_safe_stop_order(b, b.t)


def test_stream_unreadable_midway(servo, make_chunks):
    chunks = make_chunks(0.3)

    def bad():
        yield chunks[0]
        raise StreamError("chunk 1: CRC mismatch")

    b, r = run(servo, bad())
    assert r.stopped_by == "stream" and "CRC" in stop_event(r)["detail"]
    assert_safe_stop_order(b, b.t)


def test_stream_with_a_gap(servo, make_chunks):
    chunks = make_chunks(0.6)
    b, r = run(servo, [chunks[0], chunks[2]])
    assert r.stopped_by == "stream" and "missing" in stop_event(r)["detail"]


def test_platform_does_not_drop_after_a_stop(servo, make_chunks):
    b, r = run(servo, make_chunks(0.6), (FaultSpec("amp_fault", 2, AT),))
    x_stop = b.positions_mm()
    for _ in range(1000):                      # 0.3 s after the stop, motors off
        b.advance(T)
    drop = max(abs(a - s) for a, s in zip(b.positions_mm(), x_stop))
    p = b.axes[2]
    # the brake clearance (≈1 mm, §4.8 with the compensator) + the fall while it engages
    assert drop <= p.brake_clearance_mm + 0.5


def test_brakes_release_only_after_the_amplifiers_hold(servo, make_chunks):
    b, r = run(servo, make_chunks(0.3))
    ops = [(t, op, v) for t, op, v in b.io_log]
    t_amp = next(t for t, op, v in ops if op == "amp" and any(v))
    t_rel = next(t for t, op, v in ops if op == "brake_hold" and v is False)
    assert t_rel >= t_amp + RuntimeConfig().brake_release_delay_s - 1e-9
    assert r.completed
    # releasing the brakes does not drop axes 2/3: the loop catches the load at once
    assert max(r.max_following_error_counts) < 2000


def test_refused_start_writes_nothing_to_the_dacs(servo, make_chunks):
    b = SimBackend(servo=servo, initial_mm=[100.5] * 6)
    r = run_stream(make_chunks(0.3), b, servo)
    assert r.refused and "jog there first" in r.refused and not r.completed
    assert not any(op == "dac" for _, op, _ in b.io_log)
    assert not any(op == "amp" and any(v) for _, op, v in b.io_log)


def test_open_loop_homing_refused(servo):
    b = SimBackend(servo=servo, initial_mm=[5.0] * 6, homed=False)
    for mode in ("open_loop", "to_center"):
        with pytest.raises(RuntimeFault, match="refused"):
            home(b, servo, mode=mode)
    assert b.io_log == []


def test_parse_fault():
    assert parse_fault("limit:axis=3:at=1.5") == FaultSpec("limit", 3, 1.5)
    assert parse_fault("estop") == FaultSpec("estop", 0, 0.0)
    for bad in ("nope", "limit:axis=9", "limit:at=-1", "limit:foo=1"):
        with pytest.raises(UsageError):
            parse_fault(bad)


def test_velocity_feed_forward_cuts_the_lag(servo, make_chunks):
    _, with_ff = run(servo, make_chunks(0.6, amp=10.0))
    _, without = run(servo, make_chunks(0.6, amp=10.0),
                     rc=RuntimeConfig(velocity_ff=(0.0,) * 6))
    assert with_ff.completed and without.completed
    assert max(with_ff.max_following_error_counts) * 10 < max(without.max_following_error_counts)



from hypothesis import given, settings, strategies as st  # noqa: E402

from tiarapost.runtime.faults import KINDS  # noqa: E402
from tiarapost.samples import SampleChunk  # noqa: E402


def _smooth(duration_s=0.4, x0=100.0, amp=10.0):
    n = int(round(duration_s / T))
    t = np.arange(n) * T
    pos = x0 + amp * (1 - np.cos(2 * np.pi * t / duration_s))[:, None] / 2 * np.ones(6)
    vel = np.gradient(pos, T, axis=0)
    z, zi = np.zeros((n, 6)), np.zeros(n, np.int32)
    return [SampleChunk(0, pos, vel, z, z, zi, zi, z[:, :3], z[:, :3])]


@settings(max_examples=15, deadline=None)
@given(kind=st.sampled_from(KINDS), axis=st.integers(0, 5), at=st.floats(0.0, 0.3))
def test_any_fault_ends_in_the_safe_state_in_the_safe_order(servo, kind, axis, at):
    """Whatever is injected, whenever: the run completes or the expected watchdog stops it;
    it ends with brakes on, DACs 0, amplifiers off (a stop: in that order, in one cycle; a
    normal end: brakes first, DACs 0 and amplifiers off after the hold); and the brakes were never
    released while the amplifiers were off."""
    f = FaultSpec(kind, axis, at)
    b, r = run(servo, _smooth(), (f,))
    if r.completed:
        assert EXPECTED_STOP[kind] is None or at > 0.3 - 1e-9 or kind == "following_error"
    else:
        assert r.stopped_by == EXPECTED_STOP[kind]
    last = [(op, v) for _, op, v in b.io_log[-3:]]
    assert last[1:] == [("dac", (0,) * 6), ("amp", (False,) * 6)]
    if not r.completed:          # a stop: all three in one cycle, brakes first
        assert last[0] == ("brake_hold", True)
    assert [v for _, op, v in b.io_log if op == "brake_hold"][-1] is True
    amps_on = False
    for _, op, v in b.io_log:
        if op == "amp":
            amps_on = all(v)
        if op == "brake_hold" and v is False:
            assert amps_on
