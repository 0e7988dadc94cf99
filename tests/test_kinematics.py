"""Inverse/forward kinematics, pivot angles and Jacobian against the thesis and each other."""
import numpy as np
from hypothesis import given, settings, strategies as st

from tiarapost import kinematics as kin
from tiarapost.machine import load_machine

M = load_machine()
ROUND_TRIP_MM = 1e-6


def test_move_along_minus_y_drives_axes_0_3_negative_4_5_positive():
    """§5.6.2: on the −Y_B blocks of the rectangle, axes 0–3 move negative and 4–5 positive."""
    a = kin.inverse(M, [0.0, 0.0, 2064.0]).slides[0]
    b = kin.inverse(M, [0.0, -50.0, 2064.0]).slides[0]
    d = b - a
    assert np.all(d[:4] < 0) and np.all(d[4:] > 0)


def test_reasons_below_home_beyond_stroke_no_root():
    r = kin.inverse(M, [[0, 0, 1900.0], [0, 0, 2800.0], [3000.0, 0, 2000.0]])
    assert np.all(r.reason[0] == kin.BELOW_HOME) and np.all(r.by_mm[0] > 0)
    assert np.all(r.reason[1] == kin.BEYOND_STROKE)
    assert np.any(r.reason[2] == kin.NO_ROOT)
    assert np.all(np.isfinite(r.slides)) and not r.feasible.any()


def test_below_home_amount_is_the_distance():
    r = kin.inverse(M, [0, 0, 1900.0])
    assert np.allclose(r.by_mm[0], -r.slides[0])


def _tilted(theta_deg, phi_deg):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-500, 500), y=st.floats(-500, 600), z=st.floats(1965, 2600),
       tilt=st.floats(0, 20), phi=st.floats(0, 360))
def test_round_trip_ik_fk(x, y, z, tilt, phi):
    G, n = np.array([x, y, z]), _tilted(tilt, phi)
    r = kin.inverse(M, G, n)
    if not r.feasible[0]:
        assert np.all(np.isfinite(r.by_mm)) and np.all(r.by_mm[r.reason != kin.OK] > 0)
        return
    f = kin.forward(M, r.slides)
    assert f.converged[0]
    assert np.linalg.norm(f.G[0] - G) <= ROUND_TRIP_MM
    assert np.linalg.norm(f.n[0] - n) <= 1e-9
    assert abs(f.spin_deg[0]) < 1e-7


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=6, max_size=6))
def test_inverse_never_raises_on_any_input(vals):
    with np.errstate(all="ignore"):
        r = kin.inverse(M, vals[:3], vals[3:] if any(vals[3:]) else None)
    assert r.slides.shape == (1, 6)


def test_forward_vectorized_converges_across_workspace():
    rng = np.random.default_rng(7)
    N = 20000
    G = np.c_[rng.uniform(-780, 780, N), rng.uniform(-800, 860, N), rng.uniform(1960, 2680, N)]
    n = np.array([_tilted(t, p) for t, p in zip(rng.uniform(0, 15, N), rng.uniform(0, 360, N))])
    r = kin.inverse(M, G, n)
    ok = r.feasible
    assert ok.sum() > 3000
    f = kin.forward(M, r.slides[ok])
    assert f.converged.all()
    assert np.max(np.linalg.norm(f.G - G[ok], axis=1)) <= ROUND_TRIP_MM
    assert f.iterations.max() <= 10


def test_forward_reports_spin_for_general_slides():
    """Slides not from eq 3.20's orientation family: FK still solves all six legs."""
    lam = kin.inverse(M, [0, 0, 2100.0]).slides[0] + np.array([3, -3, 3, -3, 3, -3.0])
    f = kin.forward(M, lam)
    assert f.converged[0] and abs(f.spin_deg[0]) > 0.01


def test_jacobian_matches_finite_differences():
    G, n = np.array([100.0, -50.0, 2150.0]), _tilted(8, 30)
    lam = kin.inverse(M, G, n).slides
    J = kin.jacobian(M, G, n, lam)[0]
    h = 1e-4
    for k in range(3):
        dG = np.zeros(3)
        dG[k] = h
        num = (kin.inverse(M, G + dG, n).slides - kin.inverse(M, G - dG, n).slides)[0] / (2 * h)
        assert np.allclose(J[:, k], num, atol=1e-6)


def test_conditioning_in_range():
    lam = kin.inverse(M, [0, 0, 2100.0]).slides
    c = kin.conditioning(M, kin.jacobian(M, [0, 0, 2100.0], None, lam))
    assert 0.05 < c[0] <= 1.0


def test_pivot_angles_small_at_home_and_grow_with_tilt():
    G = np.array([[0, 0, 2100.0], [0, 0, 2100.0]])
    n = np.array([[0, 0, 1.0], _tilted(15, 0)])
    lam = kin.inverse(M, G, n).slides
    p = kin.pivot_angles(M, G, n, lam)
    assert p.shape == (2, 6, 2)
    assert np.all(np.abs(p[0]) < 10)
    assert np.abs(p[1]).max() > np.abs(p[0]).max()


def test_inverse_slides_fast_path_matches_inverse():
    rng = np.random.default_rng(3)
    G = rng.uniform([-300, -300, 2000], [300, 300, 2300], (500, 3))
    n = rng.normal([0, 0, 1], 0.1, (500, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(kin.inverse_slides(M, G, n), kin.inverse(M, G, n).slides,
                               rtol=0, atol=1e-9)


# issue 15 item 2: far outside the workspace nothing raises; every axis gets a reason
_FAR = st.one_of(st.floats(-1e300, 1e300), st.floats(-1e-300, 1e-300),
                 st.floats(-1e6, 1e6), st.sampled_from([0.0, 1e-320, -1e-320, 1e300]))


@settings(max_examples=150, deadline=None)
@given(G=st.tuples(_FAR, _FAR, _FAR), n=st.tuples(_FAR, _FAR, _FAR))
def test_far_poses_never_raise_and_give_per_axis_reasons(G, n):
    n = np.array(n) if np.any(n) else np.array([0.0, 0.0, 1.0])
    r = kin.inverse(M, G, n)
    assert np.all(np.isfinite(r.slides)) and np.all(~np.isnan(r.by_mm))
    assert np.all((r.reason == kin.OK) | (r.by_mm > 0))
    if np.max(np.abs(np.array(G, dtype=float) - [0, 0, 2064.0])) > 1e4:
        assert np.all(r.reason != kin.OK)
    piv = kin.pivot_angles(M, G, n, r.slides)
    assert piv.shape == (1, 6, 2)
    rc = kin.conditioning(M, kin.jacobian(M, G, n, r.slides))
    assert rc.shape == (1,) and np.isfinite(rc[0]) and 0.0 <= rc[0] <= 1.0


def test_conditioning_of_an_unreachable_pose_is_zero_not_an_svd_error():
    """The vertex of eq 3.33 has the leg normal to its slide: an infinite Jacobian row."""
    G, n = [1200.0, 0.0, 2100.0], [0.0, 0.0, 1.0]
    r = kin.inverse(M, G, n)
    assert np.any(r.reason == kin.NO_ROOT)
    J = kin.jacobian(M, G, n, r.slides)
    assert not np.all(np.isfinite(J))
    assert kin.conditioning(M, J)[0] == 0.0
    ok = kin.inverse(M, [0.0, 0.0, 2064.0])
    both = kin.conditioning(M, np.concatenate([J, kin.jacobian(M, [0, 0, 2064.0], None,
                                                                ok.slides)]))
    assert both[0] == 0.0 and both[1] > 0.0


def test_tiny_tool_axis_is_normalised_without_underflow():
    a = kin.inverse(M, [10.0, 20.0, 2064.0], [1e-300, 0.0, 1e-300])
    b = kin.inverse(M, [10.0, 20.0, 2064.0], [1.0, 0.0, 1.0])
    assert np.allclose(a.slides, b.slides)


def test_non_finite_pose_is_unreachable_not_feasible():
    r = kin.inverse(M, [np.nan, 0.0, 2064.0])
    assert not r.feasible[0] and np.all(r.reason == kin.NO_ROOT)
    assert np.all(r.slides == 0.0) and np.all(np.isinf(r.by_mm))


def test_fk_far_outside_reports_not_converged():
    f = kin.forward(M, [0, 0, 0, 700, 700, 700])
    assert not f.converged[0] and f.residual_mm[0] > kin.FK_CONVERGED_MM
