"""SCHED_FIFO never outlives a motion command, and never reaches a child process.

Found the hard way: `play --backend linuxcnc --realtime` is refused after the priority was
taken, and the refusal skipped its release; the test process stayed at SCHED_FIFO 80 and the
Dask workers it started later (inheriting it) held both cores against the test itself."""
import os

import numpy as np
import pytest

from tiarapost.cli import main
from tiarapost.runtime import rt

needs_fifo = pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="no sched API")


def _fifo_permitted() -> bool:
    got = rt.try_realtime()
    rt.release_realtime(got)
    return got["sched_fifo"]


@needs_fifo
def test_a_refused_realtime_play_gives_the_priority_back(tmp_path):
    from tiarapost import stream
    from tiarapost.machine import load_machine

    from .conftest import _chunks, at_rest_shape, stream_meta

    machine = load_machine()
    t = np.arange(1000) * 3e-4
    path = tmp_path / "s.mcap"
    stream.write_stream(path, _chunks(100 + at_rest_shape(t, 1.0)[:, None] * np.ones(6)),
                        stream_meta(machine))
    assert main(["play", str(path), "--backend", "linuxcnc", "--realtime"]) == 2
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@needs_fifo
def test_children_of_a_realtime_process_start_ordinary():
    if not _fifo_permitted():
        pytest.skip("SCHED_FIFO not permitted here (not root, no CAP_SYS_NICE)")
    got = rt.try_realtime()
    try:
        assert os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO
        pid = os.fork()
        if pid == 0:                                  # the child reports its policy and exits
            os._exit(0 if os.sched_getscheduler(0) == os.SCHED_OTHER else 1)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
    finally:
        rt.release_realtime(got)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_the_collector_is_held_during_realtime_and_given_back():
    """A full collection in the servo loop is milliseconds of jitter: try_realtime freezes and
    disables it, release_realtime gives it back (also when SCHED_FIFO was not permitted)."""
    import gc

    assert gc.isenabled()
    got = rt.try_realtime()
    try:
        assert got["gc_held"] and not gc.isenabled() and gc.get_freeze_count() > 0
    finally:
        rt.release_realtime(got)
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
