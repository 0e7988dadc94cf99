"""The homogeneous-transform chain of thesis §3.3–3.6: design parameters → nominal parameters.

Every function here follows one equation (or one table) of chapter 3; :func:`compute_tables`
returns the intermediate and final vectors under the names of Appendix A (``"A.1"`` … ``"A.23"``)
so tests can compare them with the document. Frames are composed as *poses* (a child frame's
pose in its parent, ``p_parent = T @ p_child``); the thesis writes the inverse matrices, and its
sign conventions for the two rotations differ — see docs/machine-model.md (D2, D3).

Axis ``a`` (0–5) is the thesis' axis ``i = a + 1``; plate ``j = a // 2 + 1``. The even axes
(thesis' odd slides) carry wedge 1; the odd axes carry wedge 2, its mirror image in the plate's
Y–Z plane (§3.4.2). The same pairing holds for the platform wedges (§3.5.2).
"""
from __future__ import annotations

import numpy as np

N_AXES = 6
#: eq 3.13/3.20 divide by 1 + z_z; z_z is kept above −1 + this (a tool pointing straight up)
Z_ANTIPODE_MIN = 1e-9
MIRROR_X = np.diag([-1.0, 1.0, 1.0])
Y_AXIS = np.array([0.0, 1.0, 0.0])


def trans(v) -> np.ndarray:
    """4×4 translation (eqs 3.6, 3.8, 3.14)."""
    T = np.eye(4)
    T[:3, 3] = v
    return T


def rotz_deg(angle_deg: float) -> np.ndarray:
    """4×4 rotation about Z (eqs 3.2, 3.5, 3.21)."""
    a = np.radians(angle_deg)
    T = np.eye(4)
    T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return T


def rotation_from_z(z) -> np.ndarray:
    """3×3 rotation whose third column is the unit vector ``z`` (eqs 3.13, 3.20, 3.25).

    Accepts arrays of shape (..., 3) and returns (..., 3, 3). ``z`` is normalised first: eq 3.12
    divides the cross product by the product of the two norms, which is not a unit vector
    (docs/machine-model.md, D4); the tables were computed with the unit vector.
    """
    z = np.asarray(z, dtype=float)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    zx, zy = z[..., 0], z[..., 1]
    zz = np.maximum(z[..., 2], -1.0 + Z_ANTIPODE_MIN)   # the formula is singular at z = (0, 0, −1)
    k = 1.0 / (1.0 + zz)
    R = np.empty(z.shape[:-1] + (3, 3))
    R[..., 0, 0] = zy * zy * k + zz
    R[..., 0, 1] = -zx * zy * k
    R[..., 0, 2] = zx
    R[..., 1, 0] = -zx * zy * k
    R[..., 1, 1] = zx * zx * k + zz
    R[..., 1, 2] = zy
    R[..., 2, 0] = -zx
    R[..., 2, 1] = -zy
    R[..., 2, 2] = zz
    return R


def _h(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    return T


def _point(T: np.ndarray, p) -> np.ndarray:
    return (T @ np.append(np.asarray(p, float), 1.0))[:3]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _mirror(axis: int) -> np.ndarray:
    """Wedge 1 on even axes, its X-mirror (wedge 2) on odd axes."""
    return MIRROR_X if axis % 2 else np.eye(3)


def compute_tables(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Run the chain on design parameters ``d`` (``"section.key"`` → array, see config.py).

    Returns
    -------
    dict
        ``"A.1"`` … ``"A.23"``: 3-row tables as arrays of shape (6, 3) (one row per axis),
        1-row tables as shape (6,). Plus ``"U"`` (6, 3): slide axis unit vectors.
    """
    R_low, actplth = float(d["frame.R_low"]), float(d["frame.actplth"])
    x_slide, acth = float(d["frame.x_slide"]), float(d["frame.acth"])
    L3, W_off = float(d["frame.L_3"]), float(d["frame.W_off"])
    H_L, H_U = d["frame.H_L"], d["frame.H_U"]
    U = d["frame.slide_axis"] / np.linalg.norm(d["frame.slide_axis"], axis=1, keepdims=True)

    # eq 3.12 (normalised, D4): Z_J of wedge 1 in its wedge frame
    zj1 = _unit(np.cross(d["slide_wedge.vector1"], d["slide_wedge.vector2"]))
    # eq 3.24 (normalised): Z_PJ of platform wedge 1; its Cardan axis 1 along pvector2 − pvector1
    pz1 = _unit(np.cross(d["platform.pvector1"], d["platform.pvector2"]))
    pa1 = _unit(d["platform.pvector2"] - d["platform.pvector1"])

    rows = {k: [] for k in ("A.1", "A.3", "A.5", "A.12", "A.14", "A.16", "A.20")}
    for a in range(N_AXES):
        j = a // 2 + 1
        M = _mirror(a)
        # eq 3.5 (D2): plate j frame pose in B
        T_plate = rotz_deg(-120.0 * j) @ trans([0.0, R_low - actplth, 0.0])
        # eq 3.6: slide frame in the plate frame; thesis (−1)^(i−1) with i = a + 1 (inverse matrix)
        T_slide = T_plate @ trans([-((-1.0) ** a) * x_slide, -acth, 0.0])
        # eq 3.8: wedge frame = slide frame at home (its Z term enters later as F_l_z, eq 3.9)
        T_wedge = T_slide
        # eq 3.10: joint base centre J; eqs 3.13–3.15: joint frame and joint centre
        J_w = M @ d["slide_wedge.joint_base"]
        T_joint = T_wedge @ trans(J_w) @ _h(rotation_from_z(M @ zj1))
        rows["A.1"].append(_point(T_slide, [0, 0, 0]))                     # eq 3.7
        rows["A.3"].append(_point(T_wedge, J_w))                           # eq 3.10
        rows["A.5"].append(_point(T_joint, d["slide_wedge.joint_center"]))  # eq 3.15

        # eqs 3.21–3.22 (D3): platform wedge frame pose in G
        ang = np.radians(d["platform.aplatv"][a])
        pin = [d["platform.R_plat"] * np.sin(ang), d["platform.R_plat"] * np.cos(ang),
               -float(d["platform.L_spi"])]
        T_pw = trans(pin) @ rotz_deg(-d["platform.aplatrot"][a])
        PJ = M @ d["platform.joint_base"]
        T_pj = T_pw @ trans(PJ) @ _h(rotation_from_z(M @ pz1))              # eqs 3.25–3.26
        rows["A.12"].append(_point(T_pw, [0, 0, 0]))                        # eq 3.22
        rows["A.14"].append(_point(T_pw, PJ))                               # eq 3.23
        rows["A.16"].append(_point(T_pj, d["platform.joint_center"]))       # eq 3.26
        rows["A.20"].append(T_pw[:3, :3] @ (M @ pa1))

    t = {k: np.array(v) for k, v in rows.items()}
    t["A.2"] = t["A.3"] - t["A.1"]                                          # eq 3.11
    t["A.4"] = t["A.5"] - t["A.3"]                                          # eq 3.17
    t["A.6"] = np.asarray(H_L, float)
    t["A.7"] = np.zeros((N_AXES, 3))
    t["A.7"][:, 2] = L3 + H_L + W_off                                       # eq 3.9
    t["A.8"] = t["A.5"] + t["A.7"]                                          # eq 3.16
    t["A.9"] = np.asarray(H_U, float)
    t["A.10"] = d["frame.H_frame"] - 2 * L3 - d["frame.T1"] - H_L - H_U     # eq 3.18
    t["A.11"] = t["A.8"] + t["A.10"][:, None] * U                           # eq 3.19
    t["A.13"] = t["A.14"] - t["A.12"]
    t["A.15"] = t["A.16"] - t["A.14"]                                       # eq 3.27
    t["A.17"] = np.asarray(d["legs.Leg_Distance"], float)
    t["A.18"] = np.asarray(d["legs.Leg_Gap"], float)
    t["A.19"] = t["A.17"] + t["A.18"] + 2 * float(d["legs.joint_offset"])   # eq 3.29
    # Table A.21: the slide joint's axis 1 is antiparallel to the platform joint's (D6)
    t["A.21"] = -t["A.20"]
    t["A.22"] = np.degrees(np.arccos(t["A.20"] @ Y_AXIS))                  # angle to Y_G
    t["A.23"] = np.degrees(np.arccos(t["A.21"] @ Y_AXIS))                  # angle to Y_B
    t["U"] = U
    return t
