"""PID eq (4.1) and the simulator plant: the Table 4.1 step responses are the oracle."""
import pytest

from tiarapost.runtime import plant
from tiarapost.runtime.backends.sim import SimBackend
from tiarapost.runtime.pid import PID
from tiarapost.runtime.plant import (IDENTIFIED, TABLE_4_1, AxisParams, AxisState, default_axes,
                                     step_axis, step_response)

#: Tolerance achieved (docs/runtime.md): rise time within 1 % (asserted 2 %), overshoot within
#: 1 count (achieved: exact), steady-state error within 8 counts 1 s after the step.
RISE_REL_TOL = 0.02
OVERSHOOT_TOL_COUNTS = 1
ESS_TOL_COUNTS = 8


def test_eq_4_1_by_hand():
    pid = PID([2.0] * 6, [0.5] * 6, [0.1] * 6, [3.0] * 6, [0.01] * 6, [0.001] * 6)
    out = [0.0] * 6
    pid.update([10.0] * 6, [8.0] * 6, [100.0] * 6, [1000.0] * 6, out)
    # E=2, IE=2, AV=2-0
    assert out[0] == pytest.approx(2 * 2 + 0.1 * 2 + 0.5 * 2 + 0.01 * 100 + 0.001 * 1000)
    pid.update([10.0] * 6, [9.0] * 6, [0.0] * 6, [0.0] * 6, out)
    # E=1, IE=min(3, 3)=3, AV=1-2
    assert out[0] == pytest.approx(2 * 1 + 0.1 * 3 + 0.5 * -1)
    pid.update([0.0] * 6, [100.0] * 6, [0.0] * 6, [0.0] * 6, out)
    assert pid.ie[0] == -3.0          # integration limit eI, both signs


@pytest.mark.parametrize("axis", range(6))
def test_step_response_matches_table_4_1(axis, servo):
    rise_t, over_t = TABLE_4_1[axis]
    p = default_axes()[axis]
    rise, over, ess, _ = step_response(p, servo.Kp[axis], servo.Kd[axis], servo.Ki[axis],
                                       IDENTIFIED[axis][1] / servo.Ki[axis], run_s=1.0)
    assert rise == pytest.approx(rise_t, rel=RISE_REL_TOL)
    assert abs(over - over_t) <= OVERSHOOT_TOL_COUNTS
    assert abs(ess) <= ESS_TOL_COUNTS
    assert 0.125 <= rise <= 0.17 and 3 <= over <= 9     # the table's ranges


def test_gravity_share_axes_2_and_3_carry_most():
    g = [a.gravity_N for a in default_axes()]
    assert min(g[2], g[3]) > max(g[0], g[1], g[4], g[5])


def test_brake_holds_within_its_clearance():
    p = AxisParams(Kv_mm_s_per_V=20.0, gravity_N=200.0)
    s = AxisState(100.0)
    for _ in range(3000):                     # 0.9 s, amplifier off, brake on
        step_axis(p, s, 0.0, False, True, 3e-4)
    a_mm_s2 = (p.gravity_N - p.coulomb_N) / p.mass_kg * 1e3
    fall_before_engaged = 0.5 * a_mm_s2 * p.brake_delay_s ** 2 + a_mm_s2 * p.brake_delay_s * 3e-4
    assert 100.0 < s.x <= 100.0 + fall_before_engaged + p.brake_clearance_mm + 1e-9
    s2 = AxisState(100.0)
    for _ in range(300):                      # brake released: it falls
        step_axis(p, s2, 0.0, False, False, 3e-4)
    assert s2.x > 100.0 + 5 * p.brake_clearance_mm


def test_coulomb_friction_holds_small_loads():
    p = AxisParams(Kv_mm_s_per_V=20.0, gravity_N=10.0, coulomb_N=20.0)
    s = AxisState(50.0)
    for _ in range(1000):
        step_axis(p, s, 0.0, False, False, 3e-4)
    assert s.x == 50.0


def test_current_limit_raises_the_amplifier_fault():
    p = AxisParams(Kv_mm_s_per_V=20.0)
    s = AxisState(50.0)
    s.jammed = True
    for _ in range(int(0.3 / 3e-4)):
        step_axis(p, s, 10.0, True, False, 3e-4)
    assert s.fault


def test_quantisation():
    lsb = 20.0 / 8192
    assert plant.dac_volts(lsb * 0.4) == 0.0 and plant.dac_volts(lsb * 0.6) == lsb
    assert plant.dac_volts(99.0) == pytest.approx(4095 * lsb)
    b = SimBackend(initial_mm=[1.0 / 409.6 * 0.99] * 6)
    assert b.read()[0] == [0] * 6             # 8192 counts per rev, floor


def test_simulator_is_deterministic(servo, make_chunks):
    from tiarapost.runtime import run_stream

    runs = []
    for _ in range(2):
        b = SimBackend(servo=servo, initial_mm=[100.0] * 6)
        r = run_stream(make_chunks(0.3), b, servo)
        runs.append((r.max_following_error_counts, b.positions_mm(), r.cycles))
    assert runs[0] == runs[1]


def test_pid_quantising_pass_equals_update_then_rounding():
    """The servo core's one-pass eq (4.1) + DAC quantisation gives the same volts, codes and
    state as the plain update followed by rounding and clamping."""
    import random

    rnd = random.Random(4)
    gains = ([0.0016, 0.0033, 0.002, 0.002, 0.00128, 0.0006], [1e-4] * 6,
             [4e-7, 3e-6, 3e-6, 3e-6, 1e-5, 1e-5], [3e4] * 6, [0.05] * 6, [0.001] * 6)
    a, b = PID(*gains), PID(*gains)
    per_V, m = 409.6, 4095
    for _ in range(200):
        sp = [rnd.uniform(-1e4, 1e4) for _ in range(6)]
        act = [rnd.uniform(-1e4, 1e4) for _ in range(6)]
        vel = [rnd.uniform(-300, 300) for _ in range(6)]
        acc = [rnd.uniform(-3e3, 3e3) for _ in range(6)]
        ua, ub, codes = [0.0] * 6, [0.0] * 6, [0] * 6
        a.update(sp, act, vel, acc, ua)
        b.update(sp, act, vel, acc, ub, codes, per_V, m)
        assert ua == ub and a.ie == b.ie and a.e_prev == b.e_prev
        assert codes == [max(-m, min(m, round(v * per_V))) for v in ua]
        assert all(type(c) is int for c in codes)
