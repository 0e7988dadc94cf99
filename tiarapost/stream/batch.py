"""Re-cutting the interpolator's SampleChunks into the writer's fixed-size MCAP chunks."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..samples import SampleChunk


def _side_by_side(fields: list[np.ndarray]) -> np.ndarray | None:
    """The (n, 24) view of four (n, 6) float64 arrays that are adjacent columns of one row
    buffer (the interpolators' chunks), or ``None``: copying it is one pass of 24-wide rows
    instead of four of 6."""
    a = fields[0]
    if any(f.dtype != np.float64 or f.strides != a.strides or f.shape != a.shape
           for f in fields) or a.strides[1] != 8:
        return None
    ptr = [f.__array_interface__["data"][0] for f in fields]
    if any(ptr[i + 1] - ptr[i] != 48 for i in range(3)) or a.strides[0] < 24 * 8:
        return None
    return np.lib.stride_tricks.as_strided(a, shape=(a.shape[0], 24), strides=a.strides,
                                           writeable=False)


class Batcher:
    """Re-cuts the incoming SampleChunks into CHUNK_SAMPLES pieces, keeping one sample of
    look-ahead (so a block end on the last sample of a piece is known)."""

    _motion = ("position", "velocity", "acceleration", "jerk")
    _rest = ("block", "line", "G", "n")
    _names = _motion + _rest
    _shapes = {"position": 6, "velocity": 6, "acceleration": 6, "jerk": 6, "G": 3, "n": 3,
               "block": None, "line": None}

    def __init__(self):
        self.k0 = 0
        self.next_k = 0
        self.parts: list[dict[str, np.ndarray]] = []
        self.n = 0
        self._X = np.empty((0, 24))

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
        """The next ``n`` pending samples: ``X`` (n, 24), the four motion fields side by side
        (position, velocity, acceleration, jerk: the writer's layout, filled straight from the
        pieces, one copy, into a buffer reused by the next take), and ``block``, ``line``,
        ``G``, ``n`` (views when one piece holds them)."""
        if self._X.shape[0] < n:
            self._X = np.empty((n, 24))
        X = self._X[:n]                    # reused: valid until the next take
        cols: dict[str, list] = {k: [] for k in self._rest}
        rest, r = [], 0
        for p in self.parts:
            m = p["block"].shape[0]
            use = min(m, n - r)
            if use <= 0:
                rest.append(p)
                continue
            side = _side_by_side([p[f] for f in self._motion])
            if side is not None:           # the interpolator's row buffer: one copy
                X[r:r + use] = side[:use]
            else:
                for i, f in enumerate(self._motion):
                    X[r:r + use, 6 * i:6 * i + 6] = p[f][:use]
            for k in self._rest:
                cols[k].append(p[k][:use])
            if use < m:
                rest.append({k: v[use:] for k, v in p.items()})
            r += use
        piece = {k: v[0] if len(v) == 1 else np.concatenate(v) for k, v in cols.items()}
        piece["X"] = X
        self.parts = rest
        self.n -= n
        self.k0 += n
        return self.k0 - n, piece
