"""Thesis numbers not checked elsewhere (audit of chapters 3–6 and Appendix A).

What other files already check, and so is not repeated here: every Appendix A table
(tests/machine/test_chain.py), the pre-home zone of §4.7.2 (test_chain.py), the workspace of
§3.8 (tests/test_workspace.py), the Table 4.1 step responses (tests/runtime/test_pid_plant.py),
the §5.2.4 limits, T_s and BLU (tests/interp/test_joint.py::test_protocol_and_limits_from_machine),
the §5.6.2 rectangle (tests/interp/test_joint.py), the example block lists of §5.6.1 and §6.5.1
(tests/gcode/test_examples.py). Numbers the code deliberately does not reproduce are recorded in
docs/ (x_slide 88.9 mm: D1; upper workspace Z 2590 mm: D8; §5.6.1's 514,721 samples:
docs/interpolation.md; Table 6.1: docs/calibration.md) and are not tested here.
"""
from pathlib import Path

import numpy as np
import pytest

import tiarapost

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: design inputs printed in the text are copied, not computed: they must be equal
EXACT = 1e-12
#: §4.3 prints the encoder resolution as "2.4 µm" (one decimal, in µm)
PRINTED_0_1_UM_MM = 0.05e-3
#: relative slack on the interpolator's limits (the timing law meets them to rounding)
LIMIT_REL = 1e-9
#: §5.6.1 "a long constant velocity period with very short period of pure S curves": the share
#: of each block's move time t_m spent at constant velocity, at least
CONSTANT_VELOCITY_SHARE_MIN = 0.99


@pytest.fixture(scope="module")
def machine():
    return tiarapost.load_machine()


def _design(machine, key):
    return np.asarray(machine.config.design[key], dtype=float)


@pytest.mark.parametrize("key, printed", [
    ("frame.R_low", 1930.0 / 2),        # §3.3: the plates lie on a 1930 mm diameter circle (§3.2)
    ("frame.actplth", 25.4),            # §3.3: plate thickness
    ("frame.acth", 48.0),               # §3.4.1, eq 3.6
    ("frame.L_3", 12.5),                # §3.4.2, eq 3.8
    ("frame.W_off", 40.0),              # §3.4.2, eq 3.8
    ("frame.H_frame", 1000.0),          # eq 3.18
    ("frame.T1", 160.0),                # eq 3.18
    ("frame.slide_axis", [[0.0, 0.0, 1.0]] * 6),        # §3.4.4: U_i = [0 0 1]^T
    ("slide_wedge.joint_base", [0.0, -56.55, 51.5]),    # §3.4.3: ^W J
    ("slide_wedge.vector1", [0.0, 49.05, 24.994]),      # eq 3.12
    ("slide_wedge.vector2", [-99.5, 0.0, -9.82]),       # eq 3.12
    ("slide_wedge.joint_center", [0.0, 0.0, 55.0]),     # §3.4.3
    ("platform.R_plat", 270.0),         # §3.5.1, eq 3.21 (and §3.2)
    # eq 3.21: thesis axes 1..6 are our 0..5
    ("platform.aplatv", [73.88, 166.12, -166.12, -73.88, -46.12, 46.12]),
    ("platform.aplatrot", [120.0, 120.0, -120.0, -120.0, 0.0, 0.0]),
    ("platform.joint_base", [0.0, 0.0, -31.071]),       # §3.5.3: ^PW PJ (text value, D9)
    ("platform.pvector1", [49.89, -26.251, -9.0651]),   # eq 3.24
    ("platform.pvector2", [-49.849, -22.7151, -15.979]),  # eq 3.24
    ("platform.joint_center", [0.0, 0.0, 55.0]),        # §3.5.3
    ("legs.joint_offset", 85.0),        # eq 3.29 (and §3.2: "85 mm")
])
def test_design_parameters_as_printed_in_chapter_3(machine, key, printed):
    np.testing.assert_allclose(_design(machine, key), printed, rtol=0, atol=EXACT)


def test_encoder_and_screw_resolution_section_4_3(machine):
    """§4.3: 2048 lines × 4 (quadrature) = 8192 counts/rev on a 20 mm screw: 1 count = 2.4 µm."""
    s = machine.config.servo
    assert s.encoder_lines * s.quadrature == 8192
    assert s.screw_lead_mm == 20.0
    assert abs(s.blu_mm - 2.4e-3) <= PRINTED_0_1_UM_MM
    assert s.counts_per_mm == pytest.approx(8192 / 20.0, rel=0, abs=EXACT)


def test_dac_and_sample_period_sections_4_3_and_5_5(machine):
    """§4.3: 13-bit DAC over ±10 V; §4.3/§5.5: servo period T_s = 0.3 ms."""
    s = machine.config.servo
    assert s.dac_bits == 13 and s.dac_volts == 10.0
    assert s.sample_period_s == pytest.approx(0.3e-3, rel=0, abs=EXACT)


def test_table_4_1_gains(machine):
    """Table 4.1: the tuned PID gains K_p, K_d, K_i per axis, as the machine file carries them."""
    s = machine.config.servo
    np.testing.assert_allclose(s.Kp, [0.0016, 0.0033, 0.002, 0.002, 0.00128, 0.0006],
                               rtol=0, atol=EXACT)
    np.testing.assert_allclose(s.Kd, [0.000049, 0.000075, 0.000065, 0.00005, 0.0000378,
                                      0.000015], rtol=0, atol=EXACT)
    np.testing.assert_allclose(s.Ki, [0.0000004, 0.000003, 0.000003, 0.000003, 0.00001,
                                      0.00001], rtol=0, atol=EXACT)


@pytest.fixture(scope="module")
def straightness(machine):
    """§5.6.1 (Fig 5.9) in the thesis' joint mode, after the approach rapid."""
    prog = tiarapost.load_program(EXAMPLES / "straightness.ngc",
                                  tiarapost.GcodeSettings.from_machine(machine.config))
    blocks = list(prog.blocks)
    assert blocks[0].kind == "rapid"
    limits = tiarapost.InterpLimits.from_machine(machine.config)
    ji = tiarapost.JointInterpolator(lambda G, n: tiarapost.inverse(machine, G, n).slides,
                                     limits)
    first_velocity = last_velocity = None
    for chunk in ji.generate(blocks[1:]):
        if first_velocity is None:
            first_velocity = chunk.velocity[0].copy()
        last_velocity = chunk.velocity[-1].copy()
    return blocks[1:], ji.summary, limits, first_velocity, last_velocity


def test_straightness_profiles_figs_5_10_to_5_13(straightness):
    """§5.6.1, Figs 5.10–5.13 (20 / 32 mm/s single moves on the Fig 5.9 line): every block's
    acceleration is triangular (t_l = 0, Fig 5.11), the velocity has a long constant-velocity
    period with very short pure S curves (Fig 5.12), the jerk is limited by — and reaches — the
    preset peak (Fig 5.10), the acceleration stays inside its limit, and each single move starts
    and ends at rest (Figs 5.12, 5.13)."""
    blocks, s, limits, v_first, v_last = straightness
    moving = np.array([b.kind == "linear" for b in blocks])
    bt = s.blocks
    assert moving.sum() == 12
    np.testing.assert_allclose(bt.feed_achieved_mm_s[moving], [20.0] + [32.0] * 10 + [20.0])
    assert np.all(bt.t_l_s[moving] == 0.0)                                    # triangular
    assert np.all(bt.t_c_s[moving] >= CONSTANT_VELOCITY_SHARE_MIN * bt.t_m_s[moving])
    assert np.all(bt.t_s_s[moving] > 0.0)                                     # S curves present
    assert s.peak_jerk_mm_s3.max() == pytest.approx(limits.jerk_mm_s3, rel=LIMIT_REL)
    assert np.all(s.peak_accel_mm_s2 <= limits.accel_mm_s2 * (1 + LIMIT_REL))
    assert np.all(v_first == 0.0) and np.all(v_last == 0.0)


def test_straightness_seven_block_end_points_section_6_5_3(straightness):
    """§6.5.3: the dial gauge read at each block end: "seven points on the actual motion path"
    per pass, i.e. six blocks each way along one straight line."""
    blocks = [b for b in straightness[0] if b.kind == "linear"]
    ends = np.unique(np.array([b.start.G for b in blocks] + [b.end.G for b in blocks]), axis=0)
    assert len(ends) == 7
    d = ends - ends[0]
    assert np.linalg.matrix_rank(d, tol=1e-3) == 1                            # collinear
