"""Monte Carlo of the geometric errors: how far the tool tip strays on a path when every one of
the 54 parameters (thesis §6.2: slide joint, slide axis, platform joint, leg length per leg)
is off by a random amount (issue 17, the sensitivity sweep).

Trial t draws θ ~ N(0, σ) — ``sigma_mm`` for lengths, ``sigma_deg`` for the slide-axis
directions — builds the "true" machine (:func:`tiarapost.calibration.params.apply`), and plays
the path's nominal slide positions on it (FK): the largest |ΔG| and tool-axis error over the
path are the trial's result. Trials are cut into chunks, each seeded by ``(seed, chunk)``
(numpy's ``SeedSequence``), so the results do not depend on the executor or the worker count.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import UsageError

TRIALS_PER_CHUNK = 25


def check_trials(trials) -> None:
    """``--monte-carlo N``: a whole number of trials, at least one (every Monte Carlo spec)."""
    if not (isinstance(trials, int) and trials >= 1):
        raise UsageError(f"--monte-carlo needs a number of trials ≥ 1, got {trials!r}")


@dataclass(frozen=True)
class MonteCarloSpec:
    trials: int
    sigma_mm: float = 0.05
    sigma_deg: float = 0.05
    seed: int = 0

    def __post_init__(self):
        check_trials(self.trials)
        for name in ("sigma_mm", "sigma_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise UsageError(f"--{name.replace('_', '-')} must be ≥ 0, got {v!r}")


@dataclass(frozen=True)
class _Chunk:
    machine: object
    G: np.ndarray
    n: np.ndarray
    spec: MonteCarloSpec
    index: int
    trials: int


def _sigma(spec: MonteCarloSpec) -> np.ndarray:
    from ..calibration import params as P

    per = np.array([math.radians(spec.sigma_deg) if u == "rad" else spec.sigma_mm
                    for u in P.UNITS])
    return np.tile(per, P.N_LEGS)


def run_chunk(chunk: _Chunk) -> np.ndarray:
    """(trials, 3): max |ΔG| mm, max tool-axis error deg, FK converged (1/0) per trial."""
    from ..calibration import params as P
    from ..kinematics import forward, inverse

    m = chunk.machine
    rng = np.random.default_rng([chunk.spec.seed, chunk.index])
    lam = inverse(m, chunk.G, chunk.n).slides
    sig = _sigma(chunk.spec)
    out = np.zeros((chunk.trials, 3))
    for t in range(chunk.trials):
        true = P.apply(m, rng.normal(0.0, 1.0, P.N_PARAMS) * sig)
        fk = forward(true, lam, chunk.G, chunk.n)
        dG = np.linalg.norm(fk.G - chunk.G, axis=1).max()
        cosang = np.clip(np.einsum("ij,ij->i", fk.n, chunk.n), -1.0, 1.0)
        out[t] = (dG, math.degrees(float(np.arccos(cosang).max())), float(fk.converged.all()))
    return out


def monte_carlo(machine, G, n, spec: MonteCarloSpec, executor, progress=None) -> dict:
    """Run the trials on ``executor``; the summary document (every trial's figures too)."""
    chunks = [_Chunk(machine, G, n, spec, i, min(TRIALS_PER_CHUNK, spec.trials - lo))
              for i, lo in enumerate(range(0, spec.trials, TRIALS_PER_CHUNK))]
    res = np.concatenate(list(executor.map(run_chunk, chunks, progress)))
    dG, dn = res[:, 0], res[:, 1]
    return {"trials": spec.trials, "sigma_mm": spec.sigma_mm, "sigma_deg": spec.sigma_deg,
            "seed": spec.seed, "samples": int(len(G)),
            "max_position_error_mm": {"mean": float(dG.mean()),
                                      "p95": float(np.percentile(dG, 95)),
                                      "max": float(dG.max())},
            "max_axis_error_deg": {"mean": float(dn.mean()), "p95": float(np.percentile(dn, 95)),
                                   "max": float(dn.max())},
            "all_converged": bool(res[:, 2].all()),
            "per_trial_position_error_mm": dG.tolist()}
