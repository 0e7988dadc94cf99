"""verify proves the physics of the whole stream (issue 13, items 4 and 5): at rest at both
ends, metadata finite and consistent, velocity consistent with acceleration, acceleration
steps within the jerk limit, and (optionally) agreement with a machine file."""
from __future__ import annotations

import math

import numpy as np
import pytest
from _streamgen import T_S, cut, make_meta, sample_chunks, stored
from _streamgen import run_command as main

from tiarapost.machine import bundled_machine_path, load_machine
from tiarapost.samples import SampleChunk
from tiarapost.stream import verify_stream, write_stream
from tiarapost.stream import verify as V
from tiarapost.stream.schema import QUANTUM


def _write(tmp_path, chunks, **meta):
    path = tmp_path / "s.mcap"
    write_stream(path, chunks, make_meta(**meta))
    return path


def test_a_stream_cut_mid_motion_is_refused(tmp_path):
    """CRCs all valid, every sample within limits, but it ends at full speed."""
    c = cut(sample_chunks(6000), 0, 4500)          # 7.5 jerk cycles: peak velocity
    v_end = stored({"velocity": c.velocity})["velocity"][-1]   # as stored
    ax = int(np.flatnonzero(np.abs(v_end) > 1)[0])
    res = verify_stream(_write(tmp_path, [c]))
    assert not res.ok
    assert f"sample 4499 axis {ax}" in res.problem and "ends in motion" in res.problem
    assert f"velocity {v_end[ax]:.6g} mm/s" in res.problem


def test_a_stream_starting_in_motion_is_refused(tmp_path):
    c = cut(sample_chunks(6000), 300, 6000)        # starts half-way through a jerk cycle
    res = verify_stream(_write(tmp_path, [c]))
    assert not res.ok and "sample 0 axis 0" in res.problem and "starts in motion" in res.problem
    c = cut(sample_chunks(6000), 150, 6000)        # at peak acceleration
    res = verify_stream(_write(tmp_path, [c]))
    assert not res.ok and "starts in motion" in res.problem


def test_rest_tolerance_is_one_period_from_standstill(tmp_path):
    """At rest = reachable from / back to standstill within REST_PERIODS periods at |jerk| ≤
    J (a cartesian stream's first sample lies one period into the motion). The generator's
    jerk is 2e5 mm/s³, half the metadata J: one period off standstill passes (|v| = 0.009,
    |a| = 60), two periods (|v| = 0.036 mm/s) fail."""
    assert 4e5 * (V.REST_PERIODS * T_S) ** 2 / 2 == pytest.approx(0.018)
    assert 4e5 * V.REST_PERIODS * T_S == pytest.approx(120.0)
    for start, stop, ok in ((0, 3000, True), (0, 2999, False), (1, 6000, True),
                            (2, 6000, False)):
        res = verify_stream(_write(tmp_path, [cut(sample_chunks(6000), start, stop)]))
        assert res.ok is ok, (start, stop, res.problem)
        if not ok:
            assert "in motion (velocity" in res.problem


@pytest.mark.parametrize("rng, words", [
    (((0.0, math.nan),) + ((-1e3, 1e3),) * 5, "axis 0 is not finite"),
    (((-1e3, 1e3),) * 3 + ((-math.inf, 1e3),) + ((-1e3, 1e3),) * 2, "axis 3 is not finite"),
    (((-1e3, 1e3),) * 5 + ((10.0, -10.0),), "axis 5 has min > max"),
    (None, "position_range_mm missing"),
    (((-1e3, 1e3),) * 5, "not 6 (min, max) pairs"),
])
def test_travel_range_must_be_finite_and_ordered(tmp_path, rng, words):
    """A NaN range used to turn the position check off (positions 2000 mm out passed)."""
    c = cut(sample_chunks(6000), 0, 6000)
    far = SampleChunk(0, c.position + 2000.0, c.velocity, c.acceleration, c.jerk, c.block,
                      c.line, c.G, c.n)
    res = verify_stream(_write(tmp_path, [far], position_range_mm=rng))
    assert not res.ok and words in res.problem


@pytest.mark.parametrize("field", ["jerk_mm_s3", "accel_mm_s2", "vel_mm_s"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0, 0.0])
def test_limits_must_be_positive_and_finite(tmp_path, field, value):
    res = verify_stream(_write(tmp_path, sample_chunks(3000), **{field: value}))
    assert not res.ok and "metadata limits are not positive numbers" in res.problem


def test_acceleration_inconsistent_with_velocity_is_refused(tmp_path):
    c = cut(sample_chunks(6000), 0, 6000)
    acc = c.acceleration.copy()
    acc[3000, 2] += 200.0     # within every limit, but the velocities do not follow
    s = SampleChunk(0, c.position, c.velocity, acc, c.jerk, c.block, c.line, c.G, c.n)
    res = verify_stream(_write(tmp_path, [s]))
    assert not res.ok
    assert "samples 2999–3000 axis 2: velocity step disagrees with the accelerations" \
        in res.problem


def test_acceleration_step_beyond_the_jerk_limit_is_refused(tmp_path):
    """Positions, velocities and accelerations mutually consistent by the trapezoidal rule,
    within every limit, at rest at both ends; but the acceleration jumps by 500 mm/s² in one
    period, which |jerk| ≤ 4e5 mm/s³ cannot do (120 mm/s² per period)."""
    n, m, L = 3000, 1000, 400
    a = np.zeros(n)
    a[m:m + L], a[m + L:m + 2 * L] = 500.0, -500.0
    v = np.concatenate([[0.0], np.cumsum(T_S * (a[1:] + a[:-1]) / 2)])
    p = 100.0 + np.concatenate([[0.0], np.cumsum(T_S * (v[1:] + v[:-1]) / 2)])
    assert abs(v[-1]) < 1e-9
    six = np.ones((1, 6))
    z = np.zeros(n, np.int32)
    s = SampleChunk(0, p[:, None] * six, v[:, None] * six, a[:, None] * six, np.zeros((n, 6)),
                    z, z + 1, np.zeros((n, 3)), np.tile([0.0, 0.0, 1.0], (n, 1)))
    res = verify_stream(_write(tmp_path, [s]))
    assert not res.ok and f"samples {m - 1}–{m} axis 0: acceleration changes by 500" \
        in res.problem


def test_good_streams_report_their_consistency_errors(good_file):
    res = verify_stream(good_file)
    assert res.ok and res.chunks == 6 and len(res.chunk_digests) == 6  # 3 + 3 side
    # exact integration, plus the rounding of the stored values to their grid
    assert 0 < res.max_continuity_error_mm < 1e-6 + QUANTUM["position"] + T_S * QUANTUM["velocity"]
    assert res.max_velocity_error_mm_s <= QUANTUM["velocity"] + T_S * QUANTUM["acceleration"]
    assert res.max_accel_step_mm_s2 == pytest.approx(2e5 * T_S)   # the generator's jerk


# --- against a machine file -------------------------------------------------------------


@pytest.fixture(scope="module")
def machine():
    return load_machine()


def _for_machine(tmp_path, machine, **kw):
    c = cut(sample_chunks(6000), 0, 6000)
    inside = SampleChunk(0, c.position + 100.0, c.velocity, c.acceleration, c.jerk, c.block,
                         c.line, c.G, c.n)
    dyn = machine.dynamics
    meta = dict(machine_hash=machine.hash, jerk_mm_s3=dyn.jerk_mm_s3,
                accel_mm_s2=dyn.accel_mm_s2, vel_mm_s=dyn.vel_mm_s,
                position_range_mm=tuple((0.0, float(s)) for s in machine.stroke))
    meta.update(kw)
    return _write(tmp_path, [inside], **meta)


def test_machine_consistent_stream_passes(tmp_path, machine):
    res = verify_stream(_for_machine(tmp_path, machine), machine=machine)
    assert res.ok and res.machine_checked, res.problem


@pytest.mark.parametrize("change, words", [
    (dict(machine_hash="f" * 64), "compiled for machine ffffffffffff"),
    (dict(sample_period_s=2e-4), "differs from the servo period"),
    (dict(jerk_mm_s3=5e5), "jerk_mm_s3 = 500000 exceeds the machine's 400000"),
    (dict(vel_mm_s=601.0), "vel_mm_s = 601 exceeds"),
    (dict(position_range_mm=((-1.0, 700.0),) + ((0.0, 700.0),) * 5), "axis 0"),
    (dict(position_range_mm=((0.0, 700.0),) * 4 + ((0.0, 734.3), (0.0, 700.0))),
     "axis 4 [0, 734.3] leaves the slide's stroke [0, 734.2] mm"),
])
def test_machine_inconsistency_is_refused(tmp_path, machine, change, words):
    path = _for_machine(tmp_path, machine, **change)
    res = verify_stream(path, machine=machine)
    assert not res.ok and words in res.problem
    assert verify_stream(path).ok is ("sample_period_s" not in change)   # fine on its own


def test_cli_machine_option(tmp_path, machine, good_file, capsys):
    path = _for_machine(tmp_path, machine)
    mf = str(bundled_machine_path())
    assert main(["verify", str(path), "--machine", mf]) == 0
    assert "machine file agrees" in capsys.readouterr().out
    assert main(["verify", str(good_file)]) == 0           # another machine's stream: no check
    assert main(["verify", str(good_file), "--machine", mf]) == 1
    assert "compiled for machine" in capsys.readouterr().err


def test_a_forced_infeasible_stream_is_refused(tmp_path):
    """compile --force writes summary feasible=false: for inspection, never for the machine."""
    path = tmp_path / "f.mcap"
    write_stream(path, sample_chunks(3000), make_meta(extra={"feasible": False, "forced": True}))
    res = verify_stream(path)
    assert not res.ok and "--force" in res.problem and "not for the machine" in res.problem
    write_stream(path, sample_chunks(3000), make_meta(extra={"feasible": True, "forced": True}))
    assert verify_stream(path).ok
