import sys
from pathlib import Path

# test helpers that live beside the tests (e.g. tests/machine/appendix_a.py)
sys.path.insert(0, str(Path(__file__).parent / "machine"))

import os  # noqa: E402

import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def _ordinary_scheduling():
    """No test may leave the suite at a real-time priority: run as root, a process left at
    SCHED_FIFO passes it to every process it starts later (Dask workers held both cores)."""
    yield
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        pytest.fail("the test left the process at a real-time scheduling policy")
