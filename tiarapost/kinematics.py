"""Vectorized kinematics of the Tiara hexapod: inverse (eq 3.33), pivot angles (eqs 3.34–3.37),
Jacobian, forward (eq 6.2, damped Newton).

Poses are arrays: ``G`` (N, 3) tool-tip positions in frame B (mm) and ``n`` (N, 3) unit tool axes;
slides are (N, 6) displacements λ from home (mm). A single pose (3,) is accepted and treated as
N = 1. Nothing here loops over poses in Python.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .machine.chain import Z_ANTIPODE_MIN, rotation_from_z
from .machine.model import Machine

# reason codes of IKResult.reason (per pose and axis)
OK, NO_ROOT, BELOW_HOME, BEYOND_STROKE = 0, 1, 2, 3
REASONS = {OK: "ok", NO_ROOT: "unreachable", BELOW_HOME: "below_home", BEYOND_STROKE: "stroke"}

FK_TOL_MM = 1e-10          # leg-length residual at which Newton stops
FK_MAX_ITER = 60
FK_MAX_HALVINGS = 12       # backtracking steps of the damped Newton update
FK_CONVERGED_MM = 1e3 * FK_TOL_MM   # residual at which a stopped iteration counts as converged


def _unit(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis, free of overflow and underflow (each vector is first
    divided by its largest component, so 1e300 or 1e-300 norms do not become inf or 0).
    Zero vectors stay zero; non-finite ones become NaN."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # per component, not reductions over the trailing axis of 3 (3× faster, the same sums)
        s = np.maximum(np.maximum(np.abs(v[..., 0]), np.abs(v[..., 1])), np.abs(v[..., 2]))
        w = v / np.where(s > 0, s, 1.0)[..., None]
        nw = _dot(w, w)
        np.sqrt(nw, out=nw)
        return w / np.where(nw > 0, nw, 1.0)[..., None]


def _poses(G, n=None):
    G = np.atleast_2d(np.asarray(G, dtype=float))
    if n is None:
        n = np.broadcast_to([0.0, 0.0, 1.0], G.shape)
    n = np.atleast_2d(np.asarray(n, dtype=float))
    G, n = np.broadcast_arrays(G, n)
    return G, _unit(n)


def platform_rotation(n) -> np.ndarray:
    """Rotation ^B R_G of the platform for tool axes ``n`` (N, 3) → (N, 3, 3) (eq 3.20)."""
    return rotation_from_z(np.atleast_2d(np.asarray(n, dtype=float)))


def _rotate(R: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Per-axis vectors V (6, 3) rotated by each R (N, 3, 3) → (N, 6, 3) (batched matmul)."""
    return V @ np.swapaxes(R, -1, -2)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products along the trailing axis of 3, per component (a reduction over a trailing
    axis of 3 is slow; the same sum, ((a₀b₀ + a₁b₁) + a₂b₂))."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def platform_joints(m: Machine, G, n) -> np.ndarray:
    """Platform joint centres P_i in B (eq 3.28): (N, 6, 3)."""
    G, n = _poses(G, n)
    R = platform_rotation(n)
    return G[:, None, :] + _rotate(R, m.P_G)


@dataclass(frozen=True)
class IKResult:
    """Inverse kinematics of N poses.

    Attributes
    ----------
    slides : ndarray (N, 6)
        λ_i, mm from home. Where there is no real root, the value closest to one (the vertex of
        eq 3.33); never NaN (0 for a non-finite pose, whose ``by_mm`` is inf).
    reason : ndarray of int8 (N, 6)
        ``OK``, ``NO_ROOT``, ``BELOW_HOME`` or ``BEYOND_STROKE`` (names in ``REASONS``).
    by_mm : ndarray (N, 6)
        How far the axis is from feasible: leg too short to reach (no root), mm below home, or mm
        beyond the stroke; 0 where feasible.
    margin_mm : ndarray (N, 6)
        Distance to the nearer stroke end (negative when violated).
    """

    slides: np.ndarray
    reason: np.ndarray
    by_mm: np.ndarray
    margin_mm: np.ndarray

    @property
    def feasible(self) -> np.ndarray:
        """(N,) True where all six axes have a root inside their stroke."""
        return np.all(self.reason == OK, axis=1)


def _fp(m: Machine, G: np.ndarray, n: np.ndarray):
    """FP = G + R(n)·P_G − F_l per axis and pose, as three (6, N) coordinate arrays, with
    eq 3.20's rotation written out (no (N, 3, 3) temporaries). ``n`` must be unit vectors."""
    zx, zy = n[:, 0], n[:, 1]
    zz = np.maximum(n[:, 2], -1.0 + Z_ANTIPODE_MIN)
    k = 1.0 / (1.0 + zz)
    r00, r01, r11 = zy * zy * k + zz, -zx * zy * k, zx * zx * k + zz
    P, F = m.P_G.T[:, :, None], m.F_l.T[:, :, None]              # (3, 6, 1) each
    # x = G_x + r00 P_x + r01 P_y + zx P_z − F_x (left to right, as written), y and z alike,
    # in place: one (6, N) temporary instead of one per operation
    t = np.empty((6, len(zx)))
    out = []
    for g, terms, f in ((G[:, 0], ((r00, 0), (r01, 1), (zx, 2)), F[0]),
                        (G[:, 1], ((r01, 0), (r11, 1), (zy, 2)), F[1])):
        c = np.multiply(terms[0][0], P[terms[0][1]])
        c += g
        for r, i in terms[1:]:
            c += np.multiply(r, P[i], out=t)
        c -= f
        out.append(c)
    z = np.multiply(zx, P[0])
    np.subtract(G[:, 2], z, out=z)
    z -= np.multiply(zy, P[1], out=t)
    z += np.multiply(zz, P[2], out=t)
    z -= F[2]
    return out[0], out[1], z


def _eq_3_33(m: Machine, G: np.ndarray, n: np.ndarray):
    """Coefficients of eq 3.33 per pose and axis: b = U·FP and c = |FP|² − L², each (N, 6).

    The hot path of cartesian interpolation. Computed axis-major, (6, N), so numpy's inner
    loops run over the poses (1.5× faster than (N, 6)), and returned as (N, 6) views.
    ``n`` must be unit vectors.
    """
    x, y, z = _fp(m, G, n)
    U = m.U.T[:, :, None]
    b = x * U[0] + y * U[1] + z * U[2]
    c = x * x + y * y + z * z - (m.L ** 2)[:, None]
    return b.T, c.T


def inverse_slides(m: Machine, G: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Slide displacements (N, 6) for poses G, n (N, 3), unit n: eq 3.33's smaller root.

    The fast path of :func:`inverse` without diagnostics (where there is no real root the
    vertex of the parabola is returned, as in ``inverse``).
    """
    x, y, z = _fp(m, G, n)              # as _eq_3_33, in place (the same arithmetic)
    U = m.U.T[:, :, None]
    b = x * U[0]
    t = y * U[1]
    b += t
    b += np.multiply(z, U[2], out=t)
    x *= x
    y *= y
    z *= z
    x += y
    x += z
    x -= (m.L ** 2)[:, None]                     # c = |FP|² − L²
    disc = np.multiply(b, b, out=y)
    disc -= x
    np.maximum(disc, 0.0, out=disc)
    np.sqrt(disc, out=disc)
    b -= disc
    return b.T


def inverse(m: Machine, G, n=None) -> IKResult:
    """Slide displacements for tool poses (eq 3.33): smaller root, checked against [0, stroke].

    λ² − 2 (U·FP) λ + |FP|² − L² = 0 with FP = P_i − F_li. The larger root puts the slide joint
    beyond the platform joint along U (an inverted leg) and is never used.
    """
    G, n = _poses(G, n)
    with np.errstate(invalid="ignore", over="ignore"):
        x, y, z = _fp(m, G, n)
        U = m.U.T[:, :, None]
        b = x * U[0] + y * U[1] + z * U[2]                  # U·FP
        # distance from P to the slide line, overflow-free (hypot), and eq 3.33's
        # discriminant b² − c = L² − perp² without the cancellation of b² − |FP|²
        perp = np.hypot(np.hypot(x - b * U[0], y - b * U[1]), z - b * U[2])
        b, perp = b.T, perp.T
        valid = np.isfinite(b) & np.isfinite(perp)          # NaN/inf poses: unreachable
        root = valid & (perp <= m.L)
        disc = (m.L - perp) * (m.L + perp)
        lam = np.where(root, b - np.sqrt(np.where(root, disc, 0.0)), np.where(valid, b, 0.0))
    reason = np.zeros(lam.shape, dtype=np.int8)
    by = np.zeros(lam.shape)
    # no real root: the leg is too short by (distance from P to the slide line) − L
    reason[~root] = NO_ROOT
    by[~root] = np.where(valid, perp - m.L, np.inf)[~root]
    below = root & (lam < 0)
    beyond = root & (lam > m.stroke)
    reason[below], by[below] = BELOW_HOME, -lam[below]
    reason[beyond], by[beyond] = BEYOND_STROKE, (lam - m.stroke)[beyond]
    margin = np.minimum(lam, m.stroke - lam)
    margin = np.where(root, margin, -by)
    return IKResult(slides=lam, reason=reason, by_mm=by, margin_mm=margin)


def slide_joints(m: Machine, slides) -> np.ndarray:
    """Slide joint centres S_i = F_li + λ_i U_i (eq 3.30): (N, 6, 3)."""
    lam = np.atleast_2d(np.asarray(slides, dtype=float))
    return m.F_l + lam[:, :, None] * m.U


@dataclass(frozen=True)
class Legs:
    """The legs of N poses, computed once for the pivots, the Jacobian and the strut
    clearances: platform rotation ``R`` (N, 3, 3), ``r = R·P_G`` and the platform joints
    ``P = G + r``, the slide joints ``S``, the leg vectors ``SP = P − S`` and their unit
    vectors ``u`` (each (N, 6, 3))."""

    R: np.ndarray
    r: np.ndarray
    P: np.ndarray
    S: np.ndarray
    SP: np.ndarray
    u: np.ndarray


def legs(m: Machine, G, n, slides) -> Legs:
    """:class:`Legs` of poses ``G``, ``n`` at slide displacements ``slides`` (N, 6)."""
    with np.errstate(over="ignore", invalid="ignore"):   # far-off poses: NaN, never a warning
        G, n = _poses(G, n)
        R = platform_rotation(n)
        r = _rotate(R, m.P_G)
        P = G[:, None, :] + r
        S = slide_joints(m, slides)
        SP = P - S
        return Legs(R, r, P, S, SP, _unit(SP))


def pivot_angles(m: Machine, G, n, slides) -> np.ndarray:
    """Platform Cardan pivot angles (eqs 3.34–3.37), degrees, (N, 6, 2).

    ``[..., 0]`` is the rotation about Cardan axis 1: the angle between the joint vector and the
    leg's projection normal to axis 1, measured from the joint's neutral direction, i.e.
    180° − angle1 of eq 3.36 (the joint vector points from the platform toward the slides, S→P
    the other way). ``[..., 1]`` is angle2 of eq 3.37, the leg's tilt out of that plane.
    """
    return leg_pivot_angles(m, legs(m, G, n, slides))


def leg_pivot_angles(m: Machine, lg: Legs) -> np.ndarray:
    """:func:`pivot_angles` of the legs ``lg``."""
    with np.errstate(over="ignore", invalid="ignore"):   # far-off poses: NaN, never a warning
        a1 = _rotate(lg.R, m.axis1_G)                                   # cardan_axis1 in B
        jv = _rotate(lg.R, m.joint_vector_G)
        a2 = np.cross(lg.SP, a1)                                        # eq 3.34
        normal = np.cross(a1, a2)                                       # eq 3.35
        nu, ju = _unit(normal), _unit(jv)
        ang1 = np.degrees(np.arccos(np.clip(_dot(ju, nu), -1, 1)))     # eq 3.36
        ang2 = np.degrees(np.arccos(np.clip(_dot(lg.u, nu), -1, 1)))   # eq 3.37
    return np.stack([180.0 - ang1, ang2], axis=-1)


def _legs(m: Machine, G, R, lam):
    r = _rotate(R, m.P_G)
    d = G[:, None, :] + r - slide_joints(m, lam)
    with np.errstate(over="ignore"):
        return r, _unit(d), np.linalg.norm(d, axis=-1)


def jacobian(m: Machine, G, n, slides) -> np.ndarray:
    """Inverse Jacobian (N, 6, 6): λ̇ = J · [v; ω] for the platform twist (v mm/s, ω rad/s, in B).

    From d/dt |P_i − S_i| = 0: λ̇_i = (u_i·v + (r_i × u_i)·ω) / (u_i·U_i), u_i the unit leg vector
    S→P and r_i = R·P_G,i. A leg normal to its slide (u·U = 0, e.g. the vertex of eq 3.33 for
    an unreachable pose) has an infinite row: the slide would have to move infinitely fast.
    """
    return leg_jacobian(m, legs(m, G, n, slides))


def leg_jacobian(m: Machine, lg: Legs) -> np.ndarray:
    """:func:`jacobian` of the legs ``lg``."""
    J = np.concatenate([lg.u, np.cross(lg.r, lg.u)], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return J / _dot(lg.u, m.U)[..., None]


def conditioning(m: Machine, J: np.ndarray) -> np.ndarray:
    """Reciprocal condition number σ_min/σ_max of J (N,) with rotations scaled by R_plat.

    0 at a singularity, 1 for an isotropic pose; compared with ``limits.singularity_min_rcond``.
    A J with a non-finite or all-zero entry set (an unreachable pose, see :func:`jacobian`)
    is singular: 0. Each J is divided by its largest entry first (σ_min/σ_max does not change),
    so the SVD never sees overflowing values.
    """
    scale = np.r_[np.ones(3), np.full(3, 1.0 / float(m.config.design["platform.R_plat"]))]
    Js = np.asarray(J, dtype=float) * scale
    flat = Js.reshape(Js.shape[:-2] + (-1,))
    top = np.max(np.abs(flat), axis=-1)
    good = np.all(np.isfinite(flat), axis=-1) & (top > 0)
    out = np.zeros(Js.shape[:-2])
    if good.any():
        # σ² are the eigenvalues of JᵀJ (symmetric 6 × 6): eigvalsh is ≈ 2× faster than the
        # SVD, and σ_min² carries an absolute error ≈ eps·σ_max², so the ratio is good to
        # ≈ eps / rcond (3e-12 seen; rcond is compared with thresholds of order 1e-3)
        every = bool(good.all())
        Jg = (Js if every else Js[good]) / (top if every else top[good])[..., None, None]
        lam = np.linalg.eigvalsh(np.swapaxes(Jg, -1, -2) @ Jg)
        rc = np.sqrt(np.maximum(lam[..., 0], 0.0) / lam[..., -1])
        if every:
            return rc
        out[good] = rc
    return out


def rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrices exp([w]×) for rotation vectors w (..., 3) → (..., 3, 3)."""
    th = np.linalg.norm(w, axis=-1)
    k = w / np.where(th > 0, th, 1.0)[..., None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    s, c = np.sin(th)[..., None, None], np.cos(th)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


@dataclass(frozen=True)
class FKResult:
    """Forward kinematics of N slide vectors.

    Attributes
    ----------
    G, n : ndarray (N, 3)
        Tool tip (mm, B) and tool axis.
    spin_deg : ndarray (N,)
        Rotation about n relative to eq 3.20's orientation (0 for poses from inverse kinematics).
    iterations : ndarray of int (N,)
    residual_mm : ndarray (N,)
        max_i | |P_i − S_i| − L_i | at the solution.
    converged : ndarray of bool (N,)
    """

    G: np.ndarray
    n: np.ndarray
    spin_deg: np.ndarray
    iterations: np.ndarray
    residual_mm: np.ndarray
    converged: np.ndarray


def forward(m: Machine, slides, guess_G=None, guess_n=None) -> FKResult:
    """Platform pose from slide displacements by damped Newton–Raphson on the six leg lengths.

    Unknowns: G and the platform rotation R (updated multiplicatively, R ← exp([δω]) R, so no
    parametrisation singularity). Residual f_i = |G + R P_G,i − S_i| − L_i (eq 6.2); its Jacobian
    rows are [u_i, r_i × u_i]. A step is halved until the residual norm decreases (damping).
    ``guess_*`` default to the machine's start pose; pass the previous sample's pose as a warm start
    along a path.
    """
    lam = np.atleast_2d(np.asarray(slides, dtype=float))
    N = lam.shape[0]
    G0 = m.program.start_G if guess_G is None else guess_G
    n0 = m.program.start_n if guess_n is None else guess_n
    G, n = _poses(np.broadcast_to(G0, (N, 3)), np.broadcast_to(n0, (N, 3)))
    G = G.copy()
    R = platform_rotation(n)
    _, u, length = _legs(m, G, R, lam)
    f = length - m.L
    fn = np.max(np.abs(f), axis=1)
    iters = np.zeros(N, dtype=int)
    active = fn > FK_TOL_MM
    for _ in range(FK_MAX_ITER):
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        Ga, Ra, la, fa = G[idx], R[idx], lam[idx], f[idx]
        r, ua, _ = _legs(m, Ga, Ra, la)
        J = np.concatenate([ua, np.cross(r, ua)], axis=-1)
        try:
            step = np.linalg.solve(J, -fa[..., None])[..., 0]
        except np.linalg.LinAlgError:   # an exactly singular pose in the batch
            step = (np.linalg.pinv(J) @ -fa[..., None])[..., 0]
        t = np.ones(len(idx))
        best = np.max(np.abs(fa), axis=1)
        todo = np.ones(len(idx), dtype=bool)
        Gn, Rn, fnew = Ga.copy(), Ra.copy(), fa.copy()
        for _h in range(FK_MAX_HALVINGS):
            Gt = Ga + t[:, None] * step[:, :3]
            Rt = rodrigues(t[:, None] * step[:, 3:]) @ Ra
            _, _, lt = _legs(m, Gt, Rt, la)
            ft = lt - m.L
            ok = todo & (np.max(np.abs(ft), axis=1) < best)
            Gn[ok], Rn[ok], fnew[ok] = Gt[ok], Rt[ok], ft[ok]
            todo &= ~ok
            if not todo.any():
                break
            t = np.where(todo, 0.5 * t, t)
        # no decrease after all halvings: stop iterating that pose
        stalled = idx[todo]
        G[idx], R[idx], f[idx] = Gn, Rn, fnew
        iters[idx] += 1
        active[idx] = np.max(np.abs(fnew), axis=1) > FK_TOL_MM
        active[stalled] = False
    res = np.max(np.abs(f), axis=1)
    n = R[:, :, 2]
    M = np.swapaxes(platform_rotation(n), -1, -2) @ R               # = Rz(spin)
    spin = np.degrees(np.arctan2(M[:, 1, 0], M[:, 0, 0]))
    return FKResult(G=G, n=n, spin_deg=spin, iterations=iters, residual_mm=res,
                    converged=res <= FK_CONVERGED_MM)
