"""The geometric error model: 9 parameters per leg, the leg (inverse-kinematic) residual and its
block-diagonal identification Jacobian (thesis §2.3, eqs 2.5–2.6), and the linearised map from
parameter errors to tool-pose errors (eq 2.4).

Parameter vector θ (54,), leg-major, 9 per leg ``i``::

    9i+0..2  F_l,i   slide-joint home position (mm, B)
    9i+3..4  U_i     slide-axis direction: small rotations (rad) about the tangent basis e1, e2
    9i+5..7  P_G,i   platform-joint centre (mm, platform frame G)
    9i+8     L_i     leg length (mm)

θ is always an *offset* from a reference :class:`Machine`; :func:`apply` makes the perturbed
machine. Leg residual (eq 2.5 with the slide joint of eq 3.30)::

    f_i = |G + R P_G,i − F_l,i − λ_i U_i| − L_i

Its derivatives (u_i the unit leg vector S→P, r_i = R P_G,i)::

    ∂f/∂[δG, δω] = [u_i, r_i × u_i]              (pose Jacobian, 6×6 per pose)
    ∂f/∂F_l = −u_i,  ∂f/∂(a, b) = −λ_i u_i·(e1, e2),  ∂f/∂P_G = Rᵀ u_i,  ∂f/∂L = −1

Row i depends on leg i's parameters only: the identification Jacobian is block diagonal.
"""
from __future__ import annotations

import numpy as np

from ..kinematics import platform_rotation
from ..machine.model import Machine

N_LEGS = 6
PER_LEG = 9
N_PARAMS = N_LEGS * PER_LEG
GROUPS = {"slide_joint": (0, 1, 2), "slide_axis": (3, 4), "platform_joint": (5, 6, 7),
          "leg_length": (8,)}
_LOCAL = ("F_l.x", "F_l.y", "F_l.z", "U.a", "U.b", "P_G.x", "P_G.y", "P_G.z", "L")
UNITS = ("mm", "mm", "mm", "rad", "rad", "mm", "mm", "mm", "mm")
AXIS_LEVER_MM = 100.0
"""Tool-axis errors are weighted as the displacement they cause this far along the axis (a 5-D
measurement = the tool tip plus a second point on the spindle axis AXIS_LEVER_MM away)."""


def names() -> list[str]:
    """Parameter names ``leg<i>.<F_l.x|…|L>`` (54,)."""
    return [f"leg{i}.{s}" for i in range(N_LEGS) for s in _LOCAL]


def group_index(group: str, legs=range(N_LEGS)) -> np.ndarray:
    """Indices into θ of one parameter group (see ``GROUPS``) for the given legs."""
    return np.array([PER_LEG * i + k for i in legs for k in GROUPS[group]], dtype=int)


def tangent_basis(U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (6, 3) each, orthogonal to each slide axis U (6, 3) and to each other.

    e1 is the axis-1 rotation direction: for U ≈ z, e1 ≈ x and e2 ≈ y, so (a, b) are the tilts of
    the slide toward +x and +y.
    """
    U = U / np.linalg.norm(U, axis=1, keepdims=True)
    ref = np.where((np.abs(U[:, 1]) < 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    e1 = np.cross(ref, U)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(U, e1)
    return e1, e2


def apply(m: Machine, theta) -> Machine:
    """The machine with parameter offsets θ (54,) added (U rotated exactly, kept unit)."""
    t = np.asarray(theta, dtype=float).reshape(N_LEGS, PER_LEG)
    e1, e2 = tangent_basis(m.U)
    # exact rotation of U toward d = a e1 + b e2 by |d| rad (first order: δU = a e1 + b e2)
    ang = np.hypot(t[:, 3], t[:, 4])
    d = t[:, 3:4] * e1 + t[:, 4:5] * e2
    dn = d / np.where(ang > 0, ang, 1.0)[:, None]
    U = np.cos(ang)[:, None] * m.U + np.sin(ang)[:, None] * dn
    return m.with_params(F_l=m.F_l + t[:, 0:3], U=U, P_G=m.P_G + t[:, 5:8], L=m.L + t[:, 8])


def leg_terms(m: Machine, G, R, slides):
    """Leg geometry of N poses.

    Parameters
    ----------
    G : (N, 3) tool tips, R : (N, 3, 3) platform rotations, slides : (N, 6) λ (mm).

    Returns
    -------
    f : (N, 6) leg residuals (mm), J_pose : (N, 6, 6), J_theta : (N, 6, 9) — row i of pose n
    w.r.t. leg i's own nine parameters (the diagonal blocks of the identification Jacobian).
    """
    lam = np.atleast_2d(slides)
    r = np.einsum("nij,aj->nai", R, m.P_G)
    S = m.F_l + lam[:, :, None] * m.U
    d = G[:, None, :] + r - S
    length = np.linalg.norm(d, axis=-1)
    u = d / length[..., None]
    f = length - m.L
    J_pose = np.concatenate([u, np.cross(r, u)], axis=-1)
    e1, e2 = tangent_basis(m.U)
    J_t = np.empty(f.shape + (PER_LEG,))
    J_t[..., 0:3] = -u
    J_t[..., 3] = -lam * np.einsum("nai,ai->na", u, e1)
    J_t[..., 4] = -lam * np.einsum("nai,ai->na", u, e2)
    J_t[..., 5:8] = np.einsum("nji,naj->nai", R, u)
    J_t[..., 8] = -1.0
    return f, J_pose, J_t


def block_diag(J_t: np.ndarray) -> np.ndarray:
    """Expand (N, 6, 9) diagonal blocks to the full identification Jacobian (N, 6, 54)."""
    N = J_t.shape[0]
    full = np.zeros((N, N_LEGS, N_PARAMS))
    for i in range(N_LEGS):              # 6 legs, not poses
        full[:, i, PER_LEG * i:PER_LEG * (i + 1)] = J_t[:, i]
    return full


def output_selector(R: np.ndarray, dofs: int) -> np.ndarray:
    """(N, k, 6) map from a platform twist [δG, δω] to the measured tool-pose components (mm).

    ``dofs`` 3: δG. ``dofs`` 5: δG and AXIS_LEVER_MM·δn in the tangent basis (x_G, y_G) of n,
    δn = δω × n. The spin δω·n is never a tool-pose error (5-axis tool).
    """
    N = R.shape[0]
    S = np.zeros((N, dofs, 6))
    S[:, 0:3, 0:3] = np.eye(3)
    if dofs == 5:
        t1, t2 = R[:, :, 0], R[:, :, 1]
        S[:, 3, 3:] = AXIS_LEVER_MM * t2          # δn·t1 = δω·(n × t1) = δω·t2
        S[:, 4, 3:] = -AXIS_LEVER_MM * t1         # δn·t2 = −δω·t1
    elif dofs != 3:
        raise ValueError("dofs must be 3 or 5")
    return S


def pose_jacobian(m: Machine, G, n, slides=None, dofs: int = 5, R=None) -> np.ndarray:
    """Linearised error map: tool-pose error per parameter error (N, k, 54) at poses (G, n).

    δpose = −J_pose⁻¹ J_id δθ (eq 2.4 with the slides held at the commanded values): how far the
    tool moves (mm; axis error × AXIS_LEVER_MM) when the machine differs from ``m`` by δθ.
    """
    G = np.atleast_2d(np.asarray(G, dtype=float))
    if R is None:
        R = platform_rotation(n)
    if slides is None:
        from ..kinematics import inverse

        slides = inverse(m, G, n).slides
    _, J_pose, J_t = leg_terms(m, G, R, slides)
    D = -np.linalg.solve(J_pose, block_diag(J_t))
    return np.einsum("nkj,njp->nkp", output_selector(R, dofs), D)


def offsets(m0: Machine, m: Machine) -> np.ndarray:
    """θ (54,) with ``apply(m0, θ)`` ≡ ``m`` (the exact inverse of :func:`apply`)."""
    t = np.zeros((N_LEGS, PER_LEG))
    t[:, 0:3] = m.F_l - m0.F_l
    t[:, 5:8] = m.P_G - m0.P_G
    t[:, 8] = m.L - m0.L
    e1, e2 = tangent_basis(m0.U)
    U = m.U / np.linalg.norm(m.U, axis=1, keepdims=True)
    a, b = np.einsum("ai,ai->a", U, e1), np.einsum("ai,ai->a", U, e2)
    s = np.hypot(a, b)
    ang = np.arctan2(s, np.einsum("ai,ai->a", U, m0.U))
    k = ang / np.where(s > 0, s, 1.0)
    t[:, 3], t[:, 4] = k * a, k * b
    return t.ravel()


ANGLE_SCALE_MM = 360.0
"""Column scale of the slide-axis angles (≈ half the slide stroke): a 1 mrad tilt moves the slide
joint ≈ 0.36 mm, so scaled columns are all "mm of joint motion" (conditioning, SVD, D-optimality)."""


def scale() -> np.ndarray:
    """(54,) parameter scale: 1 for mm parameters, ANGLE_SCALE_MM for angles (rad)."""
    return np.tile(np.where(np.array(UNITS) == "rad", ANGLE_SCALE_MM, 1.0), N_LEGS)


def gauge_vectors(m: Machine, dofs: int) -> np.ndarray:
    """The exact unobservable directions (k, 54), unit norm in the scaled metric.

    Rotating every platform joint P_G,i about the tool tip (origin of G) leaves the platform where
    it is and only re-labels frame G: the tool tip does not move, the tool axis turns with the
    rotation. So with 3-D measurements rotations about x_G, y_G, z_G are unobservable (k = 3);
    with 5-D (tip + axis) only the spin about z_G = the tool axis is (k = 1).
    """
    axes = np.eye(3)[(2,) if dofs == 5 else (0, 1, 2), :]
    out = np.zeros((len(axes), N_PARAMS))
    for k, w in enumerate(axes):
        v = np.zeros((N_LEGS, PER_LEG))
        v[:, 5:8] = np.cross(w, m.P_G)
        out[k] = v.ravel() / scale()
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    return out
