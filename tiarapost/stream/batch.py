"""Re-cutting the interpolator's SampleChunks into the writer's fixed-size MCAP chunks."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..samples import SampleChunk


class Batcher:
    """Re-cuts the incoming SampleChunks into CHUNK_SAMPLES pieces, keeping one sample of
    look-ahead (so a block end on the last sample of a piece is known)."""

    _names = ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")
    _shapes = {"position": 6, "velocity": 6, "acceleration": 6, "jerk": 6, "G": 3, "n": 3,
               "block": None, "line": None}

    def __init__(self):
        self.k0 = 0
        self.next_k = 0
        self.parts: list[dict[str, np.ndarray]] = []
        self.n = 0

    def add(self, c: SampleChunk) -> None:
        if not isinstance(c, SampleChunk):
            raise UsageError(f"write_stream: expected SampleChunk, got {type(c).__name__}")
        n = len(c)
        if int(c.k0) != self.next_k:
            raise UsageError(f"write_stream: SampleChunk k0={c.k0}, expected {self.next_k} "
                             "(chunks must be contiguous and start at sample 0)")
        new = {}
        for name in self._names:
            a = np.asarray(getattr(c, name))
            w = self._shapes[name]
            if a.shape != ((n, w) if w else (n,)):
                raise UsageError(f"write_stream: SampleChunk.{name} has shape {a.shape}, "
                                 f"expected {(n, w) if w else (n,)}")
            new[name] = a
        self.next_k += n
        if n:
            self.parts.append(new)
            self.n += n

    def pending(self) -> int:
        return self.n

    def next_block(self) -> int:
        return int(self.parts[0]["block"][0])

    def take(self, n: int) -> tuple[int, dict[str, np.ndarray]]:
        """The next ``n`` pending samples (pieces are concatenated once, not per add)."""
        if len(self.parts) > 1:
            self.parts = [{k: np.concatenate([p[k] for p in self.parts]) for k in self._names}]
        whole = self.parts[0]
        piece = {k: v[:n] for k, v in whole.items()}
        self.n -= n
        self.parts = [{k: v[n:] for k, v in whole.items()}] if self.n else []
        self.k0 += n
        return self.k0 - n, piece
