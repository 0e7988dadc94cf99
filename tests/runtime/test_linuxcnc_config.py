"""hal-config's output and the linuxcnc backend's argument checks, without LinuxCNC (the runs
through real HAL are in test_linuxcnc.py)."""
import configparser
import subprocess
import sys

import numpy as np
import pytest

from tiarapost.cli import main
from tiarapost.runtime import RuntimeConfig
from tiarapost.runtime.hal import config as hc


@pytest.fixture(scope="module")
def machine():
    from tiarapost.machine import load_machine

    return load_machine()


def test_gains_are_eq_4_1_in_mm_and_seconds(machine):
    """HAL's pid: P·e + I·∫e dt + D·de/dt with e in mm equals eq (4.1) with e in counts per
    sample: same volts for the same error history."""
    rc = RuntimeConfig(stroke_mm=tuple(machine.stroke))
    s = machine.servo
    cpm, T = s.counts_per_mm, s.sample_period_s
    for i, g in enumerate(hc.gains(s, rc)):
        e_mm, n = 0.01, 7   # a constant error for n samples
        hal = g["P"] * e_mm + g["I"] * e_mm * n * T
        thesis = s.Kp[i] * e_mm * cpm + s.Ki[i] * e_mm * cpm * n
        assert hal == pytest.approx(thesis)
        assert g["D"] * (e_mm / T) == pytest.approx(s.Kd[i] * e_mm * cpm)
        assert g["MAX_ERROR_I"] / T * cpm * s.Ki[i] == pytest.approx(rc.integration_limit_V[i])
        assert g["SOFT_MAX"] == pytest.approx(machine.stroke[i] + rc.soft_margin_mm)


def test_hal_config_cli_writes_both_variants(tmp_path, machine):
    for extra in ([], ["--simulate"]):
        r = subprocess.run([sys.executable, "-m", "tiarapost", "hal-config", "-o", str(tmp_path),
                            *extra], cwd=tmp_path, capture_output=True, timeout=60)
        assert r.returncode == 0, r.stderr.decode()
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["tiara-sim.hal", "tiara-sim.ini", "tiara.hal", "tiara.ini"]   # no temp
    for ini in ("tiara.ini", "tiara-sim.ini"):
        cp = configparser.ConfigParser(inline_comment_prefixes=("#",))
        cp.read(tmp_path / ini)
        assert cp["TIARA"]["MACHINE_HASH"] == machine.hash
        assert int(cp["TIARA"]["SERVO_PERIOD"]) == round(machine.servo.sample_period_s * 1e9)
        assert [cp.has_section(f"AXIS_{i}") for i in range(6)] == [True] * 6
    real = (tmp_path / "tiara.hal").read_text()
    assert "FILL IN" in real and "sim-drive" not in real
    assert "sets tiara-estop-ok FALSE" in real     # un-netted E-stop must not read "ok"
    sim = (tmp_path / "tiara-sim.hal").read_text()
    assert "FILL IN" not in sim and "sets tiara-estop-ok TRUE" in sim
    for text in (real, sim):   # every INI key the HAL file uses exists
        for key in ("P", "I", "D", "FF1", "MAX_ERROR_I", "FERROR", "SOFT_MIN"):
            assert f"[AXIS_5]{key}" in text


@pytest.mark.parametrize("argv", [
    ["hal-config", "-o", "/nonexistent/dir"],
    ["home", "--backend", "linuxcnc"],
    ["jog", "--backend", "linuxcnc", "--incremental", "1", "0", "0", "0", "0", "0"],
])
def test_bad_usage_exit_2(capsys, argv):
    assert main(argv) == 2
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("extra", [
    ["--fault", "deadline:at=0.1"], ["--hal-attach", "--hal-config", "x.hal"],
    ["--hal-config", "missing.hal"], ["--realtime"], ["--hal-attach", "--fault", "amp_fault:axis=1"],
    ["--hal-config", "x.hal", "--start", "1", "1", "1", "1", "1", "1"],
])
def test_play_linuxcnc_argument_checks(capsys, tmp_path, machine, extra):
    """Bad combinations are refused (exit 2) before any HAL is started."""
    from tiarapost import stream

    from .conftest import _chunks, at_rest_shape, stream_meta

    t = np.arange(1000) * 3e-4
    path = tmp_path / "s.mcap"
    stream.write_stream(path, _chunks(100 + at_rest_shape(t, 1.0)[:, None] * np.ones(6)),
                        stream_meta(machine))
    (tmp_path / "x.hal").write_text("# nothing\n")
    extra = [str(tmp_path / a) if a.endswith(".hal") else a for a in extra]
    assert main(["play", str(path), "--backend", "linuxcnc", *extra]) == 2
    assert "Traceback" not in capsys.readouterr().err
