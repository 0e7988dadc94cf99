"""Compensation end to end: compile with the calibrated machine file; the true machine's forward
kinematics of the streamed slide setpoints puts the tool where the program says."""
import numpy as np

from tiarapost import compiler
from tiarapost.calibration import io, measure, plan
from tiarapost.calibration import params as P
from tiarapost.calibration.identify import identify
from tiarapost.interp.deviation import path_deviation
from tiarapost.machine import bundled_machine_path, load_machine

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
    compiler.compile_program(m, prog.blocks, out, program_name=name,
                             program_text=PROGRAM.encode())
    with open_stream(out) as s:
        chunks = list(s.chunks())
    # FK of the streamed setpoints on the *true* machine against the programmed path (the
    # stream's per-sample G is the decimated /tool_pose, so compare with the blocks instead)
    dev = path_deviation(truth, chunks, prog.blocks, stride=25)
    assert dev.fk_unconverged == 0
    return float(dev.max_mm)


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
