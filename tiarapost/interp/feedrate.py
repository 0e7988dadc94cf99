"""Achieved against programmed feed, both modes: the tool-tip speed of every sample measured as
the samples stream past (bounded memory), per-block feed ratios, and the warning that a program
runs slow.

*Feed-move time* is the time of the samples attributed to feed moves (``linear`` and ``arc``
blocks that move the tool tip; rapids, dwells and pure reorientations are not feed moves). The
tool-tip speed of sample ``k`` is ``|G_k − G_{k−1}| / T_s`` of the commanded tool tip, compared
with the programmed feed of the sample's block. A program **runs slow** when the speed is below
:data:`SLOW_FEED_RATIO` (80 %) of the programmed feed over more than :data:`SLOW_TIME_FRACTION`
(10 %) of its feed-move time: every program slows down where it starts, stops and turns sharp
corners, which on real tool paths is a few per cent of the time; more than 10 % means a user
should look (docs/interpolation_cartesian.md §3).
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from ..blocks import Block
from ..samples import SampleChunk

#: a sample is slow below this fraction of its block's programmed feed
SLOW_FEED_RATIO = 0.80
#: a program runs slow when its slow samples are more than this fraction of the feed-move time
SLOW_TIME_FRACTION = 0.10
#: a sample is at full feed at or above this fraction of the programmed feed
FULL_FEED_RATIO = 0.95
#: blocks shorter than this (tool-tip length, mm) are not feed moves (pure reorientations)
MIN_FEED_MOVE_MM = 1e-9
#: blocks named in the slow warning (those that lose the most time)
WARN_BLOCKS = 3
FEED_KINDS = ("linear", "arc")


class FeedMeter:
    """Streaming tool-tip speed statistics: :meth:`add_chunk` every chunk in order, then
    :meth:`stats`. Memory: a few arrays per block."""

    def __init__(self, blocks: Iterable[Block], sample_period_s: float):
        blocks = blocks if isinstance(blocks, Sequence) else list(blocks)  # a BlockTable stays packed
        self.T = float(sample_period_s)
        self.B = len(blocks)
        self.index = np.array([b.index for b in blocks], dtype=np.int64)
        self.order = np.argsort(self.index, kind="stable")
        self.sorted_index = self.index[self.order]
        self.feed = np.array([b.feed_mm_s for b in blocks], dtype=float)
        self.is_feed = np.array([b.kind in FEED_KINDS and b.length_mm > MIN_FEED_MOVE_MM
                                 and b.feed_mm_s > 0 for b in blocks], dtype=bool)
        self.prev_G: np.ndarray | None = None
        self.n_feed = self.n_slow = self.n_full = 0

    def add_chunk(self, chunk: SampleChunk) -> None:
        if not self.B or not len(chunk):
            return
        G = chunk.G
        prev = G[:1] if self.prev_G is None else self.prev_G
        dG = np.diff(np.concatenate([prev, G]), axis=0)
        speed = np.sqrt(np.einsum("ni,ni->n", dG, dG)) / self.T
        self.prev_G = G[-1:].copy()
        j = np.clip(np.searchsorted(self.sorted_index, chunk.block), 0, self.B - 1)
        bi = self.order[j]
        feed = self.is_feed[bi]
        if not feed.any():
            return
        ratio = speed[feed] / self.feed[bi[feed]]
        self.n_feed += int(feed.sum())
        self.n_slow += int(np.count_nonzero(ratio < SLOW_FEED_RATIO))
        self.n_full += int(np.count_nonzero(ratio >= FULL_FEED_RATIO))

    def stats(self) -> dict:
        """Feed-move time (s) and the fractions of it below ``SLOW_FEED_RATIO`` and at
        ≥ ``FULL_FEED_RATIO`` of the programmed feed."""
        n = self.n_feed
        return {"feed_move_time_s": n * self.T,
                "slow_fraction": self.n_slow / n if n else 0.0,
                "full_feed_fraction": self.n_full / n if n else 0.0,
                "slow_below": SLOW_FEED_RATIO, "full_at": FULL_FEED_RATIO,
                "slow_warning_above": SLOW_TIME_FRACTION}


def block_limiters(timings) -> list | None:
    """The interpolator's per-block "what limited the feed" record, as names, if it keeps one:
    ``BlockTimings.limiter`` codes into ``interp.base.LIMITERS`` (−1: no motion → None)."""
    from . import base

    codes = getattr(timings, "limiter", None) if timings is not None else None
    names = getattr(base, "LIMITERS", None)
    if codes is None or names is None:
        return None
    return [names[int(c)] if 0 <= int(c) < len(names) else None for c in codes]


def block_feeds(summary, blocks: Iterable[Block]) -> list[dict]:
    """Per block: index, line, programmed and achieved feed (mm/s), their ratio (feed moves
    only, else None), move time (s) and, when the interpolator reports it, what limited the
    feed."""
    if summary is None:
        return []
    bt = summary.blocks
    kinds = {b.index: (b.kind in FEED_KINDS and b.length_mm > MIN_FEED_MOVE_MM)
             for b in blocks}
    lim = block_limiters(bt)
    out = []
    for r, (i, ln, f, fa, tm) in enumerate(zip(bt.index, bt.line, bt.feed_mm_s,
                                               bt.feed_achieved_mm_s, bt.t_m_s)):
        d = {"index": int(i), "line": int(ln), "feed_mm_s": float(f),
             "feed_achieved_mm_s": float(fa), "t_m_s": float(tm),
             "feed_ratio": float(fa / f) if kinds.get(int(i)) and f > 0 and tm > 0 else None}
        if lim is not None:
            d["limited_by"] = lim[r]
        out.append(d)
    return out


def slow_warnings(stats: dict, feeds: list[dict]) -> tuple[str, ...]:
    """The "program runs slow" warning (empty when it does not), naming the share of the
    feed-move time below ``SLOW_FEED_RATIO``, the blocks that lose the most time and, where the
    interpolator reports it, what limited their feed."""
    if stats["feed_move_time_s"] <= 0 or stats["slow_fraction"] <= SLOW_TIME_FRACTION:
        return ()
    lost = []
    by_limit: dict[str, float] = {}
    for d in feeds:
        if d["feed_ratio"] is None:
            continue
        t_lost = d["t_m_s"] * (1.0 - min(d["feed_ratio"], 1.0))
        lost.append((t_lost, d))
        if d.get("limited_by") and d["feed_ratio"] < SLOW_FEED_RATIO:
            by_limit[d["limited_by"]] = by_limit.get(d["limited_by"], 0.0) + t_lost
    lost.sort(key=lambda x: -x[0])
    total = stats["feed_move_time_s"]
    msg = (f"program runs slow: the tool tip moves below {SLOW_FEED_RATIO:.0%} of the "
           f"programmed feed for {stats['slow_fraction']:.0%} of the feed-move time "
           f"({stats['slow_fraction'] * total:.3g} of {total:.3g} s; at ≥ "
           f"{FULL_FEED_RATIO:.0%} of F {stats['full_feed_fraction']:.0%})")
    worst = [f"line {d['line']} ({d['feed_ratio']:.0%} of F"
             + (f", limited by {d['limited_by']}" if d.get("limited_by") else "") + ")"
             for t, d in lost[:WARN_BLOCKS] if t > 0]
    if worst:
        msg += "; slowest blocks: " + ", ".join(worst)
    if by_limit:
        s = sum(by_limit.values())
        msg += "; time lost by limit: " + ", ".join(
            f"{k} {v / s:.0%}" for k, v in sorted(by_limit.items(), key=lambda x: -x[1]))
    else:
        msg += "; the interpolator does not say what limited the feed"
    return (msg,)
