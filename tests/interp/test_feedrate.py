"""Achieved against programmed feed (issue 12 item 5): the streaming meter, per-block feeds and
the slow-program warning."""
from types import SimpleNamespace

import numpy as np
import pytest
from cartesian_helpers import polyline

from tiarapost.blocks import Block, Pose
from tiarapost.interp import base
from tiarapost.interp.feedrate import (SLOW_TIME_FRACTION, FeedMeter, block_feeds,
                                       block_limiters, slow_warnings)
from tiarapost.samples import SampleChunk

T = 0.0003
LIMITERS = getattr(base, "LIMITERS", ())
needs_limiters = pytest.mark.skipif(not LIMITERS, reason="the interpolator has no limiter record")


def _chunk(k0, G, block):
    z = np.zeros((len(G), 6))
    b = np.asarray(block, dtype=np.int32)
    return SampleChunk(k0, z, z, z, z, b, b + 1, np.asarray(G, float),
                       np.tile([0.0, 0.0, 1.0], (len(G), 1)))


def test_speed_fractions_over_feed_moves_only():
    blocks = polyline([(0, 0, 2064), (10, 0, 2064), (20, 0, 2064)], 100.0)
    blocks.append(Block(2, 3, 1, "dwell", Pose((20, 0, 2064)), Pose((20, 0, 2064)), 0.0,
                        dwell_s=1.0))
    # block 0 at 100 mm/s (full feed), block 1 at 50 mm/s (slow), the dwell at rest
    x0 = np.arange(1001) * 100.0 * T
    x1 = x0[-1] + np.arange(1, 1001) * 50.0 * T
    G = np.c_[np.r_[x0, x1, np.full(500, x1[-1])], np.zeros(2501), np.full(2501, 2064.0)]
    blk = np.r_[np.zeros(1001), np.ones(1000), np.full(500, 2)]
    m = FeedMeter(blocks, T)
    for i in range(0, len(G), 300):                    # chunk boundaries carry the last G
        m.add_chunk(_chunk(i, G[i:i + 300], blk[i:i + 300]))
    st = m.stats()
    assert st["feed_move_time_s"] == pytest.approx(2001 * T)
    assert st["slow_fraction"] == pytest.approx(1001 / 2001)   # sample 0 at rest + block 1
    assert st["full_feed_fraction"] == pytest.approx(1000 / 2001)


@pytest.mark.parametrize("first", [0, 7])
def test_block_indices_as_positions_or_not_give_the_same_fractions(first):
    """Block indices equal to positions skip the index search; other indices (and samples of
    blocks outside the program, clipped) count the same samples."""
    pts = [(0, 0, 2064), (10, 0, 2064), (20, 0, 2064), (30, 0, 2064)]
    blocks = polyline(pts, 100.0, first=first)
    rng = np.random.default_rng(5)
    x = np.cumsum(rng.uniform(0.5, 1.2, 3000) * 100.0 * T)
    G = np.c_[x, np.zeros(3000), np.full(3000, 2064.0)]
    blk = first + np.minimum((x // 10).astype(int), 3)           # block 3: not in the program
    m = FeedMeter(blocks, T)
    for i in range(0, len(G), 700):
        m.add_chunk(_chunk(i, G[i:i + 700], blk[i:i + 700]))
    ratio = np.r_[0.0, np.diff(x) / T / 100.0]
    assert m.stats()["feed_move_time_s"] == pytest.approx(3000 * T)
    assert m.stats()["slow_fraction"] == np.count_nonzero(ratio < 0.8) / 3000
    assert m.stats()["full_feed_fraction"] == np.count_nonzero(ratio >= 0.95) / 3000


def _summary(feed, achieved, t_m, limited_by=None):
    B = len(feed)
    bt = SimpleNamespace(index=np.arange(B), line=np.arange(B) + 1, feed_mm_s=np.array(feed),
                         feed_achieved_mm_s=np.array(achieved), t_m_s=np.array(t_m),
                         limiter=None)
    if limited_by is not None:
        bt.limiter = np.array([LIMITERS.index(x) for x in limited_by], np.int8)
    return SimpleNamespace(blocks=bt)


@needs_limiters
def test_block_feeds_and_warning_name_the_limit():
    blocks = polyline([(0, 0, 2064), (10, 0, 2064), (20, 0, 2064), (30, 0, 2064)], 100.0)
    s = _summary([100.0] * 3, [100.0, 20.0, 60.0], [0.1, 0.5, 0.167],
                 limited_by=["feed", "jerk", "curvature"])
    feeds = block_feeds(s, blocks)
    assert [f["feed_ratio"] for f in feeds] == pytest.approx([1.0, 0.2, 0.6])
    assert [f["limited_by"] for f in feeds] == ["feed", "jerk", "curvature"]
    stats = {"feed_move_time_s": 0.767, "slow_fraction": 0.87, "full_feed_fraction": 0.13}
    (w,) = slow_warnings(stats, feeds)
    assert "87%" in w and "line 2 (20% of F, limited by jerk)" in w
    assert "time lost by limit: jerk 86%, curvature 14%" in w


def test_no_warning_below_threshold_and_without_a_limit_record():
    blocks = polyline([(0, 0, 2064), (10, 0, 2064)], 100.0)
    feeds = block_feeds(_summary([100.0], [50.0], [0.2]), blocks)
    assert "limited_by" not in feeds[0]
    ok = {"feed_move_time_s": 1.0, "slow_fraction": SLOW_TIME_FRACTION,
          "full_feed_fraction": 0.9}
    assert slow_warnings(ok, feeds) == ()
    (w,) = slow_warnings({**ok, "slow_fraction": 0.5}, feeds)
    assert "does not say what limited" in w
    assert block_feeds(None, blocks) == []


@needs_limiters
def test_limiter_codes_become_names():
    codes = np.array([-1, 0, len(LIMITERS) - 1], np.int8)
    assert block_limiters(SimpleNamespace(limiter=codes)) == [None, LIMITERS[0], LIMITERS[-1]]
    assert block_limiters(SimpleNamespace(limiter=None)) is None
