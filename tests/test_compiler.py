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
