"""Feasibility checker: every block checked along its whole path (docs/feasibility.md).

Public API::

    report = check_program(machine, blocks, options=CheckOptions())
    report.feasible, report.return_code, report.blocks[i].violations, report.to_json()
"""
from __future__ import annotations

from .core import CheckOptions, check_program
from .metrics import PAIRS, Envelope, segment_distance
from .report import BlockReport, Margins, Report, Trace, Violation, Worst

__all__ = ["BlockReport", "CheckOptions", "Envelope", "Margins", "PAIRS", "Report", "Trace",
           "Violation", "Worst", "check_program", "segment_distance"]
