"""The sensitivity Monte Carlo: the same trials on 2 Dask workers as serially; zero σ gives
zero error; the command prints the distribution."""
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
