"""The timing law of §5.2–§5.4 against hand-computed cases and the thesis' own formulas."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from scurve_laws import (PiecewiseJerk, acceleration_times, blend_target_velocity, dv_max,
                         min_move_time, move_phases, time_parameters)

J, A, V = 400000.0, 10000.0, 600.0
BLU = 20.0 / 8192


def test_triangular_branch_by_hand():
    # Δv = 100 mm/s: t_s = sqrt(100/4e5) = 0.0158114 s < t_s,peak = a/J = 0.025 s (5.17, 5.18, 5.20)
    t = time_parameters(100.0, 1.0, J, A)
    assert t.t_s == pytest.approx(0.015811388300841896, rel=1e-12)
    assert t.t_l == 0.0
    assert t.t_a == pytest.approx(0.03162277660168379, rel=1e-12)
    assert t.t_c == pytest.approx(1.0 - 0.03162277660168379, rel=1e-12)   # 5.21


def test_trapezoidal_branch_by_hand():
    # Δv = 400 mm/s: sqrt(400/4e5) = 0.0316 > 0.025 → t_s = 0.025, t_l = 400/(4e5·0.025) − 0.025
    t = time_parameters(400.0, 1.0, J, A)
    assert (t.t_s, t.t_l) == pytest.approx((0.025, 0.015), rel=1e-12)        # 5.19
    assert t.t_a == pytest.approx(0.065, rel=1e-12)
    assert J * t.t_s == pytest.approx(A)                                       # a(t_s) = a_peak


def test_short_move_rules_by_hand():
    # 5.22 + 5.23: t_a = 0.0316 > t_m = 0.02, t_m/2 < t_s,peak → t_s = 0.01, t_l = 0, t_c = 0
    t = time_parameters(100.0, 0.02, J, A)
    assert (t.t_s, t.t_l, t.t_c, t.t_m) == pytest.approx((0.01, 0.0, 0.0, 0.02))
    # 5.22 + 5.24: t_a = 0.065 > t_m = 0.06, t_m/2 ≥ t_s,peak → t_s = 0.025, t_l = 0.01
    t = time_parameters(400.0, 0.06, J, A)
    assert (t.t_s, t.t_l, t.t_c) == pytest.approx((0.025, 0.01, 0.0))


def test_thesis_short_move_rule_exceeds_the_jerk_limit():
    # documented inconsistency: keeping v_c = p/t_m (eq 5.9) with a shortened t_s raises the jerk
    t = time_parameters(100.0, 0.02, J, A)
    jerk = 100.0 * t.jerk_scale                                                # eq 5.10
    assert jerk == pytest.approx(1.0e6) and jerk > J


def test_dv_max_includes_the_return_to_stop():
    v_prev = np.array([100.0, 0, 0, 0, 0, 0])
    v_c = np.array([90.0, -20, 0, 0, 0, 0])
    assert dv_max(v_c, v_prev) == 90.0                                         # |0 − v_c| wins
    assert dv_max(np.array([-50.0, 0, 0, 0, 0, 0]), v_prev) == 150.0            # |v_c − v_prev|


def _phase_states(v_prev, v_c, times):
    durs, jerk = move_phases(np.array([v_prev]), np.array([v_c]), times, stop=True)
    prof, end = PiecewiseJerk.integrate(0.0, durs, jerk, np.zeros(1), np.array([v_prev]),
                                        np.zeros(1))
    return prof, end


@pytest.mark.parametrize("v_prev,v_c,t_m", [(0.0, 100.0, 1.0), (0.0, 400.0, 1.0),
                                            (50.0, 180.0, 0.5), (0.0, 35.0, 0.4)])
def test_tables_5_2_to_5_5_final_values(v_prev, v_c, t_m):
    times = time_parameters(dv_max(np.array([v_c]), np.array([v_prev])), t_m, J, A)
    t_s, t_l, t_c = times.t_s, times.t_l, times.t_c
    jk = (v_c - v_prev) * times.jerk_scale                                     # eq 5.10
    prof, _ = _phase_states(v_prev, v_c, times)
    p1, p2 = prof.p0[1:3, 0] if t_l > 0 else (prof.p0[1, 0], prof.p0[1, 0])
    # Table 5.2 (phase 1)
    assert prof.a0[1, 0] == pytest.approx(jk * t_s)
    assert prof.v0[1, 0] == pytest.approx(v_prev + 0.5 * jk * t_s**2)
    assert p1 == pytest.approx(v_prev * t_s + jk * t_s**3 / 6)
    # Table 5.3 (phase 2) — its final value holds measured from p(t0), not from p(t1)
    assert p2 == pytest.approx(v_prev * (t_s + t_l) + jk * t_s**3 / 6 + 0.5 * jk * t_s**2 * t_l
                               + 0.5 * jk * t_s * t_l**2)
    # Table 5.4 (phase 3): v(t3) = v_prev + J t_s (t_s + t_l) = v_c and p(t3) − p(t2)
    i3 = 3 if t_l > 0 else 2
    assert prof.v0[i3, 0] == pytest.approx(v_c)
    assert prof.a0[i3, 0] == pytest.approx(0.0, abs=1e-9)
    assert prof.p0[i3, 0] - p2 == pytest.approx(v_prev * t_s + 5 / 6 * jk * t_s**3
                                                 + jk * t_s**2 * t_l)
    # eq 5.12: p_acc = ½ (v_prev + v_c) t_a; eq 5.11: a = Δv / (t_s + t_l)
    assert prof.p0[i3, 0] == pytest.approx(0.5 * (v_prev + v_c) * times.t_a)
    assert np.max(np.abs(prof.a0[:i3 + 1, 0])) == pytest.approx(abs(v_c - v_prev) / (t_s + t_l))
    # Table 5.5 (phase 4) and eq 5.13
    assert prof.p0[i3 + 1, 0] == pytest.approx(0.5 * (v_prev + v_c) * times.t_a + v_c * t_c)


@given(st.floats(1.0, 500.0), st.floats(0.05, 3.0))
@settings(max_examples=60, deadline=None)
def test_eq_5_16_single_move_distance_and_duration(v_c, t_m):
    times = time_parameters(v_c, t_m, J, A)
    _, (t_end, p_end, v_end, a_end) = _phase_states(0.0, v_c, times)
    assert t_end == pytest.approx(t_m + times.t_a, rel=1e-12)                  # eq 5.16
    assert p_end[0] == pytest.approx(v_c * t_m, rel=1e-9)                      # eq 5.16
    assert abs(v_end[0]) < 1e-9 * v_c and abs(a_end[0]) < 1e-6


@given(st.floats(1e-3, 2000.0))
@settings(max_examples=80, deadline=None)
def test_min_move_time_is_the_smallest_time_without_short_move_rules(d):
    t = min_move_time(d, J, A, V)
    t_s, t_l = acceleration_times(d / t, J, A)
    assert 2 * t_s + t_l <= t * (1 + 1e-9)                                     # t_a ≤ t_m
    assert d / t <= V * (1 + 1e-12)
    t_s, t_l = acceleration_times(d / (t * 0.999), J, A)
    assert 2 * t_s + t_l > t * 0.999 or d / (t * 0.999) > V                    # and it is tight


def test_blend_loop_meets_eq_5_26_below_one_blu():
    rng = np.random.default_rng(3)
    for _ in range(50):
        v_prev = rng.uniform(-150, 150, 6)
        p_move = rng.uniform(-40, 40, 6)
        t_a_prev = rng.uniform(0.01, 0.05)
        p_rem = p_move + 0.5 * v_prev * t_a_prev                # block end − lagging position
        t_m = rng.uniform(0.2, 1.0)
        v, times, iters, err = blend_target_velocity(p_rem, v_prev, p_move, t_m, J, A, BLU)
        assert err < BLU and 1 <= iters < 50
        # eq 5.26 with the returned (consistent) time parameters
        lhs = 0.5 * (v_prev + v) * times.t_a + v * times.t_c + 0.5 * v * times.t_a
        assert np.max(np.abs(lhs - p_rem)) < BLU
        # and the time parameters are eqs 5.17–5.21 of that very v
        assert times == time_parameters(dv_max(v, v_prev), t_m, J, A)


def test_single_move_is_the_blend_loop_with_zero_start_velocity():
    p = np.array([10.0, -5, 3, 0, 1, 2])
    v, times, iters, err = blend_target_velocity(p, np.zeros(6), p, 0.5, J, A, BLU)
    assert iters == 1 and err < 1e-12
    np.testing.assert_allclose(v, p / 0.5)                                     # eq 5.9


def test_piecewise_jerk_is_continuous_and_matches_quadrature():
    durs = np.array([0.01, 0.02, 0.01, 0.3, 0.01, 0.02, 0.01])
    jerk = np.array([[1e5], [0], [-1e5], [0], [-1e5], [0], [1e5]])
    prof, end = PiecewiseJerk.integrate(1.0, durs, jerk, np.array([2.0]), np.zeros(1),
                                        np.zeros(1))
    t = np.linspace(1.0, end[0], 20001)
    p, v, a, j = prof.evaluate(t)
    dt = t[1] - t[0]
    # trapezoidal quadrature of a → v and v → p
    v_num = np.concatenate([[0.0], np.cumsum((a[1:, 0] + a[:-1, 0]) / 2 * dt)])
    p_num = 2.0 + np.concatenate([[0.0], np.cumsum((v[1:, 0] + v[:-1, 0]) / 2 * dt)])
    np.testing.assert_allclose(v[:, 0], v_num, atol=1e-4)
    np.testing.assert_allclose(p[:, 0], p_num, atol=1e-6)
    # continuity at every phase boundary
    for tb in prof.t0[1:]:
        lo = prof.evaluate(np.array([tb - 1e-12]))
        hi = prof.evaluate(np.array([tb]))
        for x, y in zip(lo[:3], hi[:3]):
            assert abs(x[0, 0] - y[0, 0]) < 1e-6


def _direct(starts, rows, coeffs, tau0, period, n, width, col0=0):
    """``[1, τ, τ², τ³] @ C`` per phase, added up where phases overlap."""
    expect = np.zeros((n, width))
    for k in range(len(rows)):
        tau = tau0[k] + np.arange(rows[k]) * period
        expect[starts[k]:starts[k] + rows[k], col0:col0 + coeffs.shape[2]] += \
            np.vander(tau, 4, increasing=True) @ coeffs[k]
    return expect


def test_cubics_kernel_matches_direct_powers():
    """The C kernel ``_ceval.cubics`` (Horner in each row's own ``τ = origin + i T``) equals
    ``[1, τ, τ², τ³] @ C`` evaluated directly: written, and accumulated into a column range where
    phases overlap (the pose tails); rows outside every phase are left alone."""
    from tiarapost.interp._ceval import cubics

    rng = np.random.default_rng(3)
    period = 3e-4
    rows = np.array([3, 0, 8, 2 * 4096 + 17, 1, 500])
    starts = np.cumsum(rows) - rows
    n = int(rows.sum()) + 5
    coeffs = rng.normal(size=(len(rows), 4, 5)) * np.array([1.0, 1e2, 1e4, 1e6])[None, :, None]
    tau0 = rng.uniform(0.0, 2.0, len(rows))
    expect = _direct(starts, rows, coeffs, tau0, period, n, 5)
    scale = np.abs(expect).max()
    out = np.full((n, 5), np.nan)
    cubics(starts, rows, tau0, coeffs, period, out, 0, False)
    assert np.allclose(out[:-5], expect[:-5], rtol=0, atol=1e-12 * scale)
    assert np.isnan(out[-5:]).all()
    # overlapping ranges, one empty, accumulated into columns 3..9 of a 10-wide buffer
    starts = np.array([0, 5, 5, 20, 21, 40])
    rows = np.array([30, 0, 7, 40, 4, 1])
    coeffs = rng.normal(size=(len(starts), 4, 6)) * np.array([1.0, 1e2, 1e4, 1e6])[None, :, None]
    tau0 = rng.uniform(0.0, 2.0, len(starts))
    out = np.ones((64, 10))
    cubics(starts, rows, tau0, coeffs, period, out, 3, True)
    expect = 1.0 + _direct(starts, rows, coeffs, tau0, period, 64, 10, col0=3)
    assert np.allclose(out, expect, rtol=0, atol=1e-12 * np.abs(expect).max())


@pytest.mark.parametrize("change, message", [
    (lambda a: {**a, "starts": a["starts"].astype(np.int32)}, "int64"),
    (lambda a: {**a, "origin": a["origin"].astype(np.float32)}, "float64"),
    (lambda a: {**a, "coeffs": np.ones((2, 3, 4))}, "disagree"),
    (lambda a: {**a, "rows": a["rows"][:1]}, "disagree"),
    (lambda a: {**a, "starts": a["starts"] + 1}, "outside out"),
    (lambda a: {**a, "rows": -a["rows"]}, "outside out"),
    (lambda a: {**a, "col0": 5}, "outside out"),
    (lambda a: {**a, "col0": -1}, "outside out"),
    (lambda a: {**a, "out": a["out"][:, ::2]}, "contiguous"),
    (lambda a: {**a, "out": np.zeros((4, 4), np.float32)}, "float64"),
])
def test_cubics_kernel_refuses_bad_arguments(change, message):
    """Wrong dtypes, shapes and ranges are errors, checked before anything is written."""
    from tiarapost.interp._ceval import cubics

    args = dict(starts=np.array([0, 2]), rows=np.array([2, 2]), origin=np.zeros(2),
                coeffs=np.ones((2, 4, 4)), period=1e-3, out=np.zeros((4, 8)), col0=4,
                accumulate=False)
    bad = change(args)
    out = bad["out"]
    before = np.array(out, copy=True)
    with pytest.raises((TypeError, ValueError, BufferError), match=message):
        cubics(*bad.values())
    assert np.array_equal(out, before)
