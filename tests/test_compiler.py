"""Golden program → stream cases through the whole pipeline (parse → check → interpolate → MCAP)."""
import numpy as np
import pytest

from tiarapost import kinematics as kin
from tiarapost.compiler import CompileOptions, compile_program
from tiarapost.errors import InfeasibleError, UsageError
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.machine import load_machine
from tiarapost.stream import open_stream, verify_stream

M = load_machine()
SETTINGS = GcodeSettings.from_machine(M.config)
SINGLE = "G90 G21 G61\nG0 X0 Y0 Z2064\nG4 P0.5\nG1 X-100 Y50 F6000\nG4 P0.25\nM2\n"


@pytest.fixture
def in_process(monkeypatch):
    """The check and the meters in this process (a test that patches them: the worker process
    would not see the patch)."""
    import tiarapost.compiler as compiler

    monkeypatch.setattr(compiler, "WORKER_MAX_BLOCKS", -1)


def _compile(tmp_path, text, mode, **opts):
    prog = parse_program(text, SETTINGS, name="t.ngc")
    out = tmp_path / f"{mode}.mcap"
    res = compile_program(M, prog.blocks, str(out), program_name="t.ngc",
                          program_text=text.encode(),
                          options=CompileOptions(interpolation=mode, **opts))
    return prog, out, res


@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_stream_is_whole_and_ends_at_ik_of_final_pose(tmp_path, mode):
    prog, out, res = _compile(tmp_path, SINGLE, mode)
    v = verify_stream(str(out))
    assert v.ok, v.problem
    assert v.samples == res.samples
    with open_stream(str(out)) as s:
        assert s.meta.interpolation == mode and s.meta.machine_hash == M.hash
        assert s.meta.extra["deviation"]["max_mm"] == res.deviation["max_mm"]
        last = None
        for c in s.chunks():
            last = c
        assert s.program_text() == SINGLE.encode()
    end = prog.blocks[-1].end
    want = kin.inverse(M, end.G, end.n).slides[0]
    assert np.max(np.abs(last.position[-1] - want)) <= M.servo.blu_mm
    lim = M.dynamics
    assert np.all(res.peak_jerk_mm_s3 <= lim.jerk_mm_s3 * (1 + 1e-9))
    assert np.all(res.peak_accel_mm_s2 <= lim.accel_mm_s2 * (1 + 1e-9))
    assert np.all(res.peak_vel_mm_s <= lim.vel_mm_s * (1 + 1e-9))


def test_cartesian_follows_the_line_joint_mode_bows(tmp_path):
    text = "G90 G21 G61\nG0 X0 Y-100 Z2064\nG1 X-200 Y100 F6000\nM2\n"  # the 282.8 mm block
    _, _, joint = _compile(tmp_path, text, "joint")
    _, _, cart = _compile(tmp_path, text, "cartesian")
    assert 7.0 < joint.deviation["max_mm"] < 7.8                      # BRIEF §4: 7.4 mm
    assert cart.deviation["max_mm"] <= M.program.path_tolerance_mm
    assert [w for w in joint.warnings if "joint mode moves the slides" in w]
    assert not [w for w in cart.warnings if "path deviation" in w]


def test_infeasible_program_writes_nothing(tmp_path):
    text = "G90 G21 G61\nG1 X0 Y0 Z2800 F3000\nM2\n"                   # beyond the strokes
    prog = parse_program(text, SETTINGS, name="bad.ngc")
    out = tmp_path / "bad.mcap"
    with pytest.raises(InfeasibleError) as e:
        compile_program(M, prog.blocks, str(out), program_name="bad.ngc",
                        program_text=text.encode())
    assert not e.value.report.feasible
    assert not out.exists() and not list(tmp_path.iterdir())


def test_bad_options():
    with pytest.raises(UsageError):
        CompileOptions(interpolation="spline")


# -- issue 12: deviation of every sample, slow-program warning, duration law --------------------
BLENDED = ("G90 G21 G64 P0.05\nG0 X0 Y0 Z2064\nG1 X60 F9000\nY40\nX0 Y45\nG3 X-20 Y25 R20\n"
           "G1 Y0\nM2\n")


def _brute_deviation(out, blocks):
    """FK (damped Newton) of every sample of the stream, distance to the whole polyline."""
    with open_stream(str(out)) as s:
        ch = list(s.chunks())
    P, G, n = (np.concatenate([getattr(c, f) for c in ch]) for f in ("position", "G", "n"))
    tip = kin.forward(M, P, G, n).G
    moves = [b for b in blocks if b.kind != "dwell"]
    A = np.array([b.start.G for b in moves])
    AB = np.array([b.end.G for b in moves]) - A
    L2 = np.einsum("bi,bi->b", AB, AB)
    t = np.clip(np.einsum("nbi,bi->nb", tip[:, None] - A, AB) / np.where(L2 > 0, L2, 1), 0, 1)
    return np.linalg.norm(tip[:, None] - (A + t[..., None] * AB), axis=2).min(axis=1)


@pytest.mark.parametrize("mode", ["cartesian", "joint"])
def test_reported_deviation_is_the_maximum_over_every_sample(tmp_path, mode):
    prog, out, res = _compile(tmp_path, BLENDED, mode)
    ref = _brute_deviation(out, prog.blocks)
    dev = res.deviation
    assert dev["samples_measured"] == res.samples
    # ≥ the true maximum (the nearest of the block's and its neighbours' segments), and equal
    # to it up to the reference's own FK tolerance
    assert dev["max_mm"] >= ref.max() - 1e-9 and dev["max_mm"] == pytest.approx(ref.max(),
                                                                                  abs=1e-6)
    assert ref[dev["sample"]] == pytest.approx(dev["max_mm"], abs=1e-6)
    assert dev["fk_unconverged"] == 0
    if mode == "joint":
        assert dev["fk_newton_samples"] > 0.5 * res.samples


def test_duration_is_samples_minus_one_periods(tmp_path):
    _, out, res = _compile(tmp_path, SINGLE, "cartesian")
    T = M.servo.sample_period_s
    assert res.duration_s == pytest.approx((res.samples - 1) * T, rel=1e-12)
    with open_stream(str(out)) as s:
        assert s.duration_s == pytest.approx(res.duration_s, rel=1e-12)
    assert verify_stream(str(out)).duration_s == pytest.approx(res.duration_s, rel=1e-12)


def test_slow_program_warns_and_reports_block_feeds(tmp_path):
    text = "G90 G21 G61\nG0 X0 Y0 Z2064\n" + "".join(
        f"G1 X{0.5 * (i + 1):g} F9000\n" for i in range(40)) + "M2\n"
    _, _, res = _compile(tmp_path, text, "cartesian")
    assert len(res.warnings) == 1 and "program runs slow" in res.warnings[0]
    assert res.feed["slow_fraction"] > 0.5 and res.feed["feed_move_time_s"] > 0
    d = res.to_dict()
    assert d["warnings"] == list(res.warnings) and d["feed"] == res.feed
    moves = [b for b in d["blocks"] if b["feed_ratio"] is not None]
    assert len(moves) == 40 and all(b["feed_ratio"] < 0.8 for b in moves)
    assert all(b["feed_ratio"] == pytest.approx(b["feed_achieved_mm_s"] / b["feed_mm_s"])
               for b in moves)
    with open_stream(str(tmp_path / "cartesian.mcap")) as s:
        assert s.meta.extra["warnings"] == list(res.warnings)


def test_program_at_full_feed_does_not_warn(tmp_path):
    text = "G90 G21 G61\nG0 X-150 Y0 Z2064\nG1 X150 F3000\nM2\n"
    _, _, res = _compile(tmp_path, text, "cartesian")
    assert res.warnings == () and res.to_dict()["warnings"] == []
    assert res.feed["full_feed_fraction"] > 0.9 and res.feed["slow_fraction"] < 0.1


def test_a_failing_measurement_fails_the_compile_and_leaves_nothing(tmp_path, monkeypatch,
                                                                    in_process):
    from tiarapost.interp import deviation

    def boom(self, chunk, stride=1):
        raise RuntimeError("meter failed")

    monkeypatch.setattr(deviation.DeviationMeter, "add_chunk", boom)
    with pytest.raises(RuntimeError, match="meter failed"):
        _compile(tmp_path, SINGLE, "cartesian")
    assert not list(tmp_path.iterdir())


# -- issue 14: what a compile holds while it interpolates and when it writes the record -----

@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_compile_frees_the_report_before_interpolating_and_the_meters_before_the_record(
        tmp_path, monkeypatch, mode, in_process):
    """The feasibility report (per-block columns, trace) is gone once the interpolation
    starts, the meters and the interpolator once the per-block record is written, and the
    per-block deviation is an array (PerBlockMax) whose JSON list has None for no sample."""
    import gc
    import weakref

    from tiarapost.check import check_program
    from tiarapost.compiler import CheckSummary
    from tiarapost.interp.deviation_report import PerBlockMax
    from tiarapost.interp import deviation, feedrate
    from tiarapost.stream import schema

    prog = parse_program(SINGLE, SETTINGS, name="t.ngc")
    held = [check_program(M, prog.blocks)]
    report = weakref.ref(held[0])
    meters, during, at_record = [], [], []
    for cls in (deviation.DeviationMeter, feedrate.FeedMeter):
        def spy(self, chunk, *a, _orig=cls.add_chunk, **k):
            if not any(m() is self for m in meters):
                meters.append(weakref.ref(self))
            during.append(report() is None)
            return _orig(self, chunk, *a, **k)
        monkeypatch.setattr(cls, "add_chunk", spy)
    split = schema.split_per_block

    def record(extra):
        gc.collect()
        at_record.append([m() is None for m in meters])
        return split(extra)

    monkeypatch.setattr(schema, "split_per_block", record)
    res = compile_program(M, prog.blocks, str(tmp_path / "o.mcap"), program_name="t.ngc",
                          program_text=SINGLE.encode(), report=held.pop(),
                          options=CompileOptions(interpolation=mode))
    assert during and all(during)
    assert len(meters) == 2 and at_record and all(at_record[-1])
    assert isinstance(res.check, CheckSummary) and res.check.feasible
    assert res.check.blocks_total == len(prog.blocks)
    per = res.deviation["per_block_max_mm"]
    assert isinstance(per, PerBlockMax) and len(per) == len(prog.blocks)
    assert per.tolist() == list(per)
    assert PerBlockMax([0.5, np.nan]).tolist() == [0.5, None] == list(PerBlockMax([0.5, np.nan]))
    assert all(x is None or x == float(y) for x, y in zip(per, per.array))
    with open_stream(str(tmp_path / "o.mcap")) as s:
        assert s.block_summary()["deviation.per_block_max_mm"] == list(per)


@pytest.mark.parametrize("mode", ["cartesian", "joint"])
def test_deviation_of_packed_blocks_is_that_of_the_tuple_and_reads_the_table(tmp_path, mode,
                                                                             monkeypatch,
                                                                             in_process):
    """Issue 14: the meter reads a BlockTable's end points in place (no per-block copy of the
    segments) and reports the same deviation, per-block maxima too, as from the tuple."""
    from tiarapost.blocktable import BlockTable
    from tiarapost.interp import deviation

    text = SINGLE.replace("G4 P0.25\n", "G64\nG1 X50 Y-20\nG1 X60 Y30 Z2070\nG4 P0.25\n")
    prog = parse_program(text, SETTINGS, name="t.ngc")
    table = BlockTable.from_blocks(prog.blocks)
    meters = []
    init = deviation.DeviationMeter.__init__

    def spy(self, *a, **k):
        init(self, *a, **k)
        meters.append(self)
    monkeypatch.setattr(deviation.DeviationMeter, "__init__", spy)
    devs = [compile_program(M, b, str(tmp_path / f"{i}.mcap"), program_name="t.ngc",
                            program_text=text.encode(),
                            options=CompileOptions(interpolation=mode)).deviation
            for i, b in enumerate((prog.blocks, table))]
    a, b = ({k: (list(v) if k == "per_block_max_mm" else v) for k, v in d.items()}
            for d in devs)
    assert a == b and a["samples_measured"] > 0
    assert np.shares_memory(meters[1]._end, table.column("end.G"))


def test_a_cartesian_deviation_over_its_bound_is_said():
    """The bound: the program's largest G64 P (or the path tolerance) plus what the position
    grid adds; over it a warning names the block and line — in joint mode (no bound: the
    thesis' bow) it says so and names cartesian mode."""
    from tiarapost.compiler import _deviation_warnings

    blocks = parse_program("G90 G21 G64 P0.01\nG0 X0 Y0 Z2064\nG1 X10 F600\nG1 Y10\nM2\n",
                           SETTINGS).blocks
    dev = {"max_mm": 0.0104, "block": 2, "line": 4, "grid_tip_mm": 4.5e-4}
    assert _deviation_warnings(dev, blocks, 0.001) == []            # 0.01 + 0.00045
    dev["max_mm"] = 0.0106
    (w,) = _deviation_warnings(dev, blocks, 0.001)
    assert "block 2 (line 4)" in w and "0.01 mm" in w
    assert _deviation_warnings(dev, blocks, 0.02) == []             # the path tolerance larger
    (w,) = _deviation_warnings(dev, blocks, 0.001, "joint")
    assert "joint mode moves the slides in straight lines" in w and "cartesian" in w


def test_compile_reports_the_position_grid_within_its_deviation(tmp_path):
    _, _, res = _compile(tmp_path, BLENDED, "cartesian")
    dev = res.deviation
    assert 0 < dev["grid_tip_mm"] < 1e-3
    assert not any("path deviation" in w for w in res.warnings)
