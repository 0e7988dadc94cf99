"""Ctrl-C (or SIGTERM) during a run on a local Dask cluster: the command ends, and no worker
process, nanny or scheduler outlives it."""
import os
import signal
import subprocess
import sys
import time

import pytest

psutil = pytest.importorskip("psutil")

SLOW = ["workspace", "--orientations", "60:1:2", "--step", "15", "--workers", "2"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cancel_leaves_no_process_behind(sig, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "tiarapost", *SLOW], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    me = psutil.Process(proc.pid)
    deadline = time.monotonic() + 60
    kids = []
    while time.monotonic() < deadline:       # wait until both workers are up and working
        kids = me.children(recursive=True)
        if sum("distributed" in " ".join(k.cmdline()) or "spawn" in " ".join(k.cmdline())
               for k in kids if k.is_running()) >= 2:
            break
        time.sleep(0.2)
    assert kids, "the local cluster never started"
    time.sleep(1.0)
    os.kill(proc.pid, sig)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode in (130, 128 + sig), err
    assert "Traceback" not in err
    gone, alive = psutil.wait_procs(kids, timeout=20)
    assert not alive, [p.cmdline() for p in alive]
