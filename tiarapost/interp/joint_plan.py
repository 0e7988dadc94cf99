"""Joint-mode planning of a batch of blocks: §5.2.4–§5.4, block by block, in C.

Each block's plan depends on the slide state (position ``p``, velocity ``v``) the previous block
leaves, so the blocks form a chain, planned in order by the kernel ``_cplan.plan``
(``tiarapost/interp/_cplan.c``, one call a batch, the GIL released): per block the move time
(eq 5.7; in limit mode at least the single move's shortest move time from rest, or
``t_a(max|v_prev|/2)`` from a blended start), the §5.4 convergence loop (eqs 5.27/5.28 with the
S-curve times of eqs 5.17–5.24), the limit-mode stretching of ``t_m`` (times
:data:`DIVERGED_STRETCH` while the loop diverges, times ``max|v_c|/v_peak`` while a slide is too
fast, to ``max(t_a, t_m)`` times :data:`STRETCH_FACTOR` while ``t_a > t_m``; at most
:data:`MAX_STRETCH_ROUNDS` rounds; thesis mode: one round, the short-move rules 5.22–5.24) and
the end state in closed form (eqs 5.12, 5.13, 5.16).

The kernel does Python's float arithmetic operation for operation, in the same order (compiled
without fused multiply-add): ``tests/interp/test_joint_vectorized.py`` keeps the planner on
Python floats as the oracle and compares the plans bit for bit. A block that cannot be planned
raises :class:`~tiarapost.errors.NumericalError` naming it (:data:`FAILURES`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError
from ._native import _cplan
from .base import InterpLimits
from .scurve import BLEND_DIVERGED_MM, BLEND_MAX_ITER, LIMIT_REL_TOL

#: t_m grows by this factor (≥) each time a blended block breaks t_a ≤ t_m (short move)
STRETCH_FACTOR = 1.001
#: t_m grows by this factor when the §5.4 loop diverges (t_m far below t_a)
DIVERGED_STRETCH = 1.5
#: give up stretching a block after this many rounds
MAX_STRETCH_ROUNDS = 200
#: why a block could not be planned: the kernel's failure codes (0: planned)
FAIL_LOOP, FAIL_STRETCH, FAIL_STATE = _cplan.FAIL_LOOP, _cplan.FAIL_STRETCH, _cplan.FAIL_STATE
FAILURES = {FAIL_LOOP: "blended-move loop (§5.4) did not converge below 1 BLU",
            FAIL_STRETCH: "no move time found that keeps the slides within their limits",
            FAIL_STATE: "the slide state at its start is not finite"}


@dataclass(frozen=True)
class BlockArrays:
    """The blocks of one batch (no null blocks), arrays over the B blocks.

    Slide vectors are stored axes first, ``(6, B)`` (the kernel reads them so). ``t_m0_s`` is
    the programmed move time (eq 5.7, or the reorientation rule; 0 for dwells), ``blend_out``
    whether the block blends into the next one (§5.4), ``index``/``line`` label it.
    """

    lam_start: np.ndarray   # (6, B) IK of the start pose, mm from home
    lam_end: np.ndarray     # (6, B) IK of the end pose
    t_m0_s: np.ndarray      # (B,)
    motion: np.ndarray      # (B,) bool: False for dwells
    blend_out: np.ndarray   # (B,) bool
    index: np.ndarray       # (B,) int
    line: np.ndarray        # (B,) int


@dataclass(frozen=True)
class Plan:
    """Per block: slide state at its start, target velocity and time parameters (0 for dwells)."""

    p0: np.ndarray          # (B, 6) mm
    v0: np.ndarray          # (B, 6) mm/s
    v_c: np.ndarray         # (B, 6) mm/s
    t_s: np.ndarray         # (B,) s
    t_l: np.ndarray
    t_c: np.ndarray
    t_m: np.ndarray         # move time after any stretching
    iterations: np.ndarray  # (B,) passes through the §5.4 loop
    p_end: np.ndarray       # (6,) state after the last block
    v_end: np.ndarray


def plan_blocks(blk: BlockArrays, p_start: np.ndarray, v_start: np.ndarray, limits: InterpLimits,
                thesis_short_moves: bool) -> Plan:
    """Plan every block of ``blk`` from the slide state ``(p_start, v_start)`` (see module doc)."""
    n = len(blk.t_m0_s)
    f64 = np.float64
    p0, v0, v_c = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 6))
    times, iters = np.empty((4, n)), np.empty(n, np.int64)
    p_end, v_end = np.empty(6), np.empty(6)
    consts = (LIMIT_REL_TOL, BLEND_MAX_ITER, BLEND_DIVERGED_MM, DIVERGED_STRETCH, STRETCH_FACTOR,
              MAX_STRETCH_ROUNDS)               # read at each call (tests change them)
    k, code, total = _cplan.plan(
        np.ascontiguousarray(blk.lam_start, f64), np.ascontiguousarray(blk.lam_end, f64),
        np.ascontiguousarray(blk.t_m0_s, f64), np.ascontiguousarray(blk.motion, bool),
        np.ascontiguousarray(blk.blend_out, bool), np.ascontiguousarray(p_start, f64),
        np.ascontiguousarray(v_start, f64),
        (limits.jerk_mm_s3, limits.accel_mm_s2, limits.vel_mm_s, limits.blu_mm),
        thesis_short_moves, consts, p0, v0, v_c, times, iters, p_end, v_end)
    if code:
        raise NumericalError(f"block {blk.index[k]} (line {blk.line[k]}): "
                             f"{FAILURES[code]} ({total} iterations)")
    return Plan(p0, v0, v_c, times[0], times[1], times[2], times[3], iters, p_end, v_end)
