"""Batched forward kinematics for the deviation meter (:mod:`.deviation`): leg vectors of
many poses at once, a chord-Newton estimate of every sample with a bound on its error, and the
exact Newton for the few samples that need it. Arrays are axis-major (coordinate, sample).
"""
from __future__ import annotations

import numpy as np

#: leg-length residual (mm) of the commanded pose under which it is taken as the FK solution
FK_EXACT_MM = 1e-9
#: undamped Newton steps tried from the commanded pose before the damped solver
FK_NEWTON_ITER = 4
#: the chord-Newton estimate of every sample inverts the leg Jacobian once per this many samples
#: (64: half the inverses, but twice the anchor distance and 1.9x the candidates; measured)
CHORD_GROUP = 32
#: factor on the anchor's ‖J⁻¹‖ for the Jacobians between an estimate and its FK solution
#: (the group moves ≤ 32 × 0.3 ms × 600 mm/s ≈ 6 mm; ‖J⁻¹‖ changes by far less than 2×)
CHORD_JINV_SAFETY = 2.0
#: relative round-off of the chord step's J_a Δ = −f (taken into the bound)
CHORD_ROUND_OFF = 1e-12
#: chord-method steps (the anchor's inverse Jacobian kept) tried on a candidate before Newton
CHORD_NEWTON_ITER = 6
#: leg residual (mm) the chord method goes on to (its steps converge linearly, Newton's
#: quadratically: stopping at FK_EXACT_MM would leave ≈ 1e-9 mm where Newton leaves ≈ 1e-13)
CHORD_NEWTON_MM = 1e-11


def _commanded_rotation(n: np.ndarray) -> list:
    """Eq 3.20's rotation of unit tool axes n (N, 3) as a 3 × 3 nested list of (N,) arrays."""
    from ..machine.chain import Z_ANTIPODE_MIN

    zx, zy = n[:, 0], n[:, 1]
    zz = np.maximum(n[:, 2], -1.0 + Z_ANTIPODE_MIN)
    k = 1.0 / (1.0 + zz)
    return [[zy * zy * k + zz, -zx * zy * k, zx], [-zx * zy * k, zx * zx * k + zz, zy],
            [-zx, -zy, zz]]


def _pose_matrix(G: np.ndarray, n: np.ndarray, slides: np.ndarray, width: int) -> np.ndarray:
    """X (19, width ≥ N): per sample G (3), eq 3.20's R(n) row-major (9), the slides λ (6) and 1;
    columns past N copy the last sample."""
    N = len(G)
    X = np.empty((19, width))
    X[:3, :N] = G.T
    _set_rotation(X, _commanded_rotation(n), N)
    X[12:18, :N] = slides.T
    X[18] = 1.0
    X[:18, N:] = X[:18, N - 1:N]
    return X


def _set_rotation(X: np.ndarray, R: list, N: int) -> None:
    for a in range(3):
        for b in range(3):
            X[3 + 3 * a + b, :N] = R[a][b]


def _rotation(X: np.ndarray) -> list:
    return [[X[3 + 3 * a + b] for b in range(3)] for a in range(3)]


def _leg_lengths(machine, X):
    """Leg vectors d = G + R·P_G,i − F_l,i − λ_i U_i (3, 6, N) and lengths (6, N) of the poses
    and slides stacked in X (19, N): G (3), R row-major (9), λ (6), 1. In place, no BLAS (its
    threads stall on a loaded machine: mean 17× the best time measured)."""
    P, U, F = machine.P_G, machine.U, machine.F_l
    d = np.empty((3, 6, X.shape[1]))
    lam = X[12:18]
    for a in range(3):
        o = d[a]
        np.multiply(X[3 + 3 * a][None], P[:, 0:1], out=o)
        o += X[4 + 3 * a][None] * P[:, 1:2]
        o += X[5 + 3 * a][None] * P[:, 2:3]
        o += X[a][None] - F[:, a:a + 1]
        o -= lam * U[:, a:a + 1]
    return d, np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])


def leg_residual_mm(machine, slides: np.ndarray, G: np.ndarray, n: np.ndarray) -> np.ndarray:
    """max_i | |P_i(G, n) − S_i(λ)| − L_i | (N,): how far the pose (G, n) with eq 3.20's
    orientation is from being the forward kinematics of ``slides``. ``n`` must be unit vectors
    (a non-unit n only makes the residual larger)."""
    ln = _leg_lengths(machine, _pose_matrix(G, n, slides, len(G)))[1]
    return np.max(np.abs(ln - machine.L[:, None]), axis=0)


def _rotate(R: list, w: np.ndarray) -> list:
    """exp([w]) · R for rotation vectors w (3, N) and R a 3 × 3 nested list of (N,) arrays."""
    wx, wy, wz = w[0], w[1], w[2]
    th2 = wx * wx + wy * wy + wz * wz
    th = np.sqrt(th2)
    small = th < 1e-4
    s = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / np.where(small, 1.0, th))
    c = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    E = [[1 - c * (wy * wy + wz * wz), -s * wz + c * wx * wy, s * wy + c * wx * wz],
         [s * wz + c * wx * wy, 1 - c * (wx * wx + wz * wz), -s * wx + c * wy * wz],
         [-s * wy + c * wx * wz, s * wx + c * wy * wz, 1 - c * (wx * wx + wy * wy)]]
    return [[E[a][0] * R[0][b] + E[a][1] * R[1][b] + E[a][2] * R[2][b] for b in range(3)]
            for a in range(3)]


def _solve_from(machine, slides, G, n, w, step_of, iterations, target_mm=FK_EXACT_MM):
    """Iterate ``x ← x + step_of(active, f)`` on eq 6.2 from the pose (G, exp([w]) R(n)) until
    every residual is ≤ ``target_mm`` or ``iterations`` steps are taken: the tool tip (N, 3)
    and the final leg residual (N,). A sample stops at its first iterate within ``target_mm``
    (so a sample's result does not depend on the others in its batch).
    ``step_of(i, d, ln, f)`` gives the steps (6, len(i)) of the samples ``i`` from their leg
    vectors d (3, 6, ·), lengths ln and residuals f (6, ·)."""
    N = len(G)
    X = _pose_matrix(G, n, slides, N)
    if w is not None:
        _set_rotation(X, _rotate(_rotation(X), w), N)
    L = machine.L[:, None]
    res = np.full(N, np.inf)
    act = np.arange(N)
    Xa = X
    for it in range(iterations + 1):
        d, ln = _leg_lengths(machine, Xa)
        f = ln - L
        r = np.max(np.abs(f), axis=0)
        res[act] = r
        go = np.flatnonzero(~(r <= target_mm))
        if it == iterations or not go.size:
            break
        if go.size < len(act):
            act, Xa, d, ln, f = act[go], Xa[:, go], d[:, :, go], ln[:, go], f[:, go]
        step = step_of(act, Xa, d, ln, f)
        if step is None:
            break
        Xa[:3] += step[:3]
        Xa[3:12] = _rows(_rotate(_rotation(Xa), step[3:]))
        X[:, act] = Xa
    return X[:3].T.copy(), res


def _rows(R: list) -> np.ndarray:
    return np.array([R[a][b] for a in range(3) for b in range(3)])


def newton_tip(machine, slides, G, n, w=None):
    """Undamped Newton on eq 6.2 from the commanded pose, up to ``FK_NEWTON_ITER`` steps
    (each sample stops once its residual is ≤ ``FK_EXACT_MM``): the tool tip (N, 3) and the
    final leg residual (N,). Unknowns G and R (R ← exp([δω]) R), each step one batched 6 × 6
    solve (the meter solves only the few samples that can hold a maximum,
    :meth:`DeviationMeter._add`, and those first by :func:`chord_newton`). Samples left above
    ``FK_EXACT_MM`` go to the damped :func:`kinematics.forward`. ``w`` (3, N), if given,
    rotates the start: R = exp([w]) R(n) (a chord step's rotation)."""
    P_G = machine.P_G

    def step_of(act, X, d, ln, f):
        J = _jacobian_rows(P_G, X[3:12], d, ln)
        J[~np.isfinite(J).all(axis=(1, 2))] = np.eye(6)        # NaN samples stay unconverged
        try:
            return -np.linalg.solve(J, f.T[:, :, None])[:, :, 0].T          # (unknown, N)
        except np.linalg.LinAlgError:
            return None

    return _solve_from(machine, slides, G, n, w, step_of, FK_NEWTON_ITER)


def chord_newton(machine, slides, G, n, w, Minv):
    """The chord method from a chord estimate (tip G (N, 3), rotation w (3, N)): Newton steps
    with the inverse Jacobian ``Minv`` (N, 6, 6) of the estimate's anchor
    (:func:`chord_estimate`) kept, no 6 × 6 solve per step. Its contraction per step is
    ‖J_a⁻¹ (J − J_a)‖, the ≈ 1e-3 of the chord bound's δu: from the estimate's µm, two or
    three steps reach ``FK_EXACT_MM``. It goes on to ``CHORD_NEWTON_MM`` (Newton's quadratic
    steps end far below ``FK_EXACT_MM``; so do these, the same solution to ≈ 1e-12 mm), up to
    ``CHORD_NEWTON_ITER`` steps; those left above ``FK_EXACT_MM`` go to :func:`newton_tip`.
    Returns the tip (N, 3) and the final leg residual (N,)."""

    def step_of(act, X, d, ln, f):
        return -np.einsum("nij,jn->in", Minv[act], f)

    return _solve_from(machine, slides, G, n, w, step_of, CHORD_NEWTON_ITER, CHORD_NEWTON_MM)


def chord_estimate(machine, slides, G, n, with_rotation: bool = False):
    """One chord-Newton step for every sample, its error bound and the commanded pose's
    residual: tip estimate (3, N), bound (N,) on |FK tip − estimate| (mm; NaN where none is
    known), max leg residual of the commanded pose (N,).

    The leg Jacobian J = [u_i, r_i × u_i] (u_i the unit leg vector, r_i = R·P_G,i) of the
    commanded pose x is inverted once per group of ``CHORD_GROUP`` samples, at its middle sample
    (the anchor a: the farthest sample of the group is half as far from it as from the group's
    first, and the bound below, linear in that distance, half as large: on a joint-mode raster
    0.56× the candidates of an anchor at the group's start), and used for the samples of the
    group: x̂ = x − J_a⁻¹ f(x), step Δ = (ΔG, Δω). Then, per leg,

        f_i(x̂) = (J_x − J_a)_i Δ + q_i,   |q_i| ≤ (|ΔG| + |Δω| p)² / (2 |d_i|) + |Δω|² p / 2

    (p = max |P_G,i|; the first term is the norm's curvature, ``0 ≤ |d+e| − |d| − u·e ≤
    |e|²/2|d|``, the second the rotation's), and with e = |δG| + ‖δR‖_F p + |δλ|_∞ the change
    of any leg vector from the anchor to the sample, |δu_i| ≤ 2e / (|d_i| − e),
    |δ(r × u)_i| ≤ ‖δR‖_F p + p |δu_i|. So |f(x̂)|₂ ≤ √6 (|δu| |ΔG| + |δ(r×u)| |Δω| + |q|)
    without evaluating the legs again, and since f(x*) = 0 at the FK solution x*,
    |tip error| ≤ ‖(J̄⁻¹)_tip‖₂ |f(x̂)|₂ ≤ ``CHORD_JINV_SAFETY`` · ‖(J_a⁻¹)_tip‖_F · |f(x̂)|₂.
    ``with_rotation``: also the step's rotation w (3, N), x̂'s R = exp([w]) R(n), and the
    anchors' inverse Jacobians (N / ``CHORD_GROUP``, 6, 6) (sample i's: ``i // CHORD_GROUP``;
    None where an anchor is singular) for :func:`chord_newton`."""
    N = len(G)
    K = CHORD_GROUP
    nA = -(-N // K)
    W = nA * K
    P_G, U, F = machine.P_G, machine.U, machine.F_l
    # axis-major inputs padded to whole groups (the padding repeats the last sample)
    Gt = np.empty((3, W))
    Gt[:, :N] = G.T
    lam = np.empty((6, W))
    lam[:, :N] = slides.T
    Gt[:, N:], lam[:, N:] = Gt[:, N - 1:N], lam[:, N - 1:N]
    fixed_axis = bool(np.all(n == n[:1]))         # a 3-axis stretch: one rotation, δR = 0
    if fixed_axis:
        R1 = np.array(_commanded_rotation(n[:1]))[:, :, 0]         # (3, 3)
        RP = P_G @ R1.T - F                                        # (leg, 3): R·P_G,i − F_l,i
        Rn = None
    else:
        Rn = np.empty((9, W))
        _set_rows(Rn, _commanded_rotation(n), N)
        Rn[:, N:] = Rn[:, N - 1:N]
    d = np.empty((3, 6, W))
    tmp = np.empty((6, W))
    for a in range(3):
        o = d[a]
        if fixed_axis:
            np.add(Gt[a][None], RP[:, a:a + 1], out=o)
        else:
            np.multiply(Rn[3 * a][None], P_G[:, 0:1], out=o)
            for b in (1, 2):
                np.multiply(Rn[3 * a + b][None], P_G[:, b:b + 1], out=tmp)
                o += tmp
            o += Gt[a][None]
            o -= F[:, a:a + 1]
        np.multiply(lam, U[:, a:a + 1], out=tmp)
        o -= tmp
    ln = np.empty((6, W))                       # in place: no 200 kB temporaries a chunk
    np.multiply(d[0], d[0], out=ln)
    for a in (1, 2):
        np.multiply(d[a], d[a], out=tmp)
        ln += tmp
    np.sqrt(ln, out=ln)
    f = np.subtract(ln, machine.L[:, None])                     # (leg, N padded)
    f_max = np.abs(f, out=tmp).max(axis=0)
    res0 = f_max[:N]
    A = slice(K // 2, None, K)                  # the anchor: each group's middle sample
    Ra = (np.broadcast_to(R1.reshape(9, 1), (9, nA)) if fixed_axis else Rn[:, A])
    Ja = _jacobian_rows(P_G, Ra, d[:, :, A], ln[:, A])              # (anchor, leg, unknown)
    bad = ~np.isfinite(Ja).all(axis=(1, 2))
    Ja[bad] = np.eye(6)
    try:
        Minv = np.linalg.inv(Ja)                                # (anchor, unknown, leg)
    except np.linalg.LinAlgError:                               # a singular anchor: no bound
        return ((G.T, np.full(N, np.nan), res0)
                + ((np.zeros((3, N)), None) if with_rotation else ()))
    kappa = CHORD_JINV_SAFETY * np.sqrt(np.einsum("gij,gij->g", Minv[:, :3], Minv[:, :3]))
    kappa[bad] = np.nan
    step = Minv @ f.reshape(6, nA, K).transpose(1, 0, 2)        # −(Δ) (anchor, unknown, K)
    # the bound of the docstring, per sample (scalars: the worst leg)
    p = float(np.max(np.linalg.norm(P_G, axis=1)))
    g3 = tmp[:3].reshape(3, nA, K)
    np.subtract(Gt.reshape(3, nA, K), Gt.reshape(3, nA, K)[:, :, A], out=g3)
    np.multiply(g3, g3, out=g3)
    e = np.sqrt(g3.sum(axis=0)).reshape(W)                      # |δG|
    lg = tmp.reshape(6, nA, K)
    np.subtract(lam.reshape(6, nA, K), lam.reshape(6, nA, K)[:, :, A], out=lg)
    e += np.abs(lg, out=lg).max(axis=0).reshape(W)              # |δλ|_∞
    if fixed_axis:
        dR = 0.0
    else:
        dRv = (Rn.reshape(9, nA, K) - Rn.reshape(9, nA, K)[:, :, A]).reshape(9, W)
        dR = p * np.sqrt(np.einsum("in,in->n", dRv, dRv))         # ≥ ‖δR‖_F p
        e += dR
    dmin = np.min(ln, axis=0)
    du = 2.0 * e / (dmin - e)
    s2 = np.square(step)
    sG = np.sqrt(s2[:, :3].sum(axis=1)).reshape(W)
    sw = np.sqrt(s2[:, 3:].sum(axis=1)).reshape(W)
    q = sG + sw * p
    q *= q
    q /= 2.0 * dmin
    q += 0.5 * p * sw * sw
    f_est = du * sG
    f_est += (dR + p * du) * sw
    f_est += q
    f_est += CHORD_ROUND_OFF * f_max
    f_est *= np.sqrt(6.0)
    f_est *= np.repeat(kappa, K)
    bound = np.where(dmin > e, f_est, np.nan)[:N]
    est = np.subtract(Gt.reshape(3, nA, K), step[:, :3].transpose(1, 0, 2)).reshape(3, W)[:, :N]
    if with_rotation:   # and the step's rotation (3, N): R̂ = exp([w]) R, and the anchors' J⁻¹
        w = np.negative(step[:, 3:].transpose(1, 0, 2)).reshape(3, W)[:, :N]
        return est, bound, res0, w, Minv
    return est, bound, res0


def _set_rows(X: np.ndarray, R: list, N: int) -> None:
    """Rows of X (9, ≥ N) ← a 3 × 3 nested list of (N,) arrays, row-major."""
    for a in range(3):
        for b in range(3):
            X[3 * a + b, :N] = R[a][b]


def _jacobian_rows(P_G: np.ndarray, R9: np.ndarray, d: np.ndarray, ln: np.ndarray) -> np.ndarray:
    """Leg-residual Jacobian (M, leg, unknown) of poses with rotations' rows R9 (9, M)
    (row-major), leg vectors d (3, 6, M) and lengths ln (6, M): rows [u_i, r_i × u_i],
    u_i = d_i / |d_i|, r_i = R·P_G,i; unknowns δG and δω (R ← exp([δω]) R)."""
    u = d / ln
    r = [R9[3 * a][None] * P_G[:, 0:1] + R9[3 * a + 1][None] * P_G[:, 1:2]
         + R9[3 * a + 2][None] * P_G[:, 2:3] for a in range(3)]           # (leg, M) each
    J = np.empty((d.shape[2], 6, 6))
    Jt = J.transpose(2, 1, 0)                                             # (unknown, leg, M)
    Jt[:3] = u
    Jt[3] = r[1] * u[2] - r[2] * u[1]
    Jt[4] = r[2] * u[0] - r[0] * u[2]
    Jt[5] = r[0] * u[1] - r[1] * u[0]
    return J
