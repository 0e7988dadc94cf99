"""Kinematic calibration by the inverse-kinematic residual method (thesis §2.3, eqs 2.5–2.6).

For every measured pose j and leg i the leg residual is f_ij = |P_i − F_li − λ_ij U_i| − L_i
(P_i from the measured tool pose), linear in the parameter errors through the block-diagonal
identification Jacobian J_id (:func:`~.params.leg_terms`). What a laser tracker does not measure —
the platform orientation for 3-D measurements, the spin about the tool axis for 5-D ones — is a
per-pose nuisance unknown ω_j. It is eliminated exactly (Schur complement): linearising
f + J_pose [δG; δω] + J_id δθ = 0 gives the pose correction [δG; δω] = −J_pose⁻¹(f + J_id δθ), and
the measured components of that correction are the residuals minimised (weighted in mm; the axis
as AXIS_LEVER_MM × δn). This is the same Gauss–Newton problem as a full bundle adjustment over
(θ, ω_1…ω_N), so the residuals are in measurement units with independent noise and σ̂²(HᵀH)⁺
is the parameter covariance. Levenberg–Marquardt damping guards the first steps.

The problem has exact null directions (:func:`~.params.gauge_vectors`): they are fixed at the
reference values by the minimum-norm (truncated SVD) step; every other direction is identified.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError, UsageError
from ..kinematics import forward, rodrigues
from ..machine.model import Machine
from . import params as P
from .io import Measurements

RANK_RTOL = 1e-9          # singular values below this × σ_max are null directions (gauge)
MAX_ITER = 40
STEP_TOL = 1e-10          # stop when the scaled step (mm) is below this
LM_MU0 = 1e-6             # initial Marquardt damping, relative to σ_max²
LM_GROW, LM_SHRINK = 10.0, 0.1
FK_RESIDUAL_MAX_MM = 1e-6  # the initial orientation estimate must be a converged FK
IDENTIFIABLE_TOL = 1e-6    # largest null-space component of an "identifiable" parameter


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`identify`.

    Attributes
    ----------
    machine : Machine             the calibrated model
    theta : (54,)                 parameter changes from the reference (mm, rad; see params)
    sigma : (54,)                 1σ uncertainties (0 for fixed combinations)
    covariance : (54, 54)
    identifiable : (54,) bool     parameters with no component in the null space
    null_space : (k, 54)          unobservable directions (scaled metric, unit rows)
    rank : int, condition : float (σ_max/σ_min of the column-scaled Jacobian, kept directions)
    rms_before_mm, rms_after_mm : float   RMS pose residual per measured component
    max_before_mm, max_after_mm : float   largest |residual| component
    leg_rms_before_mm, leg_rms_after_mm : float   RMS inverse-kinematic leg residual (eq 2.6 δL)
    sigma0_mm : float             residual standard deviation σ̂
    iterations : int, dofs : int, n_poses : int
    """

    machine: Machine
    theta: np.ndarray
    sigma: np.ndarray
    covariance: np.ndarray
    identifiable: np.ndarray
    null_space: np.ndarray
    rank: int
    condition: float
    rms_before_mm: float
    rms_after_mm: float
    max_before_mm: float
    max_after_mm: float
    leg_rms_before_mm: float
    leg_rms_after_mm: float
    sigma0_mm: float
    iterations: int
    dofs: int
    n_poses: int


def _linearise(m: Machine, meas: Measurements, R: np.ndarray):
    """Residuals r (N, k), Jacobian H (N, k, 54), pose corrections (c, D) and leg residuals."""
    f, J_pose, J_t = P.leg_terms(m, meas.G, R, meas.slides)
    Jinv = np.linalg.inv(J_pose)
    c = -np.einsum("nij,nj->ni", Jinv, f)
    D = -Jinv @ P.block_diag(J_t)
    S = P.output_selector(R, meas.dofs)
    r = np.einsum("nkj,nj->nk", S, c)
    if meas.dofs == 5:
        dn = meas.n - R[:, :, 2]        # measured − current axis, in the tangent basis of n
        r[:, 3] -= P.AXIS_LEVER_MM * np.einsum("ni,ni->n", dn, R[:, :, 0])
        r[:, 4] -= P.AXIS_LEVER_MM * np.einsum("ni,ni->n", dn, R[:, :, 1])
    return r, S @ D, c, D, f


def identify(m0: Machine, meas: Measurements, max_iter: int = MAX_ITER) -> Calibration:
    """Identify the 54 geometric parameters of ``m0`` from measurements (see module docstring).

    Raises
    ------
    UsageError  too few measurements for the identifiable parameters.
    NumericalError  the forward kinematics of a measured slide vector does not converge.
    """
    N, k = len(meas.G), meas.dofs
    fk = forward(m0, meas.slides, meas.G, meas.n)
    if not np.all(fk.residual_mm < FK_RESIDUAL_MAX_MM):
        bad = int(np.argmax(fk.residual_mm))
        raise NumericalError(f"measurement row {bad + 2}: forward kinematics of the slides does "
                             f"not converge (residual {fk.residual_mm[bad]:.3g} mm)")
    R = _orientation(fk)
    sc = P.scale()
    m = m0
    r, H, c, D, f = _linearise(m, meas, R)
    before = (np.sqrt(np.mean(r**2)), np.max(np.abs(r)), np.sqrt(np.mean(f**2)))
    cost = float(np.sum(r**2))
    mu = None
    it = 0
    for it in range(1, max_iter + 1):
        Hs = H.reshape(N * k, -1) / sc
        Uh, s, Vt = np.linalg.svd(Hs, full_matrices=False)
        keep = s > RANK_RTOL * s[0]
        if N * k < int(keep.sum()):
            raise UsageError(f"{N} poses × {k} components < {int(keep.sum())} parameters")
        mu = LM_MU0 * s[0] ** 2 if mu is None else mu
        g = Uh[:, keep].T @ r.ravel()
        while True:
            step_s = -(Vt[keep].T @ (s[keep] / (s[keep] ** 2 + mu) * g))
            step = step_s / sc
            m_try = P.apply(m, step)
            dw = (c + np.einsum("nij,j->ni", D, step))[:, 3:]
            R_try = rodrigues(dw) @ R
            r_t, H_t, c_t, D_t, f_t = _linearise(m_try, meas, R_try)
            cost_t = float(np.sum(r_t**2))
            if cost_t <= cost or mu > 1e12 * s[0] ** 2:
                break
            mu *= LM_GROW
        m, R, r, H, c, D, f, cost = m_try, R_try, r_t, H_t, c_t, D_t, f_t, cost_t
        mu *= LM_SHRINK
        if np.linalg.norm(step_s) < STEP_TOL:
            break
    Hs = H.reshape(N * k, -1) / sc
    _, s, Vt = np.linalg.svd(Hs, full_matrices=False)
    keep = s > RANK_RTOL * s[0]
    rank = int(keep.sum())
    dof = max(N * k - rank, 1)
    sigma0 = float(np.sqrt(cost / dof))
    Vk = Vt[keep]
    cov_s = sigma0**2 * (Vk.T / s[keep] ** 2) @ Vk
    cov = cov_s / np.outer(sc, sc)
    null = Vt[~keep]
    identifiable = np.all(np.abs(null) < IDENTIFIABLE_TOL, axis=0)
    return Calibration(
        machine=m, theta=P.offsets(m0, m), sigma=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        covariance=cov, identifiable=identifiable, null_space=null, rank=rank,
        condition=float(s[0] / s[keep][-1]),
        rms_before_mm=float(before[0]), max_before_mm=float(before[1]),
        leg_rms_before_mm=float(before[2]), rms_after_mm=float(np.sqrt(np.mean(r**2))),
        max_after_mm=float(np.max(np.abs(r))), leg_rms_after_mm=float(np.sqrt(np.mean(f**2))),
        sigma0_mm=sigma0, iterations=it, dofs=k, n_poses=N)


def _orientation(fk) -> np.ndarray:
    """Full platform rotations (N, 3, 3) of a forward-kinematics result (eq 3.20 · Rz(spin))."""
    from ..kinematics import platform_rotation

    a = np.radians(fk.spin_deg)
    Rz = np.zeros((len(a), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = np.cos(a), -np.sin(a), np.sin(a), np.cos(a)
    Rz[:, 2, 2] = 1.0
    return platform_rotation(fk.n) @ Rz


def pose_errors(m_cmd: Machine, m_true: Machine, G, n) -> dict:
    """Where the tool goes when ``m_cmd`` commands poses (G, n) on the machine ``m_true``.

    Returns max and RMS tool-tip error (mm) and max axis error (rad) over the poses, and the
    per-pose arrays ``position_mm`` (N,) and ``axis_rad`` (N,).
    """
    from ..kinematics import inverse

    lam = inverse(m_cmd, G, n).slides
    fk = forward(m_true, lam, G, n)
    e = np.linalg.norm(fk.G - G, axis=1)
    a = np.arccos(np.clip(np.einsum("ni,ni->n", fk.n, n / np.linalg.norm(n, axis=1)[:, None]), -1, 1))
    return {"max_mm": float(e.max()), "rms_mm": float(np.sqrt(np.mean(e**2))),
            "max_axis_rad": float(a.max()), "position_mm": e, "axis_rad": a,
            "converged": bool(fk.converged.all())}
