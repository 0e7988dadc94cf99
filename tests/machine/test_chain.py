"""Appendix A reproduced from the design parameters through the transform chain (§3.3–3.6).

Each table has its own tolerance, stated here and in docs/machine-model.md with the residual
measured. The document's misprints are corrected explicitly (and the corrections tested).
"""
import numpy as np
import pytest

from appendix_a import TABLES  # noqa: E402  (tests/machine/appendix_a.py, imported by path)
from tiarapost.machine import load_machine

# table -> tolerance (mm, or degrees for A.22/A.23, or unitless for A.20/A.21)
TOL = {
    "A.1": 2e-4, "A.2": 2e-4, "A.3": 2e-4,            # chain exact; 4-decimal printing
    "A.4": 0.03, "A.5": 0.03, "A.8": 0.03, "A.11": 0.03,   # slide joint vector: CAD, ≤ 0.026
    "A.6": 1e-9, "A.7": 1e-9, "A.9": 1e-9, "A.10": 1e-9,   # measured inputs / exact sums
    "A.12": 2e-4,
    "A.13": 1.5e-3, "A.14": 1.5e-3,                   # 31.071 (text) vs 31.07 (tables)
    "A.15": 5e-3, "A.16": 5e-3,                       # platform joint vector: CAD, ≤ 0.0036
    "A.17": 1e-9, "A.18": 1e-9, "A.19": 1e-9,
    "A.20": 2e-4, "A.21": 2e-4,                       # unit vectors, 4 decimals
    "A.22": 5e-3, "A.23": 5e-3,                       # degrees
}


def corrected(name):
    t = np.array(TABLES[name], dtype=float)
    if name == "A.1":
        t[2, 0] = -731.0461          # printed "-31.0461-": symmetry with axis 1 (D1)
    if name == "A.15":
        t[2, 0] = -23.7573           # printed −23.7593: symmetry with axis 1 (D5)
    if name == "A.23":
        t = t[[1, 0, 3, 2, 4, 5]]    # printed with axes 0↔1 and 2↔3 swapped (D6)
    return t


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.mark.parametrize("name", sorted(TOL, key=lambda s: int(s[2:])))
def test_table_from_chain(machine, name):
    got = machine.tables[name]
    want = corrected(name)
    assert got.shape == want.shape
    residual = float(np.max(np.abs(got - want)))
    assert residual <= TOL[name], f"{name}: residual {residual:.5f} > {TOL[name]}"


def test_every_appendix_table_is_checked():
    assert set(TOL) == set(TABLES) == {f"A.{i}" for i in range(1, 24)}


def test_misprints_are_the_only_large_deviations(machine):
    raw = np.array(TABLES["A.1"])
    assert abs(raw[2, 0] - (-31.0461)) < 1e-9                 # as printed
    assert abs(machine.tables["A.1"][2, 0] + 731.0461) < 2e-4   # what the chain gives
    a23 = np.array(TABLES["A.23"])
    assert np.allclose(a23[:4], 180.0 - np.array(TABLES["A.22"])[[1, 0, 3, 2]], atol=1e-4)


def test_x_slide_text_value_contradicts_table_a1():
    """The text's x_slide = 88.9 mm would put axes 4/5 at |x| = 88.9; Table A.1 says 82.2043."""
    a1 = np.array(TABLES["A.1"])
    assert np.allclose(np.abs(a1[4:, 0]), 82.2043)
    assert abs((965.0 - 25.4) * np.tan(np.radians(5.0)) - 82.2043) < 0.05   # a_low ≈ 5°


def test_symmetry_between_mirrored_axes(machine):
    F = machine.F_l
    # plate 3 axes are mirror images in X; plates 1 and 2 mirror each other (0↔3, 1↔2)
    for a, b in ((4, 5), (0, 3), (1, 2)):
        assert np.allclose(F[a, :2] * [-1, 1], F[b, :2], atol=1e-9)


def test_pre_home_zone_within_40mm_of_home(machine):
    from tiarapost import kinematics as kin

    r = kin.inverse(machine, [0.0, 0.0, 1990.0], [0.0, 0.0, 1.0])   # §4.7.2
    assert r.feasible.all()
    assert np.all((r.slides >= 0) & (r.slides <= 40.0))
