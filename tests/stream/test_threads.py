"""Readers in several threads at once read what one reader alone reads (each thread has its
own zstd decompressor: one shared between threads corrupted chunks)."""
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from tiarapost.stream import open_stream


def _positions(path):
    with open_stream(path) as r:
        return np.concatenate([c.position for c in r.chunks()])


def test_readers_in_threads_agree(good_file):
    alone = _positions(good_file)
    with ThreadPoolExecutor(4) as pool:
        for got in pool.map(_positions, [good_file] * 16):
            assert np.array_equal(got, alone)
