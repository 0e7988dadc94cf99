"""Monte Carlo of the calibration: how well does a measurement plan identify the machine (issue 17,
the calibration sweep)?

The plan — ``poses`` D-optimal measurement poses (:func:`tiarapost.calibration.plan.plan`) — and
``VALIDATION_POSES`` other reachable poses are drawn once from ``seed``. Trial t (its own random
stream, ``default_rng([seed, t])``) makes a "true" machine off the nominal one at the Table 6.1
magnitudes on every leg (:func:`~tiarapost.calibration.measure.perturbed_machine`), simulates the
laser-tracker measurements of the plan with Gaussian noise ``noise_mm``
(:func:`~tiarapost.calibration.measure.simulate`), identifies the 54 parameters from them
(:func:`~tiarapost.calibration.identify.identify`) and records

* the tool-tip and tool-axis errors left on the validation poses when the calibrated model
  commands the true machine (:func:`~tiarapost.calibration.identify.pose_errors`), and the
  nominal model's errors for comparison;
* the identified parameter errors θ̂ − θ, projected off the unobservable (gauge) directions (as
  the thesis' identification can only fix them at the reference values), and the largest
  |θ̂ − θ| / σ̂ over the identifiable parameters;
* σ̂ and the Gauss–Newton iterations.

A trial whose simulation or identification fails numerically is counted, not fatal. Each trial
depends only on (seed, t): the results are the same on every executor and worker count.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError, UsageError
from .montecarlo import check_trials

TRIALS_PER_CHUNK = 4
VALIDATION_POSES = 200
#: per-trial figures, in column order (then the 54 gauge-projected parameter errors)
FIGURES = ("tip_max_mm", "tip_rms_mm", "axis_max_deg", "nominal_tip_max_mm", "sigma0_mm",
           "max_abs_z", "iterations", "ok")


@dataclass(frozen=True)
class CalibrationMCSpec:
    trials: int
    poses: int = 50
    noise_mm: float = 0.01
    dofs: int = 5
    seed: int = 0

    def __post_init__(self):
        check_trials(self.trials)
        if not (isinstance(self.poses, int) and self.poses >= 12):
            raise UsageError(f"--poses must be at least 12, got {self.poses!r}")
        if not (math.isfinite(self.noise_mm) and self.noise_mm >= 0):
            raise UsageError(f"--noise-mm must be ≥ 0, got {self.noise_mm!r}")
        if self.dofs not in (3, 5):
            raise UsageError(f"--dofs must be 3 or 5, got {self.dofs!r}")


@dataclass(frozen=True)
class _Chunk:
    machine: object
    spec: CalibrationMCSpec
    plan: tuple            # (G, n, slides) of the measurement poses
    validation: tuple      # (G, n)
    first: int
    trials: int


def run_chunk(chunk: _Chunk) -> np.ndarray:
    """(trials, len(FIGURES) + 54): each trial's figures, then its parameter errors."""
    from threadpoolctl import threadpool_limits

    out = np.full((chunk.trials, len(FIGURES) + 54), np.nan)
    # the identification's least squares go through BLAS, which on several threads sums in
    # another order (results differ by ~1e-9 relative): one thread, as Dask's workers run it,
    # so a trial gives the same bits in this process and on any worker
    with threadpool_limits(limits=1, user_api="blas"):
        for k in range(chunk.trials):
            out[k] = _trial(chunk, chunk.first + k)
    return out


def _trial(chunk: _Chunk, t: int) -> np.ndarray:
    from ..calibration import measure
    from ..calibration import params as P
    from ..calibration.identify import identify, pose_errors

    m, spec = chunk.machine, chunk.spec
    rng = np.random.default_rng([spec.seed, t])
    (G, n, lam), (Gv, nv) = chunk.plan, chunk.validation
    theta = measure.perturbation(rng)
    truth = P.apply(m, theta)
    row = np.full(len(FIGURES) + P.N_PARAMS, np.nan)
    try:
        meas = measure.simulate(m, truth, G, n, spec.noise_mm, rng, slides=lam,
                                axis=spec.dofs == 5)
        cal = identify(m, meas)
    except NumericalError:
        row[FIGURES.index("ok")] = 0.0
        return row
    after, before = pose_errors(cal.machine, truth, Gv, nv), pose_errors(m, truth, Gv, nv)
    sc = P.scale()
    err = (cal.theta - theta) * sc
    err = (err - cal.null_space.T @ (cal.null_space @ err)) / sc
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.abs(cal.theta - theta)[cal.identifiable] / cal.sigma[cal.identifiable]
    row[:len(FIGURES)] = (after["max_mm"], after["rms_mm"], math.degrees(after["max_axis_rad"]),
                          before["max_mm"], cal.sigma0_mm, float(z.max()) if z.size else 0.0,
                          cal.iterations, float(after["converged"] and before["converged"]))
    row[len(FIGURES):] = err
    return row


def _stats(v: np.ndarray) -> dict:
    v = v[np.isfinite(v)]
    if not v.size:
        return {"mean": None, "p95": None, "max": None}
    return {"mean": float(v.mean()), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def calibration_monte_carlo(machine, spec: CalibrationMCSpec, executor, progress=None) -> dict:
    """Run the trials on ``executor``; the summary document (every trial's tool-tip error too)."""
    from ..calibration import params as P
    from ..calibration import plan as PL

    rng = np.random.default_rng(spec.seed)
    plan = PL.plan(machine, spec.poses, rng, dofs=spec.dofs)
    validation = PL.random_reachable(machine, VALIDATION_POSES, rng)
    chunks = [_Chunk(machine, spec, plan, validation, lo, min(TRIALS_PER_CHUNK, spec.trials - lo))
              for lo in range(0, spec.trials, TRIALS_PER_CHUNK)]
    res = np.concatenate(list(executor.map(run_chunk, chunks, progress)))
    fig = {name: res[:, k] for k, name in enumerate(FIGURES)}
    ok = fig["ok"] == 1.0
    err = res[ok, len(FIGURES):]
    units = np.tile(P.UNITS, P.N_LEGS)
    rms = np.sqrt(np.mean(err ** 2, axis=0)) if ok.any() else np.full(P.N_PARAMS, np.nan)
    groups = {}
    for g, ix in P.GROUPS.items():
        cols = [leg * P.PER_LEG + i for leg in range(P.N_LEGS) for i in ix]
        unit = "mrad" if units[cols[0]] == "rad" else "mm"
        f = 1e3 if unit == "mrad" else 1.0
        groups[g] = {"unit": unit, "rms": float(np.sqrt(np.mean(rms[cols] ** 2)) * f)
                     if ok.any() else None}
    return {"trials": spec.trials, "poses": spec.poses, "noise_mm": spec.noise_mm,
            "dofs": spec.dofs, "seed": spec.seed, "validation_poses": VALIDATION_POSES,
            "failed": int((~ok).sum()),
            "tool_tip_error_mm": {"max": _stats(fig["tip_max_mm"][ok]),
                                  "rms": _stats(fig["tip_rms_mm"][ok])},
            "tool_axis_error_deg": _stats(fig["axis_max_deg"][ok]),
            "nominal_tool_tip_error_mm": _stats(fig["nominal_tip_max_mm"][ok]),
            "sigma0_mm": _stats(fig["sigma0_mm"][ok]),
            "max_abs_z": _stats(fig["max_abs_z"][ok]),
            "iterations": _stats(fig["iterations"][ok]),
            "parameter_error_rms": groups,
            "per_parameter_error_rms": dict(zip(P.names(), rms.tolist())),
            "per_trial_tool_tip_max_mm": fig["tip_max_mm"].tolist()}


def table(doc: dict) -> str:
    """The summary as a text table."""
    lines = [f"{doc['trials']} trials: a machine off by the Table 6.1 errors, {doc['poses']} "
             f"planned {doc['dofs']}-D measurements with noise σ = {doc['noise_mm']:g} mm, "
             f"identified, then checked on {doc['validation_poses']} other poses"
             + (f" ({doc['failed']} failed)" if doc["failed"] else ""),
             f"  {'':38} {'mean':>10} {'95 %':>10} {'worst':>10}"]
    rows = [("tool-tip error after, max (mm)", doc["tool_tip_error_mm"]["max"]),
            ("tool-tip error after, RMS (mm)", doc["tool_tip_error_mm"]["rms"]),
            ("tool-axis error after, max (°)", doc["tool_axis_error_deg"]),
            ("tool-tip error uncalibrated, max (mm)", doc["nominal_tool_tip_error_mm"]),
            ("residual σ̂ (mm)", doc["sigma0_mm"]),
            ("largest |θ̂ − θ| / σ (identifiable)", doc["max_abs_z"])]
    for label, s in rows:
        vals = ["—" if s[k] is None else f"{s[k]:.4g}" for k in ("mean", "p95", "max")]
        lines.append(f"  {label:38} {vals[0]:>10} {vals[1]:>10} {vals[2]:>10}")
    lines.append("  parameter errors (RMS over trials and legs, gauge fixed): " + ", ".join(
        f"{g} {v['rms']:.3g} {v['unit']}" for g, v in doc["parameter_error_rms"].items()
        if v["rms"] is not None))
    return "\n".join(lines)
