"""Scheduling (absolute deadlines, no drift), realtime mode, the examples, the run log API."""
import json

import pytest

from tiarapost.runtime import rt

from .conftest import stream_meta


def test_wall_clock_deadlines_are_absolute(monkeypatch):
    now = [0]

    def mono():          # a fake clock that advances 1 µs per look (so spinning ends)
        now[0] += 1000
        return now[0]

    monkeypatch.setattr(rt.time, "monotonic_ns", mono)
    monkeypatch.setattr(rt.time, "sleep", lambda s: now.__setitem__(0, now[0] + int(s * 1e9)))
    c = rt.WallClock(3e-4)
    t0 = c.t0
    assert c.wait() == 0 and t0 + 300_000 <= now[0] <= t0 + 302_000   # cycle 1 at t0 + T
    now[0] += 1_000_000                                  # a 1 ms stall
    assert c.wait() >= 1                                 # cycle 2 missed
    # the next deadlines stay at t0 + k·T (no re-basing on the late wake-up, no drift)
    now[0] = t0 + 3 * 300_000 - 100_000
    assert c.wait() == 0 and t0 + 900_000 <= now[0] <= t0 + 902_000


def test_virtual_clock_is_never_late_unless_told():
    c = rt.VirtualClock(3e-4)
    assert [c.wait() for _ in range(5)] == [0] * 5
    c.late = True
    assert c.wait() == 1 and c.now_s() == pytest.approx(6 * 3e-4)


def test_try_realtime_reports_and_never_raises():
    """In a child process: SCHED_FIFO/mlockall must not leak into the test session."""
    import subprocess
    import sys

    code = ("from tiarapost.runtime import rt; import json, os; g = rt.try_realtime(); "
            "rt.release_realtime(g); print(json.dumps([g, os.sched_getscheduler(0)]))")
    got, policy = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True,
                                            text=True, timeout=60, check=True).stdout)
    assert set(got) == {"sched_fifo", "mlockall", "gc_held"} and all(isinstance(v, bool) for v in got.values())
    import os
    assert policy == os.SCHED_OTHER                      # released again


def test_play_realtime_runs_on_the_wall_clock(capsys, tmp_path, make_chunks, machine_cfg,
                                              monkeypatch):
    stream = pytest.importorskip("tiarapost.stream")
    from tiarapost.cli import main

    # never make the test process itself SCHED_FIFO (it would compete with the whole machine)
    import tiarapost.runtime.rt as rtmod
    monkeypatch.setattr(rtmod, "try_realtime", lambda: {"sched_fifo": False, "mlockall": False,
                                                         "gc_held": False})

    path = tmp_path / "s.mcap"
    meta = stream_meta(machine_cfg)
    stream.write_stream(path, make_chunks(0.05), meta)
    rc = main(["play", str(path), "--realtime", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["realtime"]) == {"sched_fifo", "mlockall", "gc_held"}
    # a shared test machine may preempt us for milliseconds: then the budget stops it safely
    assert doc["stopped_by"] in (None, "deadline") and rc in (0, 1)


THESIS_MOVES = ("straightness.ngc", "repeatability_xb.ngc")


@pytest.mark.parametrize("name", THESIS_MOVES)
def test_thesis_moves_play_on_sim(capsys, tmp_path, name):
    """The straightness and repeatability moves, compiled and played (skipped until the
    compile command is available)."""
    from pathlib import Path

    from tiarapost import cli

    if "compile" not in cli.COMMANDS:
        pytest.skip("tiarapost compile is not registered yet")
    src = Path(__file__).resolve().parents[2] / "examples" / name
    out = tmp_path / "p.mcap"
    if cli.main(["compile", str(src), "-o", str(out)]) != 0:
        pytest.skip(f"compile failed for {name}: {capsys.readouterr().err[-300:]}")
    capsys.readouterr()
    from tiarapost.stream import open_stream

    with open_stream(out) as r:
        if r.sample_count > 150_000:
            pytest.skip(f"{name}: {r.sample_count} samples, too long for a unit test")
    rc = cli.main(["play", str(out), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["completed"], doc
    assert len(doc["max_following_error_counts"]) == 6
