"""Peak resident memory of a process and its descendants together (the compile's worker).

``os.wait4``'s ``ru_maxrss`` is the peak of the largest *one* process of a tree, not of the
tree: since the compile runs its check and meters in a worker process (tiarapost.worker), a
stage's memory is the sum of the two. :class:`TreeRSS` samples it from /proc while the stage
runs (every :data:`PERIOD_S`; the sum counts pages the processes share, such as the Python
and numpy libraries, once per process: an upper bound).
"""
from __future__ import annotations

import os
import threading

PERIOD_S = 0.05


def _rss_kb(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def _children(pid: int) -> list[int]:
    out = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out += [int(c) for c in f.read().split()]
    except (OSError, ValueError):
        pass
    return out


def tree_rss_kb(pid: int) -> int:
    """The resident memory (KiB) of ``pid`` and every descendant now."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        total += _rss_kb(p)
        todo += _children(p)
    return total


class TreeRSS:
    """Samples :func:`tree_rss_kb` of ``pid`` on a thread until :meth:`stop`; ``peak_mb``."""

    def __init__(self, pid: int):
        self.pid, self.peak_kb = pid, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(PERIOD_S):
            self.peak_kb = max(self.peak_kb, tree_rss_kb(self.pid))

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.peak_kb / 1024.0
