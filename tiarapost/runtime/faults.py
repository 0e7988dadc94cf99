"""Fault injection for the simulator: ``KIND[:axis=I][:at=SECONDS]``."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import UsageError

KINDS = ("limit", "amp_fault", "limit_flicker", "encoder_glitch", "following_error",
         "deadline", "estop")
#: Watchdog expected to act for each injected fault (None: the run must complete).
EXPECTED_STOP = {"limit": "limit", "amp_fault": "amp_fault", "limit_flicker": None,
                 "encoder_glitch": "following_error", "following_error": "following_error",
                 "deadline": "deadline", "estop": "estop"}
#: An encoder glitch: this many counts are lost at once (a noise burst on the A/B lines).
GLITCH_COUNTS = 3000
#: Flicker: the limit line reads active for 1 cycle out of every FLICKER_PERIOD (§4.6.3).
FLICKER_PERIOD = 5


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault: ``kind`` on ``axis`` from ``at_s`` seconds of run time on."""

    kind: str
    axis: int = 0
    at_s: float = 0.0


def parse_fault(text: str) -> FaultSpec:
    """Parse ``KIND[:axis=I][:at=SECONDS]``; raises :class:`UsageError` on bad input."""
    parts = text.split(":")
    kind = parts[0]
    if kind not in KINDS:
        raise UsageError(f"--fault {text!r}: kind must be one of {', '.join(KINDS)}")
    axis, at = 0, 0.0
    for p in parts[1:]:
        key, _, val = p.partition("=")
        try:
            if key == "axis":
                axis = int(val)
                if not 0 <= axis < 6:
                    raise ValueError
            elif key == "at":
                at = float(val)
                if not (math.isfinite(at) and at >= 0):
                    raise ValueError
            else:
                raise UsageError(f"--fault {text!r}: unknown field {key!r} (axis=, at=)")
        except ValueError:
            raise UsageError(f"--fault {text!r}: bad value for {key}") from None
    return FaultSpec(kind, axis, at)
