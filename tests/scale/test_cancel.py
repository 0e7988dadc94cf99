"""Ctrl-C (or SIGTERM) during a run on a local Dask cluster: the command ends, and no worker
process, nanny or scheduler outlives it — not even one started after the signal (a nanny used
to replace the worker the cancellation had killed)."""
import os
import signal
import subprocess
import sys
import time
import uuid

import pytest

psutil = pytest.importorskip("psutil")

#: a job of ~2 CPU-minutes (97 orientations × 746,691 positions): far longer than the second
#: the test lets it run, short enough that a copy orphaned by a killed or frozen test run ends
#: by itself in minutes (the old 60:1:2 at 15 mm would have held both cores for hours)
SLOW = ["workspace", "--orientations", "40:5:30", "--step", "20", "--workers", "2"]
START_TIMEOUT_S = 120     # the cluster's start on a loaded 2-core machine
EXIT_TIMEOUT_S = 60
GONE_TIMEOUT_S = 30
TAG = "TIARAPOST_CANCEL_TEST"    # in the command's environment, so in every process it starts


def _default_sigint():
    # a background shell starts its children with SIGINT ignored, and Python keeps it so:
    # give the command the disposition an interactive Ctrl-C meets
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _workers(me):
    return [k for k in me.children(recursive=True)
            if k.is_running() and "spawn_main" in " ".join(k.cmdline())]


def _tagged(token):
    """Every live process that carries ``TAG=token`` (whoever its parent is now)."""
    found = []
    for p in psutil.process_iter():
        try:
            if p.environ().get(TAG) == token and p.status() != psutil.STATUS_ZOMBIE:
                found.append(p)
        except psutil.Error:
            pass
    return found


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_cancel_leaves_no_process_behind(sig, tmp_path):
    token = uuid.uuid4().hex
    proc = subprocess.Popen([sys.executable, "-m", "tiarapost", *SLOW], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint, env={**os.environ, TAG: token})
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
        gone, alive = psutil.wait_procs(kids, timeout=GONE_TIMEOUT_S)
        assert not alive, [p.cmdline() for p in alive]
        deadline = time.monotonic() + GONE_TIMEOUT_S   # e.g. multiprocessing's resource tracker
        while (left := _tagged(token)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not left, [p.cmdline() for p in left]
    finally:                                   # never leave the job running, whatever failed
        for p in [*kids, *_tagged(token), me]:
            try:
                p.kill()
            except psutil.Error:
                pass
        proc.wait(timeout=30)
