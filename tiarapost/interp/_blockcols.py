"""Cartesian mode: a batch of blocks as arrays of the fields the path needs (:mod:`.path`),
read from each :class:`~tiarapost.blocks.Block` once."""
from __future__ import annotations

from itertools import chain

import numpy as np

from ..blocks import Block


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
