"""Soak (bounded, ~1 min): hundreds of plays on the simulator with random faults, random
signals at random times and random changes to the stream file while it plays.

Every run ends in the safe state (brakes on, DACs 0, amplifiers off; a stop in the stop
order), with its JSON document and a complete run log, and leaves no temp file; no run
reports ``completed`` having played anything but the verified stream. Seeded: a failure
names its run and what was injected."""
import hashlib
import json
import os
import random
import signal

import numpy as np
import pytest

from tiarapost.cli import main
from tiarapost.commands import play as play_cmd
from tiarapost.runtime.faults import EXPECTED_STOP, KINDS
from tiarapost.runtime.log import RESULT_METADATA
from tiarapost.stream.reader import StreamReader

from .conftest import _chunks, at_rest_shape, stream_meta
from .test_signals import read_log

RUNS = 200
SEED = 13
T = 3e-4
STREAM_S = 2.6              # 8667 samples: three sample chunks of ≤ 4096
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
TAMPER = ("overwrite", "truncate", "swap")


def _write(path, machine_cfg, x0, amp):
    from tiarapost import stream

    n = int(round(STREAM_S / T))
    t = np.arange(n) * T
    shape = at_rest_shape(t, amp)
    meta = stream_meta(machine_cfg, ((x0, x0 + amp),) * 6, program_name="soak")
    stream.write_stream(path, _chunks(x0 + shape[:, None] * np.ones(6)), meta)


def _digest(chunks) -> str:
    h = hashlib.sha256()
    for c in chunks:
        h.update(np.ascontiguousarray(c.position).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def files(tmp_path_factory, machine_cfg):
    d = tmp_path_factory.mktemp("soak")
    _write(d / "good.mcap", machine_cfg, 100.0, 12.0)
    _write(d / "other.mcap", machine_cfg, 100.0, 14.0)    # valid, same start, other path
    with StreamReader(d / "good.mcap") as r:     # sample chunks, as chunks() yields them
        sample_chunks = list(r.chunks())         # (format 3 adds a side chunk before each)
        n_chunks = len(sample_chunks)
        digest = _digest(sample_chunks)
    return d, (d / "good.mcap").read_bytes(), (d / "other.mcap"), n_chunks, digest


def _tamper(kind, path, other):
    if kind == "overwrite":        # in place, same inode: every byte after the first KiB
        with open(path, "r+b") as f:
            f.seek(1024)
            rest = f.read()
            f.seek(1024)
            f.write(bytes(b ^ 0x5A for b in rest))
    elif kind == "truncate":
        os.truncate(path, 1024)
    elif kind == "swap":           # a rename: the open file is the verified one
        tmp = str(path) + ".swap"
        with open(other, "rb") as src, open(tmp, "wb") as dst:
            dst.write(src.read())
        os.replace(tmp, path)


def _safe_at_end(io_log):
    last = {}
    for _t, op, v in io_log:
        last[op] = v
    return last.get("brake_hold") is True and last.get("dac", (0,) * 6) == (0,) * 6 \
        and last.get("amp", (False,) * 6) == (False,) * 6


def _stop_order(io_log, t_stop):
    i = next(k for k, (t, op, v) in enumerate(io_log) if op == "brake_hold" and v is True
             and t >= t_stop - 1e-9)
    return [op for _, op, _ in io_log[i:i + 3]] == ["brake_hold", "dac", "amp"]


def test_soak(files, monkeypatch, capsys, restore_signals):
    d, pristine, other, n_chunks, good_digest = files
    path = d / "good.mcap"
    rng = random.Random(SEED)
    real_make = play_cmd.make
    real_chunks = StreamReader.chunks
    outcomes = {}
    for run in range(RUNS):
        path.write_bytes(pristine)
        inject = {"fault": None, "signal": None, "tamper": None}
        what = rng.random()
        if what < 0.3:
            # early enough that a jam still has > 5 mm (the following-error limit) to go
            inject["fault"] = (rng.choice(KINDS), rng.randrange(6),
                               rng.uniform(0, 0.5 * STREAM_S))
        if 0.2 < what < 0.6:
            inject["signal"] = (rng.choice(SIGNALS), rng.randrange(0, 9500))
        if what > 0.5:
            inject["tamper"] = (rng.choice(TAMPER), rng.randrange(n_chunks))
        state = {"sig_cycle": None, "tampered_at": None, "fed": [], "backend": None}

        def make(*a, **k):
            b = real_make(*a, **k)
            advance = b.advance
            state["backend"] = b
            if inject["signal"] is not None:
                signum, cycle = inject["signal"]

                def advance_then_signal(dt):
                    advance(dt)
                    if b.cycle == cycle:
                        state["sig_cycle"] = cycle
                        signal.raise_signal(signum)
                b.advance = advance_then_signal
            return b

        def chunks(self, *a, **k):
            for j, c in enumerate(real_chunks(self, *a, **k)):
                state["fed"].append(c)
                yield c
                if inject["tamper"] is not None and j == inject["tamper"][1]:
                    state["tampered_at"] = j
                    _tamper(inject["tamper"][0], path, other)
        monkeypatch.setattr(play_cmd, "make", make)
        monkeypatch.setattr(StreamReader, "chunks", chunks)
        log = d / f"run{run}.mcap"
        argv = ["play", str(path), "--json", "--log", str(log)]
        if inject["fault"] is not None:
            kind, axis, at = inject["fault"]
            argv += ["--fault", f"{kind}:axis={axis}:at={at:.4f}"]
        rc = main(argv)
        out = capsys.readouterr().out
        doc = json.loads(out)
        where = f"run {run}: {inject} -> {doc['stopped_by'] or doc['refused']}"
        assert rc in (0, 1), where
        b = state["backend"]
        assert b is not None and _safe_at_end(b.io_log), where
        stops = [e for e in doc["events"] if e["kind"] == "stop"]
        if doc["stopped_by"] is not None:
            assert stops and _stop_order(b.io_log, stops[-1]["t_s"]), where
        meta, events = read_log(log)
        assert meta[RESULT_METADATA]["stopped_by"] == (doc["stopped_by"] or "null"), where
        assert events and events[-1]["kind"] in ("stop", "finished"), where
        assert not [p for p in os.listdir(d) if p.endswith((".tmp", ".part", ".swap"))], where
        os.unlink(log)
        # the outcome the injections demand
        fault_stops = inject["fault"] is not None and EXPECTED_STOP[inject["fault"][0]]
        changed = (inject["tamper"] is not None and inject["tamper"][0] != "swap"
                   and state["tampered_at"] is not None and state["tampered_at"] < n_chunks - 1)
        if doc["completed"]:
            assert not fault_stops and state["sig_cycle"] is None and not changed, where
            assert _digest(state["fed"]) == good_digest, where      # played = verified
        elif not fault_stops and state["sig_cycle"] is None:
            assert changed and doc["stopped_by"] == "stream", where
        if state["sig_cycle"] is not None and not fault_stops and not changed:
            assert doc["stopped_by"] == "estop" or doc["refused"] or doc["completed"], where
        outcomes[doc["stopped_by"] or ("completed" if doc["completed"] else "refused")] = \
            outcomes.get(doc["stopped_by"] or ("completed" if doc["completed"] else "refused"),
                         0) + 1
    # the soak exercised every way to end
    for k in ("completed", "estop", "stream", "limit", "following_error"):
        assert outcomes.get(k, 0) > 0, outcomes


@pytest.fixture
def restore_signals():
    before = {s: signal.getsignal(s) for s in SIGNALS}
    yield
    for s, h in before.items():
        signal.signal(s, h)
