import numpy as np
import pytest

from tiarapost.machine import load_machine_config
from tiarapost.samples import SampleChunk

T = 3e-4


def _chunks(pos, size=500):
    pos = np.asarray(pos, float)
    vel = np.gradient(pos, T, axis=0)
    acc = np.gradient(vel, T, axis=0)
    n = len(pos)
    z3 = np.zeros((n, 3))
    zi = np.zeros(n, np.int32)
    return [SampleChunk(k, pos[k:k + size], vel[k:k + size], acc[k:k + size],
                        np.zeros((len(pos[k:k + size]), 6)), zi[k:k + size], zi[k:k + size],
                        z3[k:k + size], z3[k:k + size]) for k in range(0, n, size)]


@pytest.fixture(scope="session")
def servo():
    return load_machine_config().servo


@pytest.fixture(scope="session")
def machine_cfg():
    return load_machine_config()


@pytest.fixture
def make_chunks():
    """make_chunks(duration_s, x0=100, amp=5, axes=all) -> chunks of a smooth back-and-forth."""
    def make(duration_s=0.6, x0=100.0, amp=5.0, size=500):
        t = np.arange(int(round(duration_s / T))) * T
        shape = amp * (1 - np.cos(2 * np.pi * t / duration_s)) / 2
        return _chunks(np.asarray(x0, float) + shape[:, None] * np.ones(6), size)
    return make


@pytest.fixture
def chunks_from_positions():
    return _chunks
