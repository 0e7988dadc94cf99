"""Measurement planning: a well-conditioned set of reachable poses (greedy D-optimal design)."""
from __future__ import annotations

import numpy as np

from ..errors import InfeasibleError
from ..kinematics import inverse
from ..machine.model import Machine
from ..workspace import reachable
from . import params as P

# candidate region (mm, frame B) and tilt, inside the thesis' workspace (§3.8)
BOX_MM = ((-450.0, 450.0), (-450.0, 450.0), (1990.0, 2450.0))
MAX_TILT_DEG = 25.0
N_CANDIDATES = 3000
RIDGE = 1e-9            # relative ridge on the information matrix (keeps the gauge finite)


def random_reachable(m: Machine, count: int, rng: np.random.Generator,
                     max_tilt_deg: float = MAX_TILT_DEG) -> tuple[np.ndarray, np.ndarray]:
    """``count`` uniformly random reachable poses (G (count, 3), n (count, 3)) with tilts.

    Positions uniform in ``BOX_MM``; tool axes uniform in the spherical cap of ``max_tilt_deg``
    around +z. Reachable = every slide inside its stroke and every pivot within its limit.
    """
    Gs, ns, have = [], [], 0
    for _ in range(50):                       # rounds of rejection sampling, not poses
        k = max(4 * (count - have), 64)
        lo, hi = np.array(BOX_MM).T
        G = rng.uniform(lo, hi, (k, 3))
        cz = rng.uniform(np.cos(np.radians(max_tilt_deg)), 1.0, k)
        ph = rng.uniform(0.0, 2 * np.pi, k)
        sz = np.sqrt(1 - cz**2)
        n = np.stack([sz * np.cos(ph), sz * np.sin(ph), cz], axis=1)
        ok = reachable(m, G, n)
        Gs.append(G[ok]), ns.append(n[ok])
        have += int(ok.sum())
        if have >= count:
            break
    if have < count:
        raise InfeasibleError(f"found only {have} reachable poses in {BOX_MM}")
    return np.concatenate(Gs)[:count], np.concatenate(ns)[:count]


def d_optimal(H: np.ndarray, count: int) -> np.ndarray:
    """Greedy D-optimal choice of ``count`` rows-blocks of H (C, k, p): indices (count,).

    Each step adds the candidate maximising log det(I + H_c M⁻¹ H_cᵀ), the increase of
    log det M, M = Σ H_jᵀ H_j + ridge·I (matrix-determinant lemma), vectorized over candidates.
    """
    C, k, p = H.shape
    if count > C:
        raise InfeasibleError(f"asked for {count} poses from {C} candidates")
    M = RIDGE * np.einsum("ckp,ckp->", H, H) / C * np.eye(p)
    chosen = np.zeros(C, dtype=bool)
    order = []
    for _ in range(count):                    # one pass per chosen pose
        Minv = np.linalg.inv(M)
        A = H @ Minv
        gain = np.linalg.slogdet(np.eye(k) + A @ np.swapaxes(H, 1, 2))[1]
        gain[chosen] = -np.inf
        j = int(np.argmax(gain))
        chosen[j] = True
        order.append(j)
        M = M + H[j].T @ H[j]
    return np.array(order)


def plan(m: Machine, count: int, rng: np.random.Generator, dofs: int = 5,
         candidates: int = N_CANDIDATES, max_tilt_deg: float = MAX_TILT_DEG):
    """Planned measurement poses: (G (count, 3), n (count, 3), nominal slides (count, 6)).

    Chosen by :func:`d_optimal` on the column-scaled identification Jacobian (``dofs`` 3 or 5).
    """
    G, n = random_reachable(m, max(candidates, count), rng, max_tilt_deg)
    lam = inverse(m, G, n).slides
    H = P.pose_jacobian(m, G, n, lam, dofs=dofs) / P.scale()
    idx = d_optimal(H, count)
    return G[idx], n[idx], lam[idx]
