"""Resource limits of a compile, checked from the blocks before any work.

:func:`project` gives a lower bound on program time (Σ length / feed over the moves, Σ dwell)
and the sample count and stream size it implies, and refuses — in milliseconds, before the
feasibility check and the interpolation — a program without motion (it would be an empty
stream that ``verify`` rejects) or one whose time passes ``max_duration_s``
(``compile --max-duration``, default 24 h). The interpolators' memory does not grow with
durations (a dwell of years is chunked like any other), so this limit bounds the time and
the disk a compile can take. docs/interpolation.md, "Limits".
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .blocktable import columns
from .errors import InfeasibleError, UsageError

#: default limit on program time (s) a compile accepts: 24 h of motion and dwell (a lower
#: bound from the blocks, checked before any work; ``compile --max-duration`` raises it)
DEFAULT_MAX_DURATION_S = 24 * 3600.0
#: stream bytes per sample for the size projection, the whole file (format 3, measured:
#: 37–43 B on the 1k–100k-block rasters of benchmarks/scale.py, 24–51 B on the examples;
#: docs/stream-format.md, "Sizes")
STREAM_BYTES_PER_SAMPLE = 40.0
#: a block moves when its tool tip travels or its tool axis turns by more than this
_MOTION_EPS = 1e-12


@dataclass(frozen=True)
class Projection:
    """What a compile of the blocks will take at least, known before the work."""

    duration_s: float   # Σ length / feed + Σ dwell (a lower bound on program time)
    samples: int
    bytes: int          # projected stream size

    def to_dict(self) -> dict:
        return {"duration_s": self.duration_s, "samples": self.samples, "bytes": self.bytes}


def block_times_s(blocks) -> np.ndarray:
    """Each block's time (s) by the projection's rule: length / feed (0 without a feed), or
    the dwell (from the blocks' arrays: no Block is made of a BlockTable)."""
    kind, dwell, length, feed = columns(blocks, "kind", "dwell_s", "length_mm", "feed_mm_s")
    return np.where(kind == "dwell", dwell,
                    np.where(feed > 0, length / np.where(feed > 0, feed, 1.0), 0.0))


def project(blocks, sample_period_s: float,
            max_duration_s: float = DEFAULT_MAX_DURATION_S) -> Projection:
    """The :class:`Projection` of ``blocks``, checked against the limits before any work.

    Raises :class:`InfeasibleError` for a program without motion (it would compile to an empty
    stream that ``verify`` rejects) and :class:`UsageError` when the program time passes
    ``max_duration_s`` (the message names the block and line where it does)."""
    if not blocks:
        raise InfeasibleError("the program has no blocks: nothing to compile, nothing written")
    t = block_times_s(blocks)
    kind, length, n0, n1 = columns(blocks, "kind", "length_mm", "start.n", "end.n")
    moves = bool(np.any((kind != "dwell") & ((length > _MOTION_EPS)
                                             | np.any(np.abs(n1 - n0) > _MOTION_EPS, axis=1))))
    if not moves:
        raise InfeasibleError(f"the program has no motion ({len(blocks)} block(s), none moves):"
                              " nothing to compile, nothing written")
    cum = np.cumsum(t)
    total = float(cum[-1])
    if not np.isfinite(total) or total > max_duration_s:
        i = int(np.argmax(~(cum <= max_duration_s)))
        b = blocks[i]
        raise UsageError(
            f"program time at least {total:.4g} s (≈ {total / 3600:.3g} h, "
            f"{total / sample_period_s:.3g} samples, ≈ {_size(total / sample_period_s)}) "
            f"passes the limit of {max_duration_s:g} s at line {b.line} (block {b.index}, "
            f"{b.kind}); raise it with --max-duration S if this is meant")
    n = int(np.ceil(total / sample_period_s))
    return Projection(total, n, int(n * STREAM_BYTES_PER_SAMPLE))


def _size(samples: float) -> str:
    b = samples * STREAM_BYTES_PER_SAMPLE
    return f"{b / 1e9:.3g} GB" if b >= 1e9 else f"{b / 1e6:.3g} MB"
