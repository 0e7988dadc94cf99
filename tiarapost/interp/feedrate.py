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

from collections.abc import Sequence
from typing import Iterable

import numpy as np

from ..blocks import Block
from ..blocktable import columns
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
        index, self.feed, kind, length = columns(blocks, "index", "feed_mm_s", "kind",
                                                 "length_mm")
        index = index.astype(np.int64)
        # block indices = positions (as compile's): a sample's block is its index, no search
        if np.array_equal(index, np.arange(self.B)):
            self.order = self.sorted_index = None
        else:
            self.order = np.argsort(index, kind="stable")
            self.sorted_index = index[self.order]
        self.is_feed = (np.isin(kind, list(FEED_KINDS)) & (length > MIN_FEED_MOVE_MM)
                        & (self.feed > 0))
        self.prev_G: np.ndarray | None = None
        self.n_feed = self.n_slow = self.n_full = 0

    def add_chunk(self, chunk: SampleChunk) -> None:
        if not self.B or not len(chunk):
            return
        G = chunk.G
        dG = np.empty(G.shape)
        dG[0] = G[0] - (G[0] if self.prev_G is None else self.prev_G)
        np.subtract(G[1:], G[:-1], out=dG[1:])
        speed = np.sqrt(np.einsum("ni,ni->n", dG, dG)) / self.T
        self.prev_G = G[-1].copy()
        bi = chunk.block
        if self.order is None:
            lo, hi = int(bi.min()), int(bi.max())
            if lo < 0 or hi >= self.B:
                bi = np.clip(bi, 0, self.B - 1)
                lo, hi = max(lo, 0), min(hi, self.B - 1)
            all_feed = bool(self.is_feed[lo:hi + 1].all())      # a run of feed blocks
        else:
            bi = self.order[np.clip(np.searchsorted(self.sorted_index, bi), 0, self.B - 1)]
            all_feed = False
        if all_feed:
            ratio = speed / self.feed[bi]
        else:
            feed = self.is_feed[bi]
            if not feed.any():
                return
            ratio = speed[feed] / self.feed[bi[feed]]
        self.n_feed += len(ratio)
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


def block_limiters_codes(timings) -> tuple[np.ndarray, list] | None:
    """``(codes, names)``: :func:`block_limiters` as an index per block into ``names`` (the
    last name is ``None``, for no motion)."""
    from . import base

    codes = getattr(timings, "limiter", None) if timings is not None else None
    names = getattr(base, "LIMITERS", None)
    if codes is None or names is None:
        return None
    c = np.asarray(codes, np.int64)
    return np.where((c >= 0) & (c < len(names)), c, len(names)), [*names, None]


def block_limiters(timings) -> list | None:
    """The interpolator's per-block "what limited the feed" record, as names, if it keeps one:
    ``BlockTimings.limiter`` codes into ``interp.base.LIMITERS`` (−1: no motion → None)."""
    from . import base

    codes = getattr(timings, "limiter", None) if timings is not None else None
    names = getattr(base, "LIMITERS", None)
    if codes is None or names is None:
        return None
    return [names[int(c)] if 0 <= int(c) < len(names) else None for c in codes]


class BlockFeeds(Sequence):
    """Per-block feed rows (see :func:`block_feeds`) kept as arrays; a row (a dict) is made
    on access, so a 1M-block program holds no million dicts (issue 14)."""

    def __init__(self, columns: dict[str, np.ndarray], limiters: list | None = None):
        self._c = columns
        self._lim = limiters
        self._n = int(columns["index"].shape[0])

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, r):
        if isinstance(r, slice):
            return [self[j] for j in range(*r.indices(self._n))]
        c = self._c
        ratio = float(c["feed_ratio"][r])
        d = {"index": int(c["index"][r]), "line": int(c["line"][r]),
             "feed_mm_s": float(c["feed_mm_s"][r]),
             "feed_achieved_mm_s": float(c["feed_achieved_mm_s"][r]),
             "t_m_s": float(c["t_m_s"][r]), "feed_ratio": None if np.isnan(ratio) else ratio}
        if self._lim is not None:
            d["limited_by"] = self._lim[int(c["limiter"][r])]
        return d

    def __eq__(self, other):
        return isinstance(other, Sequence) and list(self) == list(other)

    def columns(self):
        """The rows as columns, one at a time: ``(name, column)`` pairs, each a numpy array or
        a sequence whose slices are JSON-ready lists (``None`` for a missing ratio): the
        stream's record encodes them a slice at a time, with no whole-column list."""
        for k in ("index", "line", "feed_mm_s", "feed_achieved_mm_s", "t_m_s"):
            yield k, self._c[k]
        yield "feed_ratio", _Column(self._c["feed_ratio"], _nan_to_none)
        if self._lim is not None:
            yield "limited_by", _Column(self._c["limiter"], np.asarray(self._lim, object).take)


def _nan_to_none(x: np.ndarray) -> np.ndarray:
    out = x.astype(object)
    out[np.isnan(x)] = None
    return out


class _Column(Sequence):
    """One per-block column made JSON-ready a slice at a time: ``map(array[slice])`` (an
    object array) as a list."""

    def __init__(self, array: np.ndarray, map_):
        self._a, self._map = array, map_

    def __len__(self) -> int:
        return len(self._a)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return self._map(self._a[i]).tolist()
        return self._map(self._a[[i]]).tolist()[0]


def block_feeds(summary, blocks: Iterable[Block]) -> BlockFeeds:
    """Per block: index, line, programmed and achieved feed (mm/s), their ratio (feed moves
    only, else None), move time (s) and, when the interpolator reports it, what limited the
    feed (a :class:`BlockFeeds` sequence of dicts)."""
    empty = {k: np.zeros(0) for k in ("index", "line", "feed_mm_s", "feed_achieved_mm_s",
                                      "t_m_s", "feed_ratio")}
    if summary is None:
        return BlockFeeds(empty)
    bt = summary.blocks
    idx = np.asarray(bt.index, np.int64)
    blocks = blocks if isinstance(blocks, Sequence) else list(blocks)
    b_index, kind, length = columns(blocks, "index", "kind", "length_mm")
    b_index = b_index.astype(np.int64)
    b_feed = np.isin(kind, list(FEED_KINDS)) & (length > MIN_FEED_MOVE_MM)
    order = np.argsort(b_index, kind="stable")
    pos = np.clip(np.searchsorted(b_index[order], idx), 0, max(len(b_index) - 1, 0))
    is_feed = (np.zeros(idx.shape, bool) if not len(b_index) else
               (b_index[order][pos] == idx) & b_feed[order][pos])
    f = np.asarray(bt.feed_mm_s, float)
    fa = np.asarray(bt.feed_achieved_mm_s, float)
    tm = np.asarray(bt.t_m_s, float)
    ok = is_feed & (f > 0) & (tm > 0)
    ratio = np.full(idx.shape, np.nan)
    np.divide(fa, f, out=ratio, where=ok)
    cols = {"index": idx, "line": np.asarray(bt.line, np.int64), "feed_mm_s": f,
            "feed_achieved_mm_s": fa, "t_m_s": tm, "feed_ratio": ratio}
    lim = block_limiters_codes(bt)
    if lim is None:
        return BlockFeeds(cols)
    cols["limiter"], names = lim
    return BlockFeeds(cols, names)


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
