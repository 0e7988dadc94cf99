"""Cartesian mode: a batch of blocks as arrays of the fields the path needs (:mod:`.path`),
read from each :class:`~tiarapost.blocks.Block` once, or from a :class:`BlockTable`'s columns
with no Block made (:func:`column_batches`)."""
from __future__ import annotations

from itertools import chain, islice
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..blocktable import BlockTable


def column_batches(blocks: Iterable[Block], batch: int) -> Iterator[dict]:
    """:func:`block_columns` of ``blocks``, ``batch`` blocks at a time: a :class:`BlockTable`
    read column slice by column slice (:func:`table_columns`), anything else block by
    block."""
    if isinstance(blocks, BlockTable):
        for lo in range(0, len(blocks), batch):
            yield table_columns(blocks, lo, min(lo + batch, len(blocks)))
        return
    it = iter(blocks)
    while bl := list(islice(it, batch)):
        yield block_columns(bl)


def table_columns(table: BlockTable, lo: int, hi: int) -> dict:
    """:func:`block_columns` of the blocks ``lo`` … ``hi − 1`` of ``table``, the same arrays
    (dtypes too) from its columns."""
    col = table.column_slice
    kind_c, kinds = table.codes("kind")
    blend_c, blends = table.codes("blend")
    stop_c, stops = table.codes("stop")
    kind = np.asarray(kinds, dtype=object)[kind_c[lo:hi]]
    blended = [c for c, v in enumerate(blends) if v == "blended"]
    no_stop = [c for c, v in enumerate(stops) if v is None]
    return {"G": np.stack([col("start.G", lo, hi), col("end.G", lo, hi)], axis=1),
            "n": np.stack([col("start.n", lo, hi), col("end.n", lo, hi)], axis=1),
            "feed": col("feed_mm_s", lo, hi).astype(float),
            "tolp": col("tolerance_mm", lo, hi).astype(float),
            "dwell_s": col("dwell_s", lo, hi).astype(float),
            "index": col("index", lo, hi).astype(np.int64),
            "line": col("line", lo, hi).astype(np.int64),
            "column": col("column", lo, hi).astype(np.int64), "kind": kind,
            "kind_ok": (kind == "linear") | (kind == "arc"), "dwell": kind == "dwell",
            "blend": np.isin(blend_c[lo:hi], blended) & np.isin(stop_c[lo:hi], no_stop)}


def block_columns(blocks: list[Block]) -> dict:
    """The fields of ``blocks`` the path needs, as arrays (read from each Block once): tool
    tip ``G`` and axis ``n`` (B, 2, 3) at start and end, feed, G64 tolerance, dwell time,
    index, line, column, kind, ``kind_ok`` (linear or arc), ``dwell``, ``blend`` (G64 with
    no program stop)."""
    B = len(blocks)
    flat = chain.from_iterable
    P = np.fromiter(flat(v for b in blocks for v in (b.start.G, b.end.G, b.start.n, b.end.n)),
                    float, 12 * B).reshape(B, 4, 3)
    # (np.array: a missing number becomes NaN, a bad feed the path reports)
    num = np.array([(b.feed_mm_s, b.tolerance_mm, b.dwell_s) for b in blocks],
                   dtype=float).reshape(B, 3)
    ints = np.fromiter(flat((b.index, b.line, b.column) for b in blocks), np.int64,
                       3 * B).reshape(B, 3)
    kind = np.array([b.kind for b in blocks], dtype=object)
    return {"G": P[:, :2].copy(), "n": P[:, 2:].copy(), "feed": num[:, 0].copy(),
            "tolp": num[:, 1].copy(), "dwell_s": num[:, 2].copy(), "index": ints[:, 0].copy(),
            "line": ints[:, 1].copy(), "column": ints[:, 2].copy(), "kind": kind,
            "kind_ok": (kind == "linear") | (kind == "arc"), "dwell": kind == "dwell",
            "blend": np.array([b.blend == "blended" and b.stop is None for b in blocks], bool)}


def concat_columns(a: dict, b: dict) -> dict:
    """The blocks of ``a`` then those of ``b``."""
    return {k: np.concatenate([a[k], b[k]]) for k in a}


def slice_columns(c: dict, sel: slice) -> dict:
    """The blocks ``sel`` of ``c``."""
    return {k: v[sel] for k, v in c.items()}
