"""Work that outgrows one machine: one execution layer (serial or ``dask.distributed``) and the
jobs on it — the 5-axis workspace atlas (:mod:`.atlas`), batch compile/check (:mod:`.batch`)
and the Monte Carlo sweeps (:mod:`.montecarlo`, :mod:`.calibration_mc`). docs/scale-out.md."""
from __future__ import annotations

from .executor import Executor, SerialExecutor, executor_from_args

__all__ = ["Executor", "SerialExecutor", "executor_from_args"]
