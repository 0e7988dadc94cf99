"""The work-offset hint of an infeasible report (check/placement.py): a program written around
Z = 0, as for a Cartesian mill, is told the shift that brings it into the workspace, and the
shift it is told makes it feasible."""
from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import tiarapost
from tiarapost.check import check_program
from tiarapost.check.placement import (MAX_SHARE_FOR_HINT, MIN_GAIN, placement_of,
                                       suggest_placement)
from tiarapost.cli import main

#: a square pocket outline at the part's zero, as a mill's CAM writes it (Z 0 is the top)
AT_ZERO = """G21 G90 G64
G0 X-20 Y-20 Z5
G1 Z-2 F600
G1 X20
G1 Y20
G1 X-20
G1 Y-20
G0 Z5
M2
"""


_MACHINE = tiarapost.load_machine()


@pytest.fixture(scope="module")
def machine():
    return _MACHINE


def _report(machine, tmp_path, text):
    path = tmp_path / "r.ngc"
    path.write_text(text)
    settings = tiarapost.GcodeSettings.from_machine(machine.config)
    return check_program(machine, tiarapost.load_program(str(path), settings).blocks)


def _setup(tmp_path, offset):
    p = tmp_path / "setup.toml"
    p.write_text("[work_offsets]\nG54 = [%s]\n" % ", ".join(f"{v:g}" for v in offset))
    return str(p)


def test_a_program_at_the_part_zero_is_told_the_offset_that_makes_it_feasible(
        machine, tmp_path, capsys):
    report = _report(machine, tmp_path, AT_ZERO)
    assert not report.feasible
    p = placement_of(machine, report)
    assert p is not None and p.share_before == 0.0 and p.share_after == 1.0
    assert p.offset_mm[:2] == (0.0, 0.0) and p.offset_mm[2] > p.workspace_z0_mm
    assert p.lo_mm == pytest.approx((-20, -20, -2)) and p.hi_mm == pytest.approx((20, 20, 5))
    # the first block starts at the machine's start pose, which an offset does not move: its
    # start is left out of the extents (Z would span 2 m and no shift would fit)
    prog = tmp_path / "p.ngc"
    prog.write_text(AT_ZERO)
    assert main(["check", str(prog)]) == 1
    out = capsys.readouterr().out
    z = f"{p.offset_mm[2]:.0f}"
    assert f"G54 = [0, 0, {z}]" in out and "0% of the program's poses" in out
    assert main(["check", str(prog), "--setup", _setup(tmp_path, p.offset_mm)]) == 0
    assert "note:" not in capsys.readouterr().out


def test_json_documents_carry_the_hint(machine, tmp_path, capsys):
    prog = tmp_path / "p.ngc"
    prog.write_text(AT_ZERO)
    assert main(["check", str(prog), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    pl = doc["placement"]
    assert pl["share_before"] == 0.0 and pl["share_after"] == 1.0 and pl["offset_mm"][2] > 1900
    assert set(pl["extents_mm"]) == {"lo", "hi"}
    assert main(["compile", str(prog), "-o", str(tmp_path / "o.mcap"), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["compiled"] is False and doc["placement"] == pl
    assert not (tmp_path / "o.mcap").exists()
    assert main(["check", str(prog), "--html", str(tmp_path / "r.html")]) == 1
    assert 'class="placement"' in (tmp_path / "r.html").read_text()


def test_no_hint_for_a_feasible_or_a_mostly_reachable_program(machine, tmp_path, capsys):
    ok = "G21 G90\nG1 Z2100 F3000\nG1 X100 Y50\nM2\n"
    assert placement_of(machine, _report(machine, tmp_path, ok)) is None
    prog = tmp_path / "p.ngc"
    prog.write_text(ok)
    assert main(["check", str(prog), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["placement"] is None
    # one block dips below the workspace: a local violation, not a misplaced program
    local = ("G21 G90\nG1 Z2100 F3000\n" + "".join(f"G1 X{10 * i}\n" for i in range(1, 20))
             + "G1 Z1900\nG1 Z2100\nM2\n")
    report = _report(machine, tmp_path, local)
    assert not report.feasible
    assert placement_of(machine, report) is None


def test_a_program_off_to_the_side_is_centred(machine, tmp_path):
    """Reachable by no height as it stands (X 900-1000 is outside the workspace at every Z):
    the candidate centred on Z_B wins."""
    text = "G21 G90 G64\nG0 X900 Y0 Z0\nG1 X1000 F600\nG1 Y40\nG1 X900\nM2\n"
    p = placement_of(machine, _report(machine, tmp_path, text))
    assert p is not None and p.share_after == 1.0
    assert p.offset_mm[:2] == (-950.0, -20.0)


def test_what_cannot_be_placed_gets_no_hint(machine):
    """Taller than the workspace search box, or nothing finite: None, no error."""
    tall = SimpleNamespace(G=np.array([[0, 0, 0.0], [0, 0, 1500.0], [0, 0, 3000.0]]),
                           n=np.tile([0, 0, 1.0], (3, 1)), block=np.array([1, 1, 2]),
                           u=np.array([0.0, 1.0, 1.0]))
    assert suggest_placement(machine, tall) is None
    nan = SimpleNamespace(G=np.full((4, 3), np.nan), n=np.full((4, 3), np.nan),
                          block=np.arange(4), u=np.ones(4))
    assert suggest_placement(machine, nan) is None
    empty = SimpleNamespace(G=np.empty((0, 3)), n=np.empty((0, 3)), block=np.empty(0, int),
                            u=np.empty(0))
    assert suggest_placement(machine, empty) is None
    assert 0 < MAX_SHARE_FOR_HINT < 1


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.floats(-3000, 3000),
       st.floats(0, 400), st.floats(0, 0.6))
def test_random_traces_give_a_sound_hint_or_none(seed, count, z0, size, tilt):
    """Random pose clouds (any height, size and tilt): None, or an offset of whole mm that
    reaches MIN_GAIN more of the poses than as they stand; never a warning or an error."""
    rng = np.random.default_rng(seed)
    G = rng.uniform(-size, size, (count, 3)) + [0, 0, z0]
    n = np.c_[rng.uniform(-tilt, tilt, (count, 2)), np.ones(count)]
    trace = SimpleNamespace(G=G, n=n, block=np.arange(1, count + 1), u=np.ones(count))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = suggest_placement(_MACHINE, trace)
    if p is not None:
        assert all(float(v).is_integer() for v in p.offset_mm)
        assert p.share_after >= p.share_before + MIN_GAIN
        assert p.share_before <= MAX_SHARE_FOR_HINT
        assert 0 < p.poses <= count
