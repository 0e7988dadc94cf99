"""The sensitivity and calibration Monte Carlo: the same trials on 2 Dask workers as serially;
zero σ (zero noise) gives zero error; the commands print the distribution."""
import json

import numpy as np

from tiarapost.calibration.sensitivity import rectangle_path
from tiarapost.cli import main
from tiarapost.machine import load_machine
from tiarapost.scale.executor import SerialExecutor
from tiarapost.scale.montecarlo import MonteCarloSpec, monte_carlo


def test_dask_equals_serial_and_zero_sigma_is_exact(dask2):
    m = load_machine()
    G, n = rectangle_path(5)
    spec = MonteCarloSpec(60, 0.05, 0.05, seed=7)
    a = monte_carlo(m, G, n, spec, SerialExecutor())
    b = monte_carlo(m, G, n, spec, dask2)
    assert a == b and len(a["per_trial_position_error_mm"]) == 60
    zero = monte_carlo(m, G, n, MonteCarloSpec(3, 0.0, 0.0), SerialExecutor())
    assert zero["max_position_error_mm"]["max"] < 1e-6
    # errors grow with σ (first order: linearly)
    big = monte_carlo(m, G, n, MonteCarloSpec(60, 0.1, 0.1, seed=7), SerialExecutor())
    ratio = big["max_position_error_mm"]["mean"] / a["max_position_error_mm"]["mean"]
    assert np.isclose(ratio, 2.0, rtol=0.05)


def test_sensitivity_monte_carlo_cli(capsys):
    assert main(["sensitivity", "--monte-carlo", "10", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["trials"] == 10 and doc["all_converged"]
    assert 0 < doc["max_position_error_mm"]["mean"] < 2
    assert main(["sensitivity", "--monte-carlo", "0"]) == 2


def test_calibration_monte_carlo_dask_equals_serial(dask2):
    """Simulated calibrations: the same trials on 2 workers as serially; the calibrated model
    leaves errors of the order of the measurement noise where the nominal one is millimetres."""
    from tiarapost.scale.calibration_mc import CalibrationMCSpec, calibration_monte_carlo

    m = load_machine()
    spec = CalibrationMCSpec(4, poses=30, noise_mm=0.01, seed=3)
    a = calibration_monte_carlo(m, spec, SerialExecutor())
    b = calibration_monte_carlo(m, spec, dask2)
    assert a == b and a["failed"] == 0 and len(a["per_trial_tool_tip_max_mm"]) == 4
    assert a["nominal_tool_tip_error_mm"]["mean"] > 1.0
    assert a["tool_tip_error_mm"]["max"]["max"] < 5 * spec.noise_mm
    assert 0.7 * spec.noise_mm < a["sigma0_mm"]["mean"] < 1.3 * spec.noise_mm
    exact = calibration_monte_carlo(m, CalibrationMCSpec(2, poses=30, noise_mm=0.0),
                                    SerialExecutor())
    assert exact["tool_tip_error_mm"]["max"]["max"] < 1e-6


def test_calibrate_monte_carlo_cli(capsys, tmp_path):
    assert main(["calibrate", "--monte-carlo", "3", "--poses", "20", "--dofs", "3", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["trials"] == 3 and doc["dofs"] == 3 and set(doc["parameter_error_rms"]) == {
        "slide_joint", "slide_axis", "platform_joint", "leg_length"}
    assert main(["calibrate", "--monte-carlo", "2", "--poses", "20"]) == 0
    assert "tool-tip error after" in capsys.readouterr().out
    assert main(["calibrate", "--monte-carlo", "0"]) == 2
    assert main(["calibrate", "--monte-carlo", "2", "-o", str(tmp_path / "m.toml")]) == 2
    assert main(["calibrate"]) == 2
