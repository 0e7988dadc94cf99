"""The compile's worker process (tiarapost.worker): the same stream and result as the check and
meters in this process, errors that come back as errors, and nothing left behind when it dies."""
import json
import threading

import pytest

import tiarapost.compiler as compiler
from tiarapost import worker
from tiarapost.blocktable import BlockTable
from tiarapost.compiler import CompileOptions, compile_program
from tiarapost.errors import InfeasibleError, MachineFileError, TiaraError
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.machine import load_machine

M = load_machine()
SETTINGS = GcodeSettings.from_machine(M.config)
TEXT = ("G90 G21 G64 P0.01\nG0 X0 Y0 Z2064\nG1 X-40 Y20 F3000\nX-38 Y21 A2\nX-30 Y26\n"
        "G2 X-20 Y26 R6\nG61 G1 X10 Y-5 B3\nG4 P0.1\nM2\n")
INFEASIBLE = "G90 G21 G61\nG1 X10 F3000\nG1 X900\nG1 X0\nM2\n"


@pytest.fixture(autouse=True)
def ready_worker():
    """A worker that has imported (a short program does not wait for one still importing)."""
    assert worker.start().wait_ready()


def _plain(o):
    return o.tolist() if hasattr(o, "tolist") else list(o)


def _run(tmp_path, name, blocks, mode, **kw):
    out = tmp_path / name
    res = compile_program(M, blocks, str(out), program_name="t.ngc", program_text=b"t",
                          options=CompileOptions(interpolation=mode), **kw)
    return out.read_bytes(), res


@pytest.mark.parametrize("mode", ["cartesian", "joint"])
def test_worker_and_in_process_compiles_are_the_same(tmp_path, monkeypatch, mode):
    blocks = BlockTable.from_blocks(parse_program(TEXT, SETTINGS, name="t.ngc").blocks)
    data_w, res_w = _run(tmp_path, "w.mcap", blocks, mode)
    monkeypatch.setattr(compiler, "WORKER_MAX_BLOCKS", -1)
    data_p, res_p = _run(tmp_path, "p.mcap", blocks, mode)
    assert data_w == data_p
    a, b = (json.dumps({k: v for k, v in r.to_dict().items()
                        if k not in ("elapsed_s", "realtime_factor", "output")},
                       sort_keys=True, default=_plain)
            for r in (res_w, res_p))
    assert a == b and res_w.check == res_p.check


def test_an_infeasible_program_raises_with_the_whole_report_and_leaves_nothing(tmp_path):
    blocks = parse_program(INFEASIBLE, SETTINGS, name="t.ngc").blocks
    with pytest.raises(InfeasibleError) as err:
        compile_program(M, blocks, str(tmp_path / "o.mcap"), program_name="t.ngc",
                        program_text=None)
    assert hasattr(err.value.report, "table") and not err.value.report.feasible
    assert not list(tmp_path.iterdir())
    _, res = _run(tmp_path, "ok.mcap", parse_program(TEXT, SETTINGS).blocks, "joint")
    assert res.feasible                     # the worker serves the next compile


def test_forced_infeasible_stream_records_the_verdict(tmp_path):
    blocks = parse_program(INFEASIBLE, SETTINGS, name="t.ngc").blocks
    res = compile_program(M, blocks, str(tmp_path / "o.mcap"), program_name="t.ngc",
                          program_text=None, options=CompileOptions(force=True))
    assert not res.feasible and res.infeasible["blocks"] >= 1


def test_a_job_error_comes_back_as_the_error_and_the_worker_stays():
    w = worker.start()
    with pytest.raises(AttributeError):
        w.call(compiler._checked, None, ()).result()
    assert worker.start() is w and w.alive()
    assert w.call(len, (1, 2, 3)).result() == 3


def test_an_error_that_does_not_pickle_comes_back_as_a_tiara_error():
    e = worker._portable(MachineFileError("m.toml", "stroke", "bad"))
    assert isinstance(e, TiaraError) and "stroke" in str(e) or "bad" in str(e)
    e = worker._portable(ValueError("plain"))
    assert isinstance(e, ValueError)


def test_a_worker_that_dies_midway_fails_the_compile_leaves_nothing_and_is_replaced(tmp_path):
    blocks = parse_program(TEXT, SETTINGS, name="t.ngc").blocks
    w = worker.start()

    def kill(done, total):
        w.proc.kill()
        w.proc.wait()

    assert worker.start().wait_ready()
    with pytest.raises(worker.WorkerDied):
        compile_program(M, blocks, str(tmp_path / "o.mcap"), program_name="t.ngc",
                        program_text=None, progress=kill)
    assert not list(tmp_path.iterdir())
    assert worker.start() is not w
    _, res = _run(tmp_path, "ok.mcap", blocks, "cartesian")
    assert res.feasible and res.samples > 0


def test_a_short_program_does_not_wait_for_a_worker_still_importing(tmp_path, monkeypatch):
    worker.discard()
    calls = []
    monkeypatch.setattr(worker.Worker, "call", lambda self, *a: calls.append(a))
    _, res = _run(tmp_path, "o.mcap", parse_program(TEXT, SETTINGS).blocks, "cartesian")
    assert res.feasible and calls == []


def test_a_worker_that_does_not_start_leaves_the_work_here(tmp_path, monkeypatch):
    worker.discard()
    init = worker.Worker.__init__

    def dead(self):
        init(self)
        self.proc.kill()
        self.proc.wait()

    monkeypatch.setattr(worker.Worker, "__init__", dead)
    monkeypatch.setattr(compiler, "WORKER_WAIT_SAMPLES", 0)     # every program would wait
    _, res = _run(tmp_path, "o.mcap", parse_program(TEXT, SETTINGS).blocks, "joint")
    assert res.feasible and res.samples > 0
    worker.discard()


def test_a_program_over_the_worker_limit_stops_the_idle_worker(tmp_path, monkeypatch):
    monkeypatch.setattr(compiler, "WORKER_MAX_BLOCKS", 1)
    _, res = _run(tmp_path, "o.mcap", parse_program(TEXT, SETTINGS).blocks, "joint")
    assert res.feasible and worker._worker is None


def test_off_the_main_thread_there_is_no_worker():
    got = []
    t = threading.Thread(target=lambda: got.append(worker.start()))
    t.start()
    t.join()
    assert got == [None]
