"""Differential test against LinuxCNC's own interpreter (issue 11, item 3).

Every shipped LinuxCNC mill program that ``rs274`` runs to the end (a sample of them by default,
all with ``-m slow``), tiarapost's examples, the oracle's own programs (``tests/gcode/ngc``) and
random programs (2 seeds by default, 20 with ``-m slow``) are run through both; move end points (rs274's
print precision: 1e-4 mm in a mm program), tool axes and feeds (relative 1e-6) must agree
(``rs274_oracle.compare``). A file tiarapost rejects passes when the message names the
unsupported feature (else it fails); a file it accepts and that differs fails, unless the
difference is by design (``rs274_oracle.BY_DESIGN``: an expected failure with the reason).
Skipped where rs274 is absent.
"""
from __future__ import annotations

import math
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import rs274_oracle as oracle  # noqa: E402

pytestmark = pytest.mark.skipif(oracle.RS274 is None,
                                reason="LinuxCNC's rs274 is not installed (Debian package "
                                       "linuxcnc-uspace; .ci/run installs it as root)")

def _label(path: str) -> str:
    for root in oracle.SHIPPED_ROOTS:
        if path.startswith(root):
            return os.path.relpath(path, os.path.dirname(root))
    return os.path.relpath(path, os.path.dirname(oracle.EXAMPLES))


SHIPPED = oracle.shipped_files()
OWN = oracle.own_files()
SAMPLE = ("ncfiles/comp.ngc", "ncfiles/tort.ngc", "ncfiles/polar.ngc",
          "ncfiles/useful-subroutines.ngc", "ncfiles/b-index.ngc", "ncfiles/threading.ngc",
          "ncfiles/skeleton.ngc")
"""The shipped files of the default run (the whole corpus is ``-m slow``): cutter compensation
in G17 and G18, arcs and offsets, polar coordinates, subroutines, a tilt axis, a refused
feature (G33), a difference by design (tool direction)."""
SHIPPED_SAMPLE = [p for p in SHIPPED if p.endswith(tuple("/" + k for k in SAMPLE))]


@pytest.fixture(scope="module", autouse=True)
def _rs274_ahead():
    """rs274 on the default run's files, two at a time, before the first test needs one."""
    oracle.prefetch(SHIPPED_SAMPLE + OWN)


@pytest.fixture(scope="module")
def _rs274_on_the_corpus():
    """rs274 on every shipped file ahead (the slow whole-corpus test)."""
    oracle.prefetch(SHIPPED)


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
    if ours.blocks is None:
        if ours.unsupported:
            pytest.skip(f"tiarapost rejects it, naming the unsupported feature: {ours.error}")
        pytest.fail(f"rs274 runs it, tiarapost rejects it without naming an unsupported "
                    f"feature: {ours.error}", pytrace=False)
    res = oracle.compare(run, ours.blocks, ours.chordal_tolerance_mm, controlled=True)
    design = oracle.by_design(path) if shipped else None
    if not res.ok and design:
        pytest.xfail(f"differs by design: {design}: {res.mismatches[0]}")
    assert res.ok, (f"{res.n_mismatched} of {len(run.moves)} moves differ from rs274:\n"
                    + "\n".join(res.mismatches))
    assert res.matched > 0 or not run.moves


@pytest.mark.parametrize("path", SHIPPED_SAMPLE, ids=[_label(p) for p in SHIPPED_SAMPLE])
def test_shipped_sample_matches_rs274(path):
    _check(path, shipped=True)


@pytest.mark.slow
@pytest.mark.parametrize("path", SHIPPED, ids=[_label(p) for p in SHIPPED])
def test_shipped_program_matches_rs274(path, _rs274_on_the_corpus):
    """Every shipped file (benchmarks/ngc_corpus.py prints the table)."""
    _check(path, shipped=True)


@pytest.mark.parametrize("path", OWN, ids=[_label(p) for p in OWN])
def test_own_program_matches_rs274(path):
    _check(path, shipped=False)


def test_corpus_present():
    """The package ships its sample programs: the differential test has something to run."""
    assert len(SHIPPED) > 100, f"only {len(SHIPPED)} programs under {oracle.SHIPPED_ROOTS}"
    assert len(SHIPPED_SAMPLE) == len(SAMPLE), sorted(set(SAMPLE) - {
        _label(p).split("/", 1)[-1] for p in SHIPPED_SAMPLE})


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


# --- random programs ------------------------------------------------------------------------

_PLANES = {"G17": ("XY", "IJ", "Z"), "G18": ("ZX", "KI", "Y"), "G19": ("YZ", "JK", "X")}


def random_program(seed: int, n: int = 150, offsets: bool = True) -> str:
    """A random mill program: G0/G1 with tilts, IJK and R arcs in the three planes (helical
    now and then), G90/G91, G20/G21 switches with F on the same line, feed changes, and with
    ``offsets`` G10 L2 work offsets (G54 rotated, with arcs in all three planes), G54-G56, G92
    and G92.1."""
    import numpy as np

    rng = np.random.default_rng(seed)
    lines = ["G21 G90 G17 G94 F600", "G0 X0 Y0 Z0"]
    pos = {"X": 0.0, "Y": 0.0, "Z": 0.0}
    unit, inc = 1.0, False

    def num(v_mm: float) -> str:
        return f"{v_mm / unit:.4f}"

    for _ in range(n):
        r = rng.random()
        if r < 0.05:
            unit = 25.4 if unit == 1.0 else 1.0
            f = rng.uniform(5, 40) if unit == 25.4 else rng.uniform(100, 1500)
            lines.append(f"{'G20' if unit == 25.4 else 'G21'} F{f:.3f}")   # F before the unit
            continue
        if r < 0.10:
            inc = not inc
            lines.append("G91" if inc else "G90")
            continue
        if r < 0.15:
            lines.append(f"F{rng.uniform(50, 2000) / unit:.3f}")
            continue
        if r < 0.18 and offsets:
            # a new work offset (maybe rotated) or G92, then an absolute point: the program's
            # current point is known again
            inc = False
            new = {k: float(num(rng.uniform(-40, 40))) * unit for k in "XYZ"}
            if rng.random() < 0.5:
                o = " ".join(f"{k}{rng.uniform(-50, 50) / unit:.4f}" for k in "XYZ")
                p = int(rng.integers(1, 4))
                rot = f" R{rng.uniform(-45, 45):.3f}" if p == 1 else ""
                lines += ["G90", f"G10 L2 P{p} {o}{rot}",
                          f"G{53 + p} G0 X{num(new['X'])} Y{num(new['Y'])} Z{num(new['Z'])}"]
            else:
                lines += ["G90", "G92 " + " ".join(f"{k}{num(v)}" for k, v in new.items())
                          if rng.random() < 0.7 else "G92.1",
                          f"G0 X{num(new['X'])} Y{num(new['Y'])} Z{num(new['Z'])}"]
            pos.update(new)
            continue
        if r < 0.55:
            target = {k: pos[k] + rng.uniform(-30, 30) for k in "XYZ" if rng.random() < 0.7}
            words = " ".join(f"{k}{num(v - pos[k] if inc else v)}" for k, v in target.items())
            tilt = ""
            if rng.random() < 0.3:
                tilt = f" A{rng.uniform(-10, 10):.3f} B{rng.uniform(-10, 10):.3f}"
                if inc:   # incremental tilts: keep them small
                    tilt = f" A{rng.uniform(-1, 1):.3f} B{rng.uniform(-1, 1):.3f}"
            lines.append(f"{'G0' if rng.random() < 0.3 else 'G1'} {words}{tilt}".rstrip())
            # the rounded value is what both read
            for k, v in target.items():
                written = float(num(v - pos[k] if inc else v)) * unit
                pos[k] = pos[k] + written if inc else written
            continue
        plane = rng.choice(list(_PLANES))
        (a1, a2), (o1, o2), ax = _PLANES[plane][0], _PLANES[plane][1], _PLANES[plane][2]
        radius = rng.uniform(1, 25)
        phi0 = rng.uniform(0, 2 * np.pi)
        c1 = pos[a1] - radius * np.cos(phi0)
        c2 = pos[a2] - radius * np.sin(phi0)
        phi1 = phi0 + rng.uniform(-2 * np.pi, 2 * np.pi)
        e = {a1: c1 + radius * np.cos(phi1), a2: c2 + radius * np.sin(phi1)}
        if rng.random() < 0.3:
            e[ax] = pos[ax] + rng.uniform(-5, 5)
        code = "G2" if rng.random() < 0.5 else "G3"
        words = " ".join(f"{k}{num(v - pos[k] if inc else v)}" for k, v in e.items())
        written = {k: float(num(v - pos[k] if inc else v)) * unit for k, v in e.items()}
        new = {k: (pos[k] + w if inc else w) for k, w in written.items()}
        if rng.random() < 0.3:
            chord = math.dist((pos[a1], pos[a2]), (new[a1], new[a2]))
            rr = max(radius, chord / 2 + 0.01)
            lines.append(f"{plane} {code} {words} R{num(rr if rng.random() < 0.6 else -rr)}")
        else:
            lines.append(f"{plane} {code} {words} {o1}{num(c1 - pos[a1])} {o2}{num(c2 - pos[a2])}")
        pos.update(new)
    lines += ["G90 G21 G17 G0 Z10", "M2"]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", [1, 2] + [pytest.param(k, marks=pytest.mark.slow)
                                          for k in range(3, 21)])
def test_random_program_matches_rs274(seed, tmp_path):
    path = tmp_path / f"random{seed}.ngc"
    path.write_text(random_program(seed))
    run = oracle.run_file(path)
    assert run.ran_to_end, f"rs274: {run.error}"
    ours = oracle.run_ours(path)
    assert ours.blocks is not None, ours.error
    res = oracle.compare(run, ours.blocks, ours.chordal_tolerance_mm, controlled=True)
    assert res.ok, (f"seed {seed}: {res.n_mismatched} of {len(run.moves)} moves differ:\n"
                    + "\n".join(res.mismatches))
    assert res.matched > 100
