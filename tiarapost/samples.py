"""The data type between the interpolator and the stream: a chunk of 0.3 ms setpoint samples.

Interpolators yield :class:`SampleChunk` objects in time order; the stream writer writes them as
they come (bounded memory), the reader yields them back, and the runtime consumes them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SampleChunk:
    """``N`` consecutive setpoint samples, starting at sample index ``k0``.

    Sample ``j`` of the chunk is at time ``(k0 + j) * period_ns`` from program start.

    Attributes
    ----------
    k0 : int
        Index of the first sample in the whole stream.
    position, velocity, acceleration, jerk : ndarray, shape (N, 6)
        Slide displacement from home (mm) and its derivatives (mm/s, mm/s², mm/s³), axes 0–5.
    block, line : ndarray of int32, shape (N,)
        Source block index and program line of each sample.
    G, n : ndarray, shape (N, 3)
        Commanded tool-tip position (mm, frame B) and tool axis unit vector.
    """

    k0: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    block: np.ndarray
    line: np.ndarray
    G: np.ndarray
    n: np.ndarray

    def __len__(self) -> int:
        return int(self.position.shape[0])
