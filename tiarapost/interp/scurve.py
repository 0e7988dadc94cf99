"""The thesis' S-curve timing law (chapter 5, §5.2–§5.4) and the phases of a planned block.

Every block moves all six slides with the same time parameters (§5.3.2):

* ``t_s`` — jerk time (constant ±J phases 1, 3, 5, 7), eq 5.17, capped at ``t_s,peak`` (5.18);
* ``t_l`` — constant-acceleration time (phases 2, 6), eqs 5.19/5.20;
* ``t_a = 2 t_s + t_l`` — acceleration time (5.1); ``t_c = t_m − t_a`` — constant velocity (5.21);
* short moves (``t_a > t_m``): eqs 5.22–5.24.

The per-axis jerk of a velocity change ``Δv_i`` is ``Δv_i / (t_s (t_s + t_l))`` (eq 5.10) and its
acceleration ``Δv_i / (t_s + t_l)`` (eq 5.11). Blended moves find the target velocity with the
convergence loop of §5.4 (eqs 5.27/5.28).

The joint planner (:mod:`.joint_plan`) computes these laws block by block in the C kernel
``_cplan`` (docs/native.md); this module keeps their shared constants and the phase layout of a
planned block (:func:`block_phases`, eqs 5.10, 5.14). The laws written on numpy arrays, as the
thesis prints them, are the tests' oracle (``tests/interp/scurve_laws.py``).
"""
from __future__ import annotations

import numpy as np

#: relative slack when comparing a computed time or velocity with a limit
LIMIT_REL_TOL = 1e-9
#: maximum iterations of the §5.4 convergence loop (steps 2–4)
BLEND_MAX_ITER = 200
#: a §5.4 loop whose position error grows past this has diverged (t_m far too short for t_a)
BLEND_DIVERGED_MM = 1e9
#: phases of one block in the fixed layout of :func:`block_phases`: 1–3 (to ``v_c``), 4 (``t_c``),
#: 5–7 (back to rest, only when the block stops)
PHASES_PER_BLOCK = 7


def jerk_scale(t_s: np.ndarray, t_l: np.ndarray) -> np.ndarray:
    """``1 / (t_s (t_s + t_l))`` elementwise, 0 where that product is not positive (eq 5.10)."""
    d = t_s * (t_s + t_l)
    pos = d > 0.0
    return np.where(pos, 1.0 / np.where(pos, d, 1.0), 0.0)



def block_phases(v_prev: np.ndarray, v_c: np.ndarray, t_s: np.ndarray, t_l: np.ndarray,
                 t_c: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Constant-jerk phases of ``n`` blocks in a fixed layout (Tables 5.2–5.5, phases 5–7).

    Returns ``durations`` (n, 7) s and ``jerk`` (n, 7, A) mm/s³: phases 1–3 (``v_prev → v_c``),
    phase 4 (``t_c``) and, where ``stop``, phases 5–7 (``v_c → 0``, eq 5.14); the phases of a
    block that does not stop have zero length (zero-length phases add nothing when integrated).
    """
    k = jerk_scale(t_s, t_l)[:, None]
    stop = np.asarray(stop, bool)
    zero = np.zeros_like(t_s)
    ts_stop, tl_stop = np.where(stop, t_s, zero), np.where(stop, t_l, zero)
    durs = np.stack([t_s, t_l, t_s, t_c, ts_stop, tl_stop, ts_stop], axis=1)
    jerk = np.zeros((len(t_s), PHASES_PER_BLOCK, v_c.shape[1]))
    jerk[:, 0] = (v_c - v_prev) * k                          # eq 5.10
    jerk[:, 2] = -jerk[:, 0]
    jerk[:, 4] = np.where(stop[:, None], -v_c * k, 0.0)      # eq 5.14
    jerk[:, 6] = -jerk[:, 4]
    return durs, jerk


