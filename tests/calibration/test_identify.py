"""Acceptance: a machine perturbed at Table 6.1's magnitudes on every leg, measured with 10 µm noise
at 50 planned poses, is calibrated to within 3× the noise on 200 other poses."""
import numpy as np
import pytest

from tiarapost.calibration import params as P
from tiarapost.calibration import measure, plan, sensitivity
from tiarapost.calibration.identify import identify, pose_errors
from tiarapost.machine import load_machine

NOISE_MM = 0.01
M = load_machine()


def _experiment(dofs, seed):
    rng = np.random.default_rng(seed)
    G, n, lam = plan.plan(M, 50, rng, dofs=dofs)
    theta = measure.perturbation(rng)
    truth = P.apply(M, theta)
    meas = measure.simulate(M, truth, G, n, NOISE_MM, rng, slides=lam, axis=dofs == 5)
    return identify(M, meas), truth, theta, rng


@pytest.fixture(scope="module", params=[(5, 11), (3, 12)], ids=["5d", "3d"])
def experiment(request):
    dofs, seed = request.param
    return (dofs,) + _experiment(dofs, seed)


def test_pose_error_within_3x_noise_on_other_poses(experiment):
    dofs, cal, truth, _, rng = experiment
    G, n = plan.random_reachable(M, 200, rng)
    before = pose_errors(M, truth, G, n)
    after = pose_errors(cal.machine, truth, G, n)
    assert before["converged"] and after["converged"]
    assert before["max_mm"] > 1.0                      # starts at millimetres
    assert after["max_mm"] < 3 * NOISE_MM
    if dofs == 5:                                      # the tool axis is calibrated too
        assert before["max_axis_rad"] > 1e-3
        assert after["max_axis_rad"] < 3 * NOISE_MM / P.AXIS_LEVER_MM


def test_identifiable_parameters_within_3_sigma(experiment):
    dofs, cal, truth, theta, _ = experiment
    assert cal.rank == 54 - len(P.gauge_vectors(M, dofs)) == 54 - len(cal.null_space)
    ok = cal.identifiable
    # 5-D: everything but the platform joints' x, y (spin gauge); 3-D: no platform joint coordinate
    assert ok.sum() == (42 if dofs == 5 else 36)
    z = (cal.theta - theta) / cal.sigma
    assert np.all(np.abs(z[ok]) < 3.0)
    # gauge-fixed combinations of the rest: the truth projected off the null space
    Q = np.eye(54) - cal.null_space.T @ cal.null_space
    err = (Q @ ((cal.theta - theta) * P.scale())) / P.scale()
    assert np.all(np.abs(err / cal.sigma) < 3.0)
    # the residuals are the noise, and the uncertainty model is calibrated
    assert 0.7 * NOISE_MM < cal.sigma0_mm < 1.3 * NOISE_MM
    assert cal.rms_before_mm > 100 * cal.rms_after_mm
    assert cal.condition < 1e4


def test_compensation_along_the_rectangle(experiment):
    """IK with the calibrated machine → FK with the true machine ≈ the programmed poses."""
    dofs, cal, truth, _, _ = experiment
    G, n = sensitivity.rectangle_path()
    nominal = pose_errors(M, truth, G, n)
    calibrated = pose_errors(cal.machine, truth, G, n)
    assert nominal["max_mm"] > 1.0
    assert calibrated["max_mm"] < 3 * NOISE_MM


def test_noise_free_recovers_truth_exactly():
    rng = np.random.default_rng(5)
    G, n, lam = plan.plan(M, 30, rng, dofs=5)
    theta = measure.perturbation(rng)
    truth = P.apply(M, theta)
    cal = identify(M, measure.simulate(M, truth, G, n, 0.0, rng, slides=lam))
    assert cal.rms_after_mm < 1e-8
    assert np.abs(cal.theta - theta)[cal.identifiable].max() < 1e-6
    Gt, nt = plan.random_reachable(M, 50, rng)
    assert pose_errors(cal.machine, truth, Gt, nt)["max_mm"] < 1e-7
