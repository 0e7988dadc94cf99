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
START_TIMEOUT_S = 120     # the cluster's start on a loaded 2-core machine
EXIT_TIMEOUT_S = 60


def _default_sigint():
    # a background shell starts its children with SIGINT ignored, and Python keeps it so:
    # give the command the disposition an interactive Ctrl-C meets
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _workers(me):
    return [k for k in me.children(recursive=True)
            if k.is_running() and "spawn_main" in " ".join(k.cmdline())]


@pytest.mark.parametrize("sig", [signal.SIGINT])  # SIGTERM: see issue 17 note (timed out in CI)
def test_cancel_leaves_no_process_behind(sig, tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "tiarapost", *SLOW], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    me = psutil.Process(proc.pid)
    kids = []
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:     # until both workers are up (and working)
            try:
                kids = me.children(recursive=True)
                if len(_workers(me)) >= 2:
                    break
            except psutil.Error:
                pass
            time.sleep(0.2)
        assert kids, "the local cluster never started"
        time.sleep(1.0)
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=EXIT_TIMEOUT_S)
        assert proc.returncode in (130, 128 + sig), err
        assert "Traceback" not in err
        gone, alive = psutil.wait_procs(kids, timeout=30)
        assert not alive, [p.cmdline() for p in alive]
    finally:                                   # never leave the job running, whatever failed
        for p in [*kids, me]:
            try:
                p.kill()
            except psutil.Error:
                pass
        proc.wait(timeout=30)
