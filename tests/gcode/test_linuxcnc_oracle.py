"""Differential test against LinuxCNC's own interpreter (issue 11, item 3).

Every shipped LinuxCNC mill program that ``rs274`` runs to the end, tiarapost's examples and
the oracle's own programs (``tests/gcode/ngc``) are run through both; move end points (rs274's
print precision: 1e-4 mm in a mm program), tool axes and feeds (relative 1e-6) must agree
(``rs274_oracle.compare``). A file tiarapost rejects passes when the message names the
unsupported feature; a file it accepts and that differs fails. Skipped where rs274 is absent.
"""
from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rs274_oracle as oracle  # noqa: E402

pytestmark = pytest.mark.skipif(oracle.RS274 is None,
                                reason="LinuxCNC's rs274 is not installed (Debian package "
                                       "linuxcnc-uspace; .ci/run installs it as root)")

KNOWN_GAPS = {
    "arc_turns.ngc": "the P word of G2/G3 (full turns) is not read",
}
"""Own programs tiarapost does not yet run as LinuxCNC does: expected to fail (not strict),
each with the reason; remove an entry when it passes."""


def _label(path: str) -> str:
    for root in oracle.SHIPPED_ROOTS:
        if path.startswith(root):
            return os.path.relpath(path, os.path.dirname(root))
    return os.path.relpath(path, os.path.dirname(oracle.EXAMPLES))


SHIPPED = oracle.shipped_files()
OWN = oracle.own_files()


@pytest.fixture(scope="module", autouse=True)
def _rs274_ahead():
    """rs274 on every file, two at a time, before the first test needs one."""
    oracle.prefetch(SHIPPED + OWN)


def _check(path: str, shipped: bool) -> None:
    run = oracle.run_file(path)
    if shipped:
        why = oracle.excluded(path, run)
        if why:
            pytest.skip(f"not a mill program rs274 runs to the end: {why}")
    else:
        assert run.ran_to_end, f"rs274 does not run our program: {run.error}"
    try:
        ours = oracle.run_ours(path)
    except Exception as exc:  # noqa: BLE001 - no input may produce a traceback: a failure
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        pytest.fail(f"tiarapost raised {type(exc).__name__}: {exc} "
                    f"({os.path.basename(where.filename)}:{where.lineno})", pytrace=False)
    gap = KNOWN_GAPS.get(os.path.basename(path)) if not shipped else None
    if ours.blocks is None:
        if ours.unsupported:
            pytest.skip(f"tiarapost rejects it, naming the unsupported feature: {ours.error}")
        if gap:
            pytest.xfail(f"{gap}: {ours.error}")
        if shipped:
            # rs274 runs it, tiarapost calls it malformed: the language is still being
            # completed (issue 11); reported, not failed, until then
            pytest.xfail(f"rejected without naming an unsupported feature: {ours.error}")
        pytest.fail(f"rs274 runs it, tiarapost rejects it: {ours.error}")
    res = oracle.compare(run, ours.blocks, ours.chordal_tolerance_mm, controlled=True)
    if not res.ok and gap:
        pytest.xfail(f"{gap}: {res.mismatches[0]}")
    assert res.ok, (f"{res.n_mismatched} of {len(run.moves)} moves differ from rs274:\n"
                    + "\n".join(res.mismatches))
    assert res.matched > 0 or not run.moves
    if gap:
        pytest.fail(f"passes now: remove {os.path.basename(path)!r} from KNOWN_GAPS")


@pytest.mark.parametrize("path", SHIPPED, ids=[_label(p) for p in SHIPPED])
def test_shipped_program_matches_rs274(path):
    _check(path, shipped=True)


@pytest.mark.parametrize("path", OWN, ids=[_label(p) for p in OWN])
def test_own_program_matches_rs274(path):
    _check(path, shipped=False)


def test_corpus_present():
    """The package ships its sample programs: the differential test has something to run."""
    assert len(SHIPPED) > 100, f"only {len(SHIPPED)} programs under {oracle.SHIPPED_ROOTS}"


# --- the oracle itself ----------------------------------------------------------------------

def test_oracle_units_offsets_and_feed(tmp_path):
    """Machine coordinates in mm: inches scaled, G92 and G5x offsets and the XY rotation
    applied like emccanon's from_prog; F converted with the units in force when it is set."""
    prog = tmp_path / "p.ngc"
    prog.write_text("G20 F10\nG1 X1\nG21\nG1 X30 F600\nG10 L2 P1 X5 Y0 R90\nG54 G1 X1 Y0\n"
                    "G92 X0\nG1 X1\nG0 Y2 A10 B-5\nM2\n")
    run = oracle.run_file(prog)
    assert run.ran_to_end, run.error
    ends = [m.end_mm for m in run.moves]
    assert ends[0] == pytest.approx((25.4, 0, 0))
    assert ends[1] == pytest.approx((30, 0, 0))
    assert ends[2] == pytest.approx((5, 1, 0), abs=1e-4)          # rotated 90 deg, then +G54
    assert ends[3] == pytest.approx((5, 2, 0), abs=1e-4)          # G92: program X0 = here
    assert run.moves[0].feed_mm_s == pytest.approx(10 / 60)   # F read before G20
    assert run.moves[1].feed_mm_s == pytest.approx(10)
    assert run.moves[4].kind == "rapid" and run.moves[4].ab_deg == pytest.approx((10, -5))


def test_oracle_arc_geometry(tmp_path):
    prog = tmp_path / "a.ngc"
    prog.write_text("G21 F60\nG0 X10 Y0\nG3 X0 Y10 I-10 J0\nG2 X0 Y10 Z-2 I0 J-10 P2\n"
                    "G18 G2 X10 Z-2 I5 K0\nM2\n")
    run = oracle.run_file(prog)
    a1, a2, a3 = (m.arc for m in run.moves[1:])
    assert a1.sweep_rad == pytest.approx(1.5707963, abs=1e-6)
    assert a1.center_mm == pytest.approx((0, 0, 0))
    assert a2.sweep_rad == pytest.approx(-4 * 3.14159265, abs=1e-6)  # full circle, 2 turns
    assert a3.normal == pytest.approx((0, 1, 0))


def test_compare_reports_a_wrong_end_point(tmp_path):
    """The comparison catches a difference: tiarapost's blocks of another program."""
    a, b = tmp_path / "a.ngc", tmp_path / "b.ngc"
    a.write_text("G21 G1 X1 Y1 F60\nG2 X3 Y1 I1 J0\nM2\n")
    b.write_text("G21 G1 X1 Y1.001 F60\nG2 X3 Y1.001 I1 J0\nM2\n")
    run = oracle.run_file(a)
    assert oracle.compare(run, oracle.run_ours(a).blocks).ok
    res = oracle.compare(run, oracle.run_ours(b).blocks)
    assert not res.ok and "end" in res.mismatches[0]
    c = tmp_path / "c.ngc"
    c.write_text("G21 G1 X1 Y1 F60\nG3 X3 Y1 I1 J0\nM2\n")     # the other way round
    res = oracle.compare(run, oracle.run_ours(c).blocks)
    assert not res.ok and "sweep" in res.mismatches[0]
