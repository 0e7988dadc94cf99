"""Hours-long plays hold bounded memory: the loop-cost histogram (runtime/loopcost.py), the
simulator's output-call ring (``SimBackend.io_log``), the run log's compact scene rows."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings, strategies as st

from tiarapost.runtime.backends.sim import IO_LOG_KEEP, SimBackend
from tiarapost.runtime.loopcost import COST_BIN_NS, COST_BINS, LoopCosts

#: a percentile over bin midpoints is within half a bin of the exact one (µs)
HALF_BIN_US = 0.5 * COST_BIN_NS * 1e-3 + 1e-9


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 3 * COST_BINS * COST_BIN_NS), min_size=1, max_size=400),
       st.lists(st.floats(0, 100), min_size=1, max_size=4))
def test_percentiles_match_numpy_within_half_a_bin(costs_ns, qs):
    lc = LoopCosts()
    for c in costs_ns:
        lc.add(c)
    assert lc.count() == len(costs_ns)
    ours = lc.percentiles_us(qs)
    exact = np.percentile(np.asarray(costs_ns, float), qs) * 1e-3
    assert np.all(np.abs(np.asarray(ours) - exact) <= HALF_BIN_US), (ours, exact)


def test_no_costs_no_percentiles_and_slow_cycles_kept_exactly():
    lc = LoopCosts()
    assert lc.percentiles_us() is None and lc.count() == 0
    lc.add(5_000_000)                          # 5 ms: beyond the bins, kept as it is
    assert lc.percentiles_us((50,)) == [5000.0] and len(lc.hist) == COST_BINS


def test_the_servo_core_counts_every_cycle_in_the_histogram(machine_cfg):
    from tiarapost.runtime.config import RuntimeConfig
    from tiarapost.runtime.servo import ServoCore

    b = SimBackend(servo=machine_cfg.servo)
    core = ServoCore(b, machine_cfg.servo, RuntimeConfig(following_error_limit_mm=1e6))
    sp = [float(c) for c in b.read()[0]]
    for _ in range(500):
        assert core.cycle(sp) is None
    assert core.costs.count() == 500
    cost = core.loop_cost_us()
    assert set(cost) == {"p50", "p99"} and 0 < cost["p50"] <= cost["p99"]


def test_the_simulator_keeps_the_last_output_calls_only():
    b = SimBackend()
    n = IO_LOG_KEEP + 1000
    for k in range(n):
        b.write_dacs((k % 4096,) * 6)
    b.set_brakes(True)
    log = b.io_log
    assert len(log) == IO_LOG_KEEP
    assert log[-1][1:] == ("brake_hold", True)
    assert log[-2][2] == ((n - 1) % 4096,) * 6
