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


def at_rest_shape(t, amp):
    """``amp·sin⁴(π t / t_end)``: a smooth there-and-back that starts and ends at rest
    (velocity and acceleration 0), as ``verify`` requires of a stream."""
    return amp * np.sin(np.pi * t / t[-1]) ** 4


def stream_meta(machine, position_range_mm=((0.0, 720.0),) * 6, period_s=T, **kw):
    """StreamMeta for a synthetic stream played on ``machine`` (its hash and dynamics)."""
    from tiarapost.stream import StreamMeta

    d = machine.dynamics
    return StreamMeta(sample_period_s=period_s, jerk_mm_s3=d.jerk_mm_s3,
                      accel_mm_s2=d.accel_mm_s2, vel_mm_s=d.vel_mm_s, interpolation="joint",
                      machine_hash=machine.hash, program_hash="0" * 64,
                      program_name=kw.pop("program_name", "test"),
                      position_range_mm=position_range_mm, **kw)


@pytest.fixture
def make_chunks():
    """make_chunks(duration_s, x0=100, amp=5, axes=all) -> chunks of a smooth back-and-forth
    that starts and ends at rest."""
    def make(duration_s=0.6, x0=100.0, amp=5.0, size=500):
        t = np.arange(int(round(duration_s / T))) * T
        shape = at_rest_shape(t, amp)
        return _chunks(np.asarray(x0, float) + shape[:, None] * np.ones(6), size)
    return make


@pytest.fixture
def chunks_from_positions():
    return _chunks
