"""benchmarks/cam (issue 12 acceptance): the committed CAM programs are what the generator
writes, and each compiles in the default mode with the deviation of every sample within its P,
the stream within the machine's peaks, and program time within 1.10 x joint mode; the wavy row
runs at >= 95 % of F over >= 80 % of its feed-move time."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from tiarapost.compiler import CompileOptions, compile_program
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.interp import InterpLimits, JointInterpolator
from tiarapost.kinematics import inverse
from tiarapost.machine import load_machine

CAM = Path(__file__).resolve().parent.parent / "benchmarks" / "cam"
M = load_machine()
SETTINGS = GcodeSettings.from_machine(M.config)
REL = 1e-9


def _generator():
    spec = importlib.util.spec_from_file_location("cam_generate", CAM / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


GEN = _generator()


@pytest.mark.parametrize("name", sorted(GEN.PROGRAMS))
def test_committed_program_is_the_generators(name):
    assert (CAM / name).read_text() == GEN.PROGRAMS[name]()


@pytest.mark.parametrize("name", sorted(GEN.PROGRAMS))
def test_cam_program_acceptance(tmp_path, name):
    text = (CAM / name).read_text()
    prog = parse_program(text, SETTINGS, name=name)
    res = compile_program(M, prog.blocks, str(tmp_path / "c.mcap"), program_name=name,
                          program_text=text.encode(), options=CompileOptions())
    P = max(b.tolerance_mm for b in prog.blocks if b.blend == "blended")
    assert res.deviation["samples_measured"] == res.samples
    assert res.deviation["max_mm"] <= P + 1e-9
    dyn = M.dynamics
    assert np.max(res.peak_jerk_mm_s3) <= dyn.jerk_mm_s3 * (1 + REL)
    assert np.max(res.peak_accel_mm_s2) <= dyn.accel_mm_s2 * (1 + REL)
    assert np.max(res.peak_vel_mm_s) <= dyn.vel_mm_s * (1 + REL)
    ji = JointInterpolator(lambda G, n: inverse(M, G, n).slides,
                           InterpLimits.from_machine(M.config))
    for _ in ji.generate(prog.blocks):
        pass
    assert res.duration_s <= 1.10 * ji.summary.duration_s
    if name == "wavy_row.ngc":
        assert res.feed["full_feed_fraction"] >= 0.80 and res.warnings == ()


def test_linuxcnc_translation(tmp_path):
    src = tmp_path / "chips.ngc"
    src.write_text("( GPL )\n#<xscale> = 1.0\n#<zscale> = 1.0\n#<fscale> = 10000.0\n"
                   "N30 G21\nG64P.1\nN50T#<toolno>M6\nN70S#<rpm>M3\n"
                   "N100G1X[#<xscale>*53.]Z[#<zscale>*-25.372]F[#<fscale>*100]\nN6941M2\n")
    out = GEN.linuxcnc_3d_chips(str(tmp_path / "out.ngc"), str(src))
    lines = Path(out).read_text().splitlines()
    assert "N100G1X53.0000Z2074.6280F1000" in lines and "N50T1M6" in lines
    assert not any(x.startswith("#<") for x in lines)
    assert GEN.linuxcnc_3d_chips(str(tmp_path / "x.ngc"), str(tmp_path / "missing.ngc")) is None


@pytest.mark.slow
def test_linuxcnc_3d_chips_against_bound(tmp_path):
    """LinuxCNC's 3D_Chips.ngc (when installed): within P everywhere, the stream within the
    peaks, program time <= 1.30 x the toppra lower bound (103.6 s against 82.6 s at issue 12's
    close; 128.2 s before the vertex relocation and the speed-aware path acceleration)."""
    from tiarapost.gcode import load_program
    from tiarapost.interp.bound import lower_bound_s

    path = GEN.linuxcnc_3d_chips(str(tmp_path / "chips.ngc"))
    if path is None:
        pytest.skip("LinuxCNC's 3D_Chips.ngc is not installed")
    blocks = tuple(load_program(path, SETTINGS).blocks)
    res = compile_program(M, blocks, str(tmp_path / "c.mcap"), program_name="chips",
                          program_text=None, options=CompileOptions())
    assert res.deviation["max_mm"] <= 0.1 + 1e-9
    assert np.max(res.peak_jerk_mm_s3) <= M.dynamics.jerk_mm_s3 * (1 + REL)
    assert np.max(res.peak_accel_mm_s2) <= M.dynamics.accel_mm_s2 * (1 + REL)
    lim = InterpLimits.from_machine(M.config)
    bound = lower_bound_s(M, list(blocks), lim, M.program.path_tolerance_mm)
    assert res.duration_s <= 1.30 * bound, (res.duration_s, bound)
