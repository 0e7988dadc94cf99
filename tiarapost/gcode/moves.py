"""The moves that the expanding codes (canned cycles, cutter compensation) hand to the
interpreter's block builder.

A :class:`Move` is one step of the tool tip: a straight rapid or feed move to ``end``
(mm, frame B; the tool axis unchanged), or a dwell. The interpreter turns each into a
:class:`tiarapost.blocks.Block` with the line, feed, blend and tool state of the line.
"""
from __future__ import annotations

from typing import NamedTuple

RAPID, FEED, DWELL = "rapid", "feed", "dwell"


class Move(NamedTuple):
    """One step: ``kind`` ``"rapid"`` | ``"feed"`` | ``"dwell"``; ``end`` (3,) mm frame B
    (for a dwell: the position it dwells at); ``dwell_s`` seconds (dwells only);
    ``spindle`` the spindle state during the step (``"cw"`` | ``"ccw"`` | ``"off"``), or
    ``None`` for the state in force."""

    kind: str
    end: tuple
    dwell_s: float = 0.0
    spindle: str | None = None
