"""Playback runtime (thesis chapter 4): servo loop, safety chain, simulator and STG-II driver.

Public API::

    run_stream(chunks, backend, servo, config=None, *, faults=(), logger=None,
               expected_samples=None) -> RunResult
    play_file(path, backend_name, machine_path=None, ...) -> RunResult
    home(backend, servo, config=None, ...) -> HomeResult
    jog(backend, servo, mode, values, config=None, ...) -> RunResult
"""
from __future__ import annotations

from .config import RuntimeConfig, TABLE_A10_STROKE_MM
from .faults import FaultSpec, parse_fault
from .play import RunResult, run_stream

__all__ = ["RuntimeConfig", "TABLE_A10_STROKE_MM", "FaultSpec", "parse_fault", "RunResult",
           "run_stream"]
