"""Jogging: absolute, incremental and continuous moves of all six axes at once (§4.9).

A jog is a short setpoint stream generated here (vectorised) and played by
:func:`~.play.run_stream`, so every watchdog applies. Absolute and incremental moves use a
smooth-step profile ``s(τ) = 3τ² − 2τ³`` shared by all axes, its duration set by the axis
with the farthest to go (peak speed 1.5·Δ/T ≤ ``speed_mm_s``); continuous jogs ramp to
the given velocities, hold them for ``duration_s`` and ramp down. Targets outside the soft
limits are refused before anything moves.
"""
from __future__ import annotations

import numpy as np

from ..samples import SampleChunk
from .config import RuntimeConfig
from .play import RunResult, refused, run_stream
from .servo import ServoCore

JOG_MODES = ("absolute", "incremental", "continuous")
CHUNK = 1000
RAMP_S = 0.2


def _chunks(pos: np.ndarray, T: float):
    vel = np.gradient(pos, T, axis=0) if len(pos) > 1 else np.zeros_like(pos)
    acc = np.gradient(vel, T, axis=0) if len(pos) > 1 else np.zeros_like(pos)
    z3 = np.zeros((len(pos), 3))
    zi = np.zeros(len(pos), np.int32)
    for k in range(0, len(pos), CHUNK):
        s = slice(k, k + CHUNK)
        yield SampleChunk(k, pos[s], vel[s], acc[s], np.zeros_like(pos[s]), zi[s], zi[s],
                          z3[s], z3[s])


def jog_profile(start_mm, mode: str, values, T: float, *, speed_mm_s: float = 10.0,
                duration_s: float = 1.0) -> np.ndarray:
    """Setpoint positions (N, 6) in mm for a jog from ``start_mm`` (6,)."""
    start = np.asarray(start_mm, float)
    vals = np.asarray(values, float)
    if mode == "continuous":
        n_r, n_c = int(round(RAMP_S / T)), int(round(duration_s / T))
        ramp = np.linspace(0.0, 1.0, n_r)
        prof_v = np.concatenate([ramp, np.ones(n_c), ramp[::-1]])
        pos = start + np.cumsum(prof_v)[:, None] * T * vals
        return np.vstack([start, pos])
    target = start + vals if mode == "incremental" else vals
    dist = float(np.max(np.abs(target - start)))
    dur = max(1.5 * dist / speed_mm_s, 10 * T)
    tau = np.linspace(0.0, 1.0, int(round(dur / T)) + 1)
    s = 3 * tau ** 2 - 2 * tau ** 3
    return start + s[:, None] * (target - start)


def _outside_soft_limits(pos: np.ndarray, rc: RuntimeConfig) -> str | None:
    lo, hi = rc.soft_limits_mm()
    end = pos[-1]
    bad = np.flatnonzero((pos.min(axis=0) < lo) | (pos.max(axis=0) > hi))
    if bad.size:
        i = int(bad[0])
        return (f"jog would take axis {i} to {end[i]:.3f} mm, outside its soft limits "
                f"[{lo[i]:.1f}, {hi[i]:.1f}] mm")
    return None


def jog(backend, servo, mode: str, values, config: RuntimeConfig | None = None, *,
        speed_mm_s: float = 10.0, duration_s: float = 1.0, faults=(), logger=None,
        on_core=None) -> RunResult:
    """Jog all six axes (``mode`` in ``JOG_MODES``; ``values`` mm or mm/s, shape (6,)).

    ``on_core(core)`` is called with the :class:`ServoCore` before anything moves (the CLI
    installs its Ctrl-C = E-stop handler there).
    """
    rc = config or RuntimeConfig()
    backend.open()
    counts, _ = backend.read()
    start = np.asarray(counts, float) / servo.counts_per_mm
    pos = jog_profile(start, mode, values, servo.sample_period_s, speed_mm_s=speed_mm_s,
                      duration_s=duration_s)
    why = _outside_soft_limits(pos, rc)
    if why:
        return refused(why)
    core = ServoCore(backend, servo, rc, faults=faults, logger=logger)
    if on_core is not None:
        on_core(core)
    return run_stream(_chunks(pos, servo.sample_period_s), backend, servo, rc, core=core,
                      opened=True)


def approach(core: ServoCore, target_mm, config: RuntimeConfig | None = None, *,
             speed_mm_s: float = 10.0) -> RunResult:
    """From an armed ``core`` (holding, e.g. after homing), move to ``target_mm`` (6,) with an
    absolute jog and stay armed, holding the target (``play --backend stg --approach``)."""
    rc = config or core.rc
    start = np.asarray(core.act, float) / core.cpm
    pos = jog_profile(start, "absolute", target_mm, core.T, speed_mm_s=speed_mm_s)
    why = _outside_soft_limits(pos, rc)
    if why:
        core.finish([float(a) for a in core.act])
        return refused(why)
    return run_stream(_chunks(pos, core.T), core.b, None, rc, core=core, opened=True,
                      armed=True, finish=False)
