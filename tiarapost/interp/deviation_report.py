"""What the deviation meter (:mod:`.deviation`) reports: the maximum FK path deviation over
every sample, where it occurs, and every block's maximum (:class:`PerBlockMax`, one float
array: issue 14)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class PerBlockMax(Sequence):
    """Per-block maxima (mm) kept as one float array (8 B a block, not a list of Python
    floats); an item is a float, or ``None`` for a block without samples (NaN in the array).
    A slice, and ``tolist()``, is a JSON-ready list: the stream's record encodes it a slice at a
    time (issue 14: :meth:`DeviationReport.to_dict` gives one, not a list of B floats)."""

    def __init__(self, values):
        self.array = np.asarray(values, dtype=float)

    def __len__(self) -> int:
        return len(self.array)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return self._list(self.array[i])
        x = float(self.array[i])
        return x if np.isfinite(x) else None

    def tolist(self) -> list:
        return self._list(self.array)

    @staticmethod
    def _list(a: np.ndarray) -> list:
        out = a.astype(object)
        out[~np.isfinite(a)] = None
        return out.tolist()

    def __eq__(self, other):
        if isinstance(other, (list, tuple, PerBlockMax)):
            return len(self) == len(other) and list(self) == list(other)
        return NotImplemented

    __hash__ = None

    def __repr__(self) -> str:
        return f"<PerBlockMax: {len(self)} blocks>"


@dataclass(frozen=True)
class DeviationReport:
    """Tool-tip deviation of emitted setpoints from the programmed path.

    Attributes
    ----------
    max_mm : float
        Largest distance from FK(setpoint) to the programmed polyline (mm) over the samples
        measured.
    at_block, at_line : int
        Block index and program line where it occurs (−1 if there are no samples).
    at_sample : int
        Stream index of that sample (``k0`` of its chunk + position; for an array source, its
        row).
    per_block_max : ndarray (B,)
        Largest deviation of the samples attributed to each input block (NaN if none), in the
        order of the ``blocks`` argument.
    fk_unconverged : int
        Samples whose forward kinematics did not converge (counted, excluded).
    samples : int
        Samples measured.
    newton_samples : int
        Samples whose commanded pose was not an FK solution (residual > ``FK_EXACT_MM``).
    exact_samples : int
        Samples solved exactly by Newton (those whose chord estimate and its bound could reach
        their block's maximum); every other sample is provably below it.
    grid_tip_mm : float
        The most the stream's position grid (the quantisation of the measured slides) can move
        the tool tip along this program (0 when the slides were measured unquantised): part of
        ``max_mm``, on top of the interpolated path's own deviation.
    """

    max_mm: float
    at_block: int
    at_line: int
    at_sample: int
    per_block_max: np.ndarray
    fk_unconverged: int
    samples: int
    newton_samples: int = 0
    exact_samples: int = 0
    grid_tip_mm: float = 0.0

    def to_dict(self, sample_period_s: float | None = None) -> dict:
        """JSON-ready summary (``time_s`` of the sample if ``sample_period_s`` is given)."""
        k = self.at_sample
        out = {"max_mm": float(self.max_mm), "block": int(self.at_block),
               "line": int(self.at_line), "sample": int(k),
               "fk_unconverged": int(self.fk_unconverged), "samples_measured": int(self.samples),
               "fk_newton_samples": int(self.newton_samples),
               "fk_exact_samples": int(self.exact_samples),
               "grid_tip_mm": float(self.grid_tip_mm),
               "per_block_max_mm": PerBlockMax(self.per_block_max)}
        if sample_period_s is not None and k >= 0:
            out["time_s"] = float(k * sample_period_s)
        return out
