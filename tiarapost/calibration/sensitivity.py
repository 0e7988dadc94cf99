"""Error-source analysis (thesis §6.6, Table 6.1) with a converging forward kinematics, and the
full linearised error map (Jacobian of the tool pose w.r.t. all 54 geometric parameters).

The thesis' method (§6.6.2–6.6.3): the nominal machine commands the slides for a path (inverse
kinematics); a machine whose parameters are off by one error source executes them (forward
kinematics, eq 6.2); the pose error is actual − programmed. The seven cases of Table 6.1 perturb
one leg ("slide 1", leg index 1 by default; the thesis numbers axes 0–5).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import forward, inverse
from ..machine.model import Machine
from . import params as P
from .measure import TABLE61_JOINT_MM, TABLE61_LEG_MM, TABLE61_SLIDE_DEG

# The rectangle of Fig. 5.14 (§5.6.2). The figure's coordinates are not in the thesis text; this is
# our reconstruction: 10 linear blocks — the start block from the XY origin to corner (100, 100),
# then each edge of a 200 × 200 mm square in two halves, so "the second and third blocks" run along
# −Y as the text says, and back to the origin — at the z of the §5.6/§6.5 test paths (2064 mm),
# n = +z throughout. Pass a program to analyse another path.
RECT_Z_MM = 2064.0
#: the origin, then the rectangle of examples/rectangle_blended.ngc (10 blocks of 100 mm, the
#: 2nd and 3rd along −Y as §5.6.2 says); tests/calibration ties the two together
RECT_CORNERS_XY_MM = ((0, 0), (150, 100), (150, 0), (150, -100), (50, -100), (-50, -100),
                      (-150, -100), (-150, 0), (-150, 100), (-50, 100), (50, 100), (150, 100))
SAMPLES_PER_BLOCK = 25
TABLE61_LEG = 1
ERROR_NAMES = ("G_x", "G_y", "G_z", "n_x", "n_y", "n_z")

# Table 6.1 of the thesis (max errors; G in mm; signs as printed), for comparison
THESIS_TABLE61 = {
    1: (1, 1, 1, -6e-4, -6e-2, 1e-5), 2: (2, 1, 20, -8e-3, 6e-3, 1e-5),
    3: (10, 5, 140, 0.03, -0.02, 1e-5), 4: (1, 2, 3, -8e-4, 4e-4, 1e-5),
    5: (7, 2.5, 80, 0.02, -0.015, 2e-5), 6: (40, 350, 420, 0.75, 0.25, 1e-5),
    7: (6, 4, 80, 0.025, -0.017, 2e-5),
}
CASES = {
    1: "nominal parameters",
    2: f"slide joint home F_l of leg {{leg}}: +{TABLE61_JOINT_MM} mm in x, y and z",
    3: f"platform joint P_G of leg {{leg}}: +{TABLE61_JOINT_MM} mm in x, y and z",
    4: f"leg length L of leg {{leg}}: +{TABLE61_LEG_MM} mm",
    5: f"slide axis U of leg {{leg}}: {90 - TABLE61_SLIDE_DEG:g}° to the X axis (tilt {TABLE61_SLIDE_DEG:g}° toward +x)",
    6: f"slide axis U of leg {{leg}}: {90 - TABLE61_SLIDE_DEG:g}° to the Y axis (tilt {TABLE61_SLIDE_DEG:g}° toward +y)",
    7: f"slide axis U of leg {{leg}}: {90 - TABLE61_SLIDE_DEG:g}° to both the X and the Y axis",
}
SOURCE_OF_CASE = {2: "slide_joint", 3: "platform_joint", 4: "leg_length", 5: "slide_axis",
                  6: "slide_axis", 7: "slide_axis"}


def rectangle_path(samples_per_block: int = SAMPLES_PER_BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """The Fig. 5.14 rectangle sampled along its blocks: G (N, 3), n (N, 3)."""
    c = np.asarray(RECT_CORNERS_XY_MM, dtype=float)
    s = np.linspace(0.0, 1.0, samples_per_block)[None, :, None]
    xy = (c[:-1, None, :] * (1 - s) + c[1:, None, :] * s).reshape(-1, 2)
    G = np.column_stack([xy, np.full(len(xy), RECT_Z_MM)])
    return G, np.tile([0.0, 0.0, 1.0], (len(G), 1))


def program_path(path, m: Machine, samples_per_block: int = SAMPLES_PER_BLOCK):
    """Poses sampled along the moves of a program (G-code or thesis CSV): G (N, 3), n (N, 3)."""
    from ..gcode import GcodeSettings, load_program

    prog = load_program(path, GcodeSettings.from_machine(m.config))
    moves = [b for b in prog.blocks if b.kind != "dwell"]
    if not moves:
        from ..errors import UsageError

        raise UsageError(f"{path}: no moves")
    s = np.linspace(0.0, 1.0, samples_per_block)[None, :, None]
    G0 = np.array([b.start.G for b in moves])[:, None, :]
    G1 = np.array([b.end.G for b in moves])[:, None, :]
    n0 = np.array([b.start.n for b in moves])[:, None, :]
    n1 = np.array([b.end.n for b in moves])[:, None, :]
    G = (G0 * (1 - s) + G1 * s).reshape(-1, 3)
    n = (n0 * (1 - s) + n1 * s).reshape(-1, 3)
    return G, n / np.linalg.norm(n, axis=1, keepdims=True)


def case_machine(m: Machine, case: int, leg: int = TABLE61_LEG) -> Machine:
    """The machine of Table 6.1 case 1–7 (one leg perturbed)."""
    if case == 1:
        return m
    if case in (2, 3):
        attr = "F_l" if case == 2 else "P_G"
        a = getattr(m, attr).copy()
        a[leg] += TABLE61_JOINT_MM
        return m.with_params(**{attr: a})
    if case == 4:
        L = m.L.copy()
        L[leg] += TABLE61_LEG_MM
        return m.with_params(L=L)
    c = np.cos(np.radians(90.0 - TABLE61_SLIDE_DEG))   # direction cosine to the X / Y axis
    u = {5: (c, 0.0), 6: (0.0, c), 7: (c, c)}[case]
    U = m.U.copy()
    U[leg] = [u[0], u[1], np.sqrt(1.0 - u[0] ** 2 - u[1] ** 2)]
    return m.with_params(U=U)


@dataclass(frozen=True)
class CaseResult:
    """Max |actual − programmed| over the path for one Table 6.1 case.

    max_abs : (6,) G_x, G_y, G_z (mm), n_x, n_y, n_z; max_position_mm: max |ΔG|;
    max_spin_deg: largest platform spin about n; all_legs_max_position_mm (6,): the same case
    applied to each leg in turn; converged: FK converged at every sample.
    """

    case: int
    description: str
    max_abs: np.ndarray
    max_position_mm: float
    max_spin_deg: float
    all_legs_max_position_mm: np.ndarray
    converged: bool


def _case_errors(m_true: Machine, lam, G, n):
    fk = forward(m_true, lam, G, n)
    err = np.abs(np.concatenate([fk.G - G, fk.n - n], axis=1)).max(axis=0)
    return err, float(np.linalg.norm(fk.G - G, axis=1).max()), float(np.abs(fk.spin_deg).max()), \
        bool(fk.converged.all())


def table61(m: Machine, G, n, leg: int = TABLE61_LEG) -> list[CaseResult]:
    """Our Table 6.1: the seven cases on the path (G, n) commanded by the nominal machine."""
    lam = inverse(m, G, n).slides
    out = []
    for case in CASES:
        err, pmax, spin, conv = _case_errors(case_machine(m, case, leg), lam, G, n)
        per_leg = np.array([_case_errors(case_machine(m, case, i), lam, G, n)[1] for i in range(6)])
        out.append(CaseResult(case, CASES[case].format(leg=leg), err, pmax, spin, per_leg, conv))
    return out


def ranking(results: list[CaseResult]) -> list[tuple[str, float]]:
    """Error sources ordered worst first by the max tool-tip error of their cases (all legs)."""
    worst: dict[str, float] = {}
    for r in results:
        src = SOURCE_OF_CASE.get(r.case)
        if src:
            worst[src] = max(worst.get(src, 0.0), float(r.all_legs_max_position_mm.max()))
    return sorted(worst.items(), key=lambda kv: -kv[1])


def error_map(m: Machine, G, n, dofs: int = 5) -> dict:
    """The linearised error map over poses (G, n).

    Returns
    -------
    dict with ``jacobian`` (N, k, 54) tool-pose error per parameter error; ``gain`` (54,) the RMS
    tool-tip error over the poses per unit parameter error (mm/mm, mm/rad);
    ``singular_values`` (54,) of the stacked column-scaled Jacobian (largest first); ``rank``;
    ``null_space`` (r, 54) the unobservable directions (scaled metric); ``weakest`` (3, 54) the
    three best-observable-but-weakest directions; ``gauge_residual`` how far the analytic
    gauge vectors (:func:`~.params.gauge_vectors`) are from the numerical null space.
    """
    from .identify import RANK_RTOL

    J = P.pose_jacobian(m, G, n, dofs=dofs)
    gain = np.sqrt(np.mean(np.sum(J[:, :3, :] ** 2, axis=1), axis=0))
    Hs = J.reshape(-1, P.N_PARAMS) / P.scale()
    _, s, Vt = np.linalg.svd(Hs, full_matrices=False)
    keep = s > RANK_RTOL * s[0]
    null = Vt[~keep]
    B = P.gauge_vectors(m, dofs)
    gres = float(np.linalg.norm(B - (B @ null.T) @ null)) if len(null) else float("inf")
    return {"jacobian": J, "gain": gain, "singular_values": s, "rank": int(keep.sum()),
            "null_space": null, "weakest": Vt[keep][-3:][::-1], "condition": float(s[0] / s[keep][-1]),
            "gauge_residual": gres}


def describe(v: np.ndarray, top: int = 6) -> list[tuple[str, float]]:
    """The largest components of a parameter direction (scaled metric): [(name, weight)]."""
    idx = np.argsort(-np.abs(v))[:top]
    nm = P.names()
    return [(nm[i], float(v[i])) for i in idx]
