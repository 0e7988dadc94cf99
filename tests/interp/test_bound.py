"""The toppra lower bound (interp.bound): a span on which toppra's default (interpolation)
discretisation fails on every grid is solved with collocation instead of making the whole
bound NaN (LinuxCNC's 3D_Chips had 12 such spans of 246; where both work they agree to 1e-4)."""
import numpy as np
import pytest

from tiarapost.interp.bound import lower_bound_s

from .cartesian_helpers import limits, machine, polyline

pytest.importorskip("toppra")


def _program():
    pts = np.array([(0, 0, 2064), (20, 0, 2064), (20, 15, 2064), (0, 15, 2064)], float)
    return polyline(pts, 50.0, blend="exact")


def test_bound_falls_back_to_collocation(monkeypatch):
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    blocks = _program()
    ref = lower_bound_s(machine(), blocks, limits(), 0.001)
    assert np.isfinite(ref) and ref >= sum(20.0 / 50 for _ in range(3)) * 0.74

    real = algo.TOPPRA
    refused = []

    class InterpolationFails(real):
        """toppra whose interpolation-discretised instances fail (the 3D_Chips symptom)."""

        def compute_trajectory(self, *a, **k):
            schemes = [c.discretization_type for c in self.constraints
                       if isinstance(c, constraint.JointAccelerationConstraint)]
            if constraint.DiscretizationType.Interpolation in schemes:
                refused.append(1)
                return None
            return super().compute_trajectory(*a, **k)

    monkeypatch.setattr(algo, "TOPPRA", InterpolationFails)
    got = lower_bound_s(machine(), blocks, limits(), 0.001)
    assert len(refused) == 3 * 3                  # three spans, three grids each
    assert np.isfinite(got) and abs(got - ref) <= 2e-3 * ref


def test_bound_is_below_a_slow_rest_to_rest_move():
    """A 50 mm move at 10 mm/s: the bound is ≈ L/F and below the achieved time (it was 5.20 s
    against 5.01 s achieved: the first and last toppra grid cell, 1 mm long, start and end at
    rest and cost ≈ 0.1 s each; the grid is now refined geometrically towards both ends)."""
    from tiarapost.interp import CartesianInterpolator

    blocks = polyline([(0, 0, 2064), (50, 0, 2064)], 10.0, blend="exact")
    ci = CartesianInterpolator(machine(), limits())
    for _ in ci.generate(blocks):
        pass
    b = lower_bound_s(machine(), blocks, limits(), 0.001)
    assert 5.0 <= b <= ci.summary.duration_s and b <= 5.0 + 0.005
