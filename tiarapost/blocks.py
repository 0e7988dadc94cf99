"""The data type between the G-code front end and everything downstream: a 5-DOF block.

A :class:`Block` is one straight move of the tool-tip G (machine frame B, mm) with the tool axis
unit vector n interpolated from ``start_n`` to ``end_n``. Arcs reach downstream already linearised
into blocks of kind ``"arc"``. A dwell (G4) is a zero-length block of kind ``"dwell"``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

KINDS = ("rapid", "linear", "arc", "dwell")
BLENDS = ("exact", "blended")


@dataclass(frozen=True)
class Pose:
    """Tool-tip position ``G`` (3,) in mm in frame B and unit tool axis ``n`` (3,)."""

    G: tuple[float, float, float]
    n: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.G, dtype=float), np.asarray(self.n, dtype=float)


@dataclass(frozen=True)
class Block:
    """One linear 5-DOF move.

    Attributes
    ----------
    index : int
        Position in the program's block list (0-based).
    line, column : int
        1-based source location of the word that produced the block.
    kind : str
        ``"rapid"`` | ``"linear"`` | ``"arc"`` (a chord of a linearised arc) | ``"dwell"``.
    start, end : Pose
        Start and end pose. For a dwell, ``start == end``.
    feed_mm_s : float
        Programmed tool-tip feed, mm/s (rapids: the machine's rapid feed; dwell: 0).
    blend : str
        ``"exact"`` (G61, thesis single move §5.3) or ``"blended"`` (G64, §5.4).
    tolerance_mm : float
        G64 P path tolerance (0 = as close as possible / not given).
    dwell_s : float
        Dwell time in seconds (only for kind ``"dwell"``).
    spindle : str
        ``"off"`` | ``"cw"`` | ``"ccw"``; ``spindle_rpm`` the S value in force.
    tool : int
        Tool number in force (M6 / M61).
    tool_length_mm : float
        Tool length offset in force (G43/G43.1/G43.2; 0 = G49). ``start``/``end`` are then the
        controlled point, the programmed tip minus ``tool_length_mm``·n (docs/gcode.md, Tools).
    coolant : str
        ``"off"`` | ``"mist"`` (M7) | ``"flood"`` (M8) | ``"mist+flood"`` (recorded only).
    css_m_min : float
        Constant surface speed of G96, m/min (0 = G97, ``spindle_rpm`` in force).
    overrides : str
        The override switches enabled (M48–M53), space-separated from ``"feed spindle
        feed_hold adaptive"``; recorded only (overrides are fixed at 100 % offline).
    """

    index: int
    line: int
    column: int
    kind: str
    start: Pose
    end: Pose
    feed_mm_s: float
    blend: str = "exact"
    tolerance_mm: float = 0.0
    dwell_s: float = 0.0
    spindle: str = "off"
    spindle_rpm: float = 0.0
    tool: int = 0
    tool_length_mm: float = 0.0
    coolant: str = "off"
    css_m_min: float = 0.0
    overrides: str = "feed spindle feed_hold"
    stop: str | None = field(default=None)
    """Program stop after this block: ``None`` | ``"M0"`` | ``"M1"`` | ``"M2"`` | ``"M30"``."""

    @property
    def length_mm(self) -> float:
        d = np.subtract(self.end.G, self.start.G)
        return float(np.sqrt(d @ d))
