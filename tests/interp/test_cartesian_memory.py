"""Issue 13 item 7: a long dwell or move does not size the cartesian interpolator's memory."""
import numpy as np

import tiarapost.interp.cartesian as cart
from tiarapost.gcode import parse_program
from tiarapost.interp.cartesian import CartesianInterpolator, _spans
from cartesian_helpers import limits, machine


def _chunks(monkeypatch, keep):
    monkeypatch.setattr(cart, "WINDOW_KEEP_SAMPLES", keep)
    prog = parse_program("G90 G21\nG1 X10 F600\nG4 P3\nG1 X20 Y5 F900\nM2\n")
    it = CartesianInterpolator(machine(), limits())
    sizes, pos = [], []
    for c in it.generate(prog.blocks):
        sizes.append(len(c))
        pos.append(c.position.copy())
    return sizes, np.concatenate(pos), it.summary


def test_window_regenerated_past_the_kept_samples_is_identical(monkeypatch):
    kept = []
    real = cart.CartesianInterpolator._samples

    def spy(self, *a):
        r = real(self, *a)
        kept.append(sum(len(c) for c in r[0]))
        return r
    monkeypatch.setattr(cart.CartesianInterpolator, "_samples", spy)
    s_full, p_full, sum_full = _chunks(monkeypatch, 1 << 40)
    kept.clear()
    s_cut, p_cut, sum_cut = _chunks(monkeypatch, 5000)
    assert max(kept) < 5000 + cart.CHUNK_SAMPLES       # the 3 s dwell window was not kept
    assert s_full == s_cut and np.array_equal(p_full, p_cut)
    assert sum_full.samples == sum_cut.samples


def test_spans_lazy_and_exact():
    assert list(_spans(5, 12, 20, 4)) == [(5, 9), (9, 12), (12, 13), (13, 17), (17, 20)]
    assert list(_spans(0, 8, 8, 4)) == [(0, 4), (4, 8)]
    first = next(_spans(0, 10**15, 10**15, 4096))      # years of samples: no list built
    assert first == (0, 4096)
