"""The C kernels (docs/native.md) under random arguments: an error or a result, never a crash.

Every argument of ``_ceval.cubics`` and ``_cplan.plan`` is replaced, one or several at a time, by
random objects: arrays of other dtypes, ranks, shapes, strides, read-only, empty, huge row counts
and offsets, scalars, None. The kernel must either run (writing only inside its output buffers:
each is the middle of a larger array whose guard bands must stay untouched) or raise
TypeError/ValueError/BufferError/OverflowError. A write outside a buffer or a crash fails.
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from tiarapost.interp._native import _ceval, _cplan

ERRORS = (TypeError, ValueError, BufferError, OverflowError)
GUARD = 7                                   # elements of guard band on each side of an output
FILL = -12345.0


def _guarded(shape, dtype=np.float64):
    """An array of ``shape`` that is the middle of a larger one: (view, whole, slice)."""
    n = int(np.prod(shape))
    whole = np.full(n + 2 * GUARD, FILL, dtype)
    return whole[GUARD:GUARD + n].reshape(shape), whole


def _guards_intact(whole):
    return (whole[:GUARD] == FILL).all() and (whole[-GUARD:] == FILL).all()


_DTYPES = [np.float64, np.float32, np.int64, np.int32, np.uint8, np.bool_, np.complex128]


@st.composite
def _junk(draw):
    """Something that is not what the kernel asked for, or is but with odd sizes."""
    kind = draw(st.sampled_from(["array", "strided", "readonly", "scalar", "none", "bytes",
                                 "list", "huge"]))
    if kind == "none":
        return None
    if kind == "scalar":
        return draw(st.one_of(st.integers(-2**70, 2**70), st.floats(allow_nan=True)))
    if kind == "bytes":
        return bytes(draw(st.integers(0, 64)))
    if kind == "list":
        return [0.0] * draw(st.integers(0, 8))
    if kind == "huge":                      # row counts and offsets past every buffer
        return np.array(draw(st.lists(st.sampled_from([2**62, -2**62, 2**31, -1, 10**9]),
                                      min_size=1, max_size=4)), np.int64)
    shape = tuple(draw(st.lists(st.integers(0, 7), min_size=0, max_size=3)))
    a = np.zeros(shape, draw(st.sampled_from(_DTYPES)))
    if kind == "strided" and a.ndim:
        a = np.repeat(a, 2, axis=0)[::2]
    if kind == "readonly":
        a.flags.writeable = False
    return a


def _cubics_args(m=3, n=16, c=4, width=8):
    starts = np.array([0, 5, 9][:m], np.int64)
    rows = np.array([5, 4, 7][:m], np.int64)
    out, whole = _guarded((n, width))
    return [starts, rows, np.zeros(m), np.ones((m, 4, c)), 1e-3, out, 2, False], whole


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(picks=st.lists(st.tuples(st.integers(0, 7), _junk()), min_size=1, max_size=3),
       starts=st.lists(st.integers(-3, 40), min_size=3, max_size=3),
       rows=st.lists(st.integers(-3, 40), min_size=3, max_size=3),
       col0=st.integers(-3, 12))
def test_cubics_never_writes_outside_its_buffer(picks, starts, rows, col0):
    args, whole = _cubics_args()
    args[0], args[1], args[6] = np.array(starts, np.int64), np.array(rows, np.int64), col0
    for pos, junk in picks[1:]:             # the first pick keeps valid arrays, odd ranges
        args[pos] = junk
    try:
        _ceval.cubics(*args)
    except ERRORS:
        pass
    assert _guards_intact(whole)


def _plan_args(n=3):
    lam0 = np.linspace(-5.0, 5.0, 6 * n).reshape(6, n)
    outs = [_guarded(s, d) for s, d in [((n, 6), np.float64), ((n, 6), np.float64),
                                        ((n, 6), np.float64), ((4, n), np.float64),
                                        ((n,), np.int64), ((6,), np.float64),
                                        ((6,), np.float64)]]
    args = [lam0, lam0 + 1.0, np.full(n, 0.1), np.ones(n, bool), np.zeros(n, bool),
            np.zeros(6), np.zeros(6), (4e5, 1e4, 600.0, 20.0 / 8192), False,
            (1e-9, 200, 1e9, 1.5, 1.001, 200)] + [o[0] for o in outs]
    return args, [o[1] for o in outs]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(picks=st.lists(st.tuples(st.integers(0, 16), st.one_of(_junk(), st.tuples(
    st.floats(allow_nan=True), st.floats(allow_nan=True), st.floats(allow_nan=True),
    st.floats(allow_nan=True)))), min_size=1, max_size=3),
       values=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3,
                       max_size=3))
def test_plan_never_writes_outside_its_buffers(picks, values):
    args, wholes = _plan_args()
    args[2] = np.array(values)              # odd move times: NaN, inf, 0, negative
    for pos, junk in picks:
        args[pos] = junk
    try:
        _cplan.plan(*args)
    except ERRORS:
        pass
    for w in wholes:
        assert _guards_intact(w)
