"""Interval minima (interp/_ranges): against the brute-force minima, one array and stacked."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tiarapost.interp._ranges import cover_min, range_min


def _ranges(rng, n, m):
    lo = rng.integers(0, n, m)
    hi = np.minimum(lo + rng.integers(0, n, m), n - 1)
    return lo, hi


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 300), st.integers(1, 200), st.integers(0, 2**32 - 1))
def test_range_and_cover_minima_match_brute_force(n, m, seed):
    rng = np.random.default_rng(seed)
    values = rng.normal(size=(3, n))
    values[0, rng.integers(0, n)] = np.inf
    lo, hi = _ranges(rng, n, m)
    want_range = np.array([[v[a:b + 1].min() for a, b in zip(lo, hi)] for v in values])
    # cover_min: interval j = [clo_j, chi_j] carries values[:, j] (one per point)
    clo, chi = _ranges(rng, n, n)
    want_cover = np.full((3, n), np.inf)
    for j in range(n):
        want_cover[:, clo[j]:chi[j] + 1] = np.minimum(want_cover[:, clo[j]:chi[j] + 1],
                                                      values[:, j, None])
    # stacked and one array at a time give the same (exact) minima
    np.testing.assert_array_equal(range_min(values, lo, hi), want_range)
    np.testing.assert_array_equal(range_min(values[1], lo, hi), want_range[1])
    np.testing.assert_array_equal(cover_min(values, clo, chi), want_cover)
    np.testing.assert_array_equal(cover_min(values[2], clo, chi), want_cover[2])
