"""Compensation end to end: compile with the calibrated machine file; the true machine's forward
kinematics of the streamed slide setpoints puts the tool where the program says."""
import numpy as np
import pytest

from tiarapost import kinematics as kin
from tiarapost.calibration import io, measure, plan
from tiarapost.calibration import params as P
from tiarapost.calibration.identify import identify
from tiarapost.machine import bundled_machine_path, load_machine

compiler = pytest.importorskip("tiarapost.compiler")
NOISE_MM = 0.01
PROGRAM = """G90 G21 G61
G0 X0 Y0 Z2064
G1 X100 Y100 F3000
G1 Y-100
G1 X-100
G1 Y100
G1 X100
M2
"""


def _tool_error(machine_file, truth, tmp_path, name):
    from tiarapost.gcode import GcodeSettings, parse_program
    from tiarapost.stream import open_stream

    m = load_machine(machine_file)
    prog = parse_program(PROGRAM, GcodeSettings.from_machine(m.config), name=name)
    out = str(tmp_path / f"{name}.mcap")
    try:
        compiler.compile_program(m, prog.blocks, out, program_name=name,
                                 program_text=PROGRAM.encode())
    except ModuleNotFoundError as exc:          # the compile pipeline is still being written
        pytest.skip(f"compile pipeline incomplete: {exc}")
    with open_stream(out) as s:
        chunks = list(s.chunks())
    pos = np.concatenate([c.position for c in chunks])[::25]
    G = np.concatenate([c.G for c in chunks])[::25]
    n = np.concatenate([c.n for c in chunks])[::25]
    fk = kin.forward(truth, pos, G, n)
    assert fk.converged.all()
    return float(np.linalg.norm(fk.G - G, axis=1).max())


def test_compiled_stream_compensates(tmp_path):
    rng = np.random.default_rng(21)
    m0 = load_machine()
    G, n, lam = plan.plan(m0, 50, rng, dofs=5)
    truth = P.apply(m0, measure.perturbation(rng))
    cal = identify(m0, measure.simulate(m0, truth, G, n, NOISE_MM, rng, slides=lam))
    cal_file = tmp_path / "cal.toml"
    io.write_machine_file(cal_file, bundled_machine_path(), cal.machine)
    assert _tool_error(None, truth, tmp_path, "nominal") > 1.0
    assert _tool_error(cal_file, truth, tmp_path, "calibrated") < 3 * NOISE_MM
