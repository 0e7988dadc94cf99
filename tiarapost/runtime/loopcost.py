"""The loop-body cost of every servo cycle, in bounded memory: a histogram.

A program runs for hours: 11 h at 0.3 ms is 132M cycles, and a cost kept per cycle (8 B in a
typed array) would hold 1.1 GB by the end. The costs are counted instead in ``COST_BINS`` bins
of ``COST_BIN_NS`` (10 ns: the resolution the report rounds to), 0 to 1 ms; a cycle slower
than that (a deadline long missed) is kept exactly in ``slow_ns``, a short list. The servo
loop increments the histogram itself (``hist[dt // COST_BIN_NS] += 1``, ≈ 0.1 µs, no object
made); :meth:`LoopCosts.percentiles_us` gives numpy's linear-interpolated percentiles over the
bin midpoints, within half a bin of the exact ones.
"""
from __future__ import annotations

from array import array

COST_BIN_NS = 10
COST_BINS = 100_000                  # 0 … 1 ms


class LoopCosts:
    """Histogram of loop-body costs (ns). ``hist``: counts per ``COST_BIN_NS`` bin (an
    ``array('q')`` of ``COST_BINS``); ``slow_ns``: the costs of ``COST_BINS × COST_BIN_NS`` ns
    and more, as they are."""

    __slots__ = ("hist", "slow_ns")

    def __init__(self):
        self.hist = array("q", bytes(8 * COST_BINS))
        self.slow_ns: list[int] = []

    def add(self, dt_ns: int) -> None:
        """Count one cycle (the servo loop does the same inline)."""
        b = dt_ns // COST_BIN_NS
        if b < COST_BINS:
            self.hist[b] += 1
        else:
            self.slow_ns.append(dt_ns)

    def count(self) -> int:
        import numpy as np

        return int(np.frombuffer(self.hist, np.int64).sum()) + len(self.slow_ns)

    def percentiles_us(self, qs=(50, 99)) -> list[float] | None:
        """The ``qs`` percentiles (µs) of the counted costs, None when there are none."""
        import numpy as np       # not at import: the servo loop's modules start without it

        h = np.frombuffer(self.hist, np.int64)
        cum = np.cumsum(h)
        binned = int(cum[-1])
        slow = np.sort(np.asarray(self.slow_ns, float))
        n = binned + len(slow)
        if n == 0:
            return None

        def at(rank: int) -> float:          # the rank-th smallest cost (ns), bin midpoints
            if rank < binned:
                return (int(np.searchsorted(cum, rank, side="right")) + 0.5) * COST_BIN_NS
            return float(slow[rank - binned])

        out = []
        for q in qs:
            r = q / 100.0 * (n - 1)
            lo = int(r)
            hi = min(lo + 1, n - 1)
            f = r - lo
            out.append((at(lo) * (1.0 - f) + at(hi) * f) * 1e-3)
        return out
