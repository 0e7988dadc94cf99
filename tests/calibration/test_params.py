import numpy as np
from hypothesis import given, settings, strategies as st

from tiarapost import kinematics as kin
from tiarapost.calibration import params as P
from tiarapost.machine import load_machine

M = load_machine()
G = np.array([[0.0, 0.0, 2064.0], [150.0, -80.0, 2150.0], [-120.0, 90.0, 2000.0]])
n = np.array([[0.0, 0.0, 1.0], [0.2, 0.05, 1.0], [-0.1, -0.25, 1.0]])
n /= np.linalg.norm(n, axis=1, keepdims=True)


def _fk_delta(theta, h):
    lam = kin.inverse(M, G, n).slides
    fk = kin.forward(P.apply(M, theta), lam, G, n)
    R = kin.platform_rotation(n)
    dn = fk.n - n
    return np.concatenate([fk.G - G,
                           P.AXIS_LEVER_MM * np.einsum("ni,ni->n", dn, R[:, :, 0])[:, None],
                           P.AXIS_LEVER_MM * np.einsum("ni,ni->n", dn, R[:, :, 1])[:, None]],
                          axis=1) / h


def test_pose_jacobian_matches_forward_kinematics():
    J = P.pose_jacobian(M, G, n, dofs=5)
    for j in range(P.N_PARAMS):
        h = 1e-5 if P.UNITS[j % P.PER_LEG] == "rad" else 1e-4
        th = np.zeros(P.N_PARAMS)
        th[j] = h
        num = _fk_delta(th, h)
        assert np.allclose(num, J[:, :, j], atol=2e-3 * max(1.0, np.abs(J[:, :, j]).max()))


def test_3d_jacobian_is_position_rows_of_5d():
    assert np.allclose(P.pose_jacobian(M, G, n, dofs=3), P.pose_jacobian(M, G, n, dofs=5)[:, :3])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-0.02, 0.02), min_size=54, max_size=54))
def test_offsets_inverts_apply(vals):
    th = np.array(vals)
    assert np.allclose(P.offsets(M, P.apply(M, th)), th, atol=1e-12)
    assert np.allclose(np.linalg.norm(P.apply(M, th).U, axis=1), 1.0)


def test_gauge_vectors_are_unobservable():
    for dofs, k in ((3, 3), (5, 1)):
        B = P.gauge_vectors(M, dofs)
        assert B.shape == (k, 54)
        J = P.pose_jacobian(M, G, n, dofs=dofs) / P.scale()
        assert np.abs(J @ B.T).max() < 1e-9 * np.abs(J).max()
    # a 5-D measurement sees the tilt gauges of the 3-D case
    B3 = P.gauge_vectors(M, 3)[:2]
    J5 = P.pose_jacobian(M, G, n, dofs=5) / P.scale()
    assert np.abs(J5 @ B3.T).max() > 1e-3


def test_leg_jacobian_block_diagonal():
    R = kin.platform_rotation(n)
    lam = kin.inverse(M, G, n).slides
    _, _, J_t = P.leg_terms(M, G, R, lam)
    full = P.block_diag(J_t)
    for i in range(6):
        other = np.ones(54, bool)
        other[9 * i:9 * i + 9] = False
        assert np.all(full[:, i, other] == 0)
