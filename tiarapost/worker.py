"""A second process beside the compile: its feasibility check and its meters, outside our GIL.

A compile is three kinds of work: the feasibility check (every block), the interpolation and
the stream writer (every sample, here), the meters (every sample's FK path deviation and
tool-tip feed). On threads, the Python parts of the check and the meters do not run beside
the interpolation: the threads take the GIL in turns (measured: a 2-core compile's CPU time
equalled its wall time). A forked child would, but on this kind of machine every page either
process writes afterwards costs a copy-on-write fault (≈ 5 µs; 15,000–20,000 faults,
≈ 0.1 s, for a compile of 0.25 s: measured, docs/architecture.md "Processes").

So the process keeps one *worker*: a fresh interpreter (:func:`main` of this module, of this
very package; no shared pages), started once (:func:`start`, which the CLI calls first so
that the worker imports while the program is parsed) and reused by every compile of the
process. A job is a module-level function and its arguments, pickled to the worker (the
machine and the packed blocks, sent once a compile as :class:`Ref` values: ≈ 100 B a block),
run there on a thread of its own:

* :meth:`Worker.call` — one function (the check); :meth:`Job.result` is its return value;
* :meth:`Worker.meters` — meters built in the worker, fed every sample chunk (the fields
  :data:`METER_FIELDS`, as raw bytes over the pipe), then collected.

Messages are tagged with their job's number, so a check and a meter job run at once. A job's
error comes back as the exception (or, if it does not pickle, a :class:`TiaraError` with its
type and message). The worker ignores SIGINT (the compile stops it on its way out) and exits
when this process closes its end of the pipes or dies. Only the main thread uses the worker.
"""
from __future__ import annotations

import atexit
import itertools
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection

import numpy as np

from .errors import NumericalError, TiaraError
from .samples import SampleChunk

#: what the meters read of a chunk (name, dtype); the other fields reach them empty, so a meter
#: that starts to read one fails loudly instead of reading zeros
METER_FIELDS = (("position", np.float64), ("G", np.float64), ("n", np.float64),
                ("block", np.int32))
#: chunks a meter job may hold in the worker before the pipe pushes back
QUEUE_CHUNKS = 6
#: modules the worker imports at start (what the compile's jobs run)
PRELOAD = ("tiarapost.compiler", "tiarapost.check", "tiarapost.interp.deviation",
           "tiarapost.interp.feedrate")
#: pipe buffer asked for (bytes): a chunk's meter fields are ≈ 400 KB (4096 samples × 100 B)
PIPE_BYTES = 1 << 20
#: seconds a long program waits at most for the worker to import (else it runs here)
READY_WAIT_S = 30.0
#: seconds to wait for the worker to exit before it is killed
STOP_WAIT_S = 2.0

_worker: "Worker | None" = None


class WorkerDied(NumericalError):
    """The worker process ended before it answered."""


def available() -> bool:
    """Whether a compile here may use the worker: the main thread (one worker, one user)."""
    return threading.current_thread() is threading.main_thread()


def start() -> "Worker | None":
    """The process's worker, started if need be (``None`` off the main thread)."""
    global _worker
    if not available():
        return None
    if _worker is None or not _worker.alive():
        _worker = Worker()
    return _worker


def discard() -> None:
    """Stop the worker (a compile that failed midway: its jobs are abandoned)."""
    global _worker
    if _worker is not None:
        _worker.stop()
        _worker = None


atexit.register(discard)


def _widen(fd: int) -> None:
    """Give the pipe ``fd`` a buffer of a few chunks (the default 64 KiB holds a sixth of one:
    the writer would wait for the reader at every chunk), as far as the system allows."""
    import fcntl

    size = PIPE_BYTES
    try:
        with open("/proc/sys/fs/pipe-max-size") as f:
            size = min(size, int(f.read()))
    except (OSError, ValueError):
        pass
    try:
        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), size)
    except OSError:
        pass                                    # the default buffer: slower, not wrong


def _portable(exc: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        cls = TiaraError if isinstance(exc, TiaraError) else NumericalError
        return cls(f"{type(exc).__name__}: {exc}")


class Worker:
    """The parent's end of a worker process (see the module docstring)."""

    def __init__(self):
        down_r, down_w = os.pipe()              # to the worker
        up_r, up_w = os.pipe()                  # from it
        for fd in (down_w, up_w):
            _widen(fd)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        # this very tiarapost first (not one in the working directory, which -m or -c put
        # first), so that the jobs' functions are the same code on both sides
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        boot = (f"import sys; sys.path.insert(0, {here!r}); from tiarapost.worker import main; "
                "main(int(sys.argv[1]), int(sys.argv[2]))")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", boot, str(down_r), str(up_w)],
            pass_fds=(down_r, up_w), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, env=env)
        os.close(down_r)
        os.close(up_w)
        self.down = Connection(down_w, readable=False)
        self.up = Connection(up_r, writable=False)
        self.ids = itertools.count(1)           # job 0: the worker's "ready" after imports
        self.answers: dict[int, tuple] = {}
        self._ready = False

    def ready(self) -> bool:
        """Whether the worker has imported what its jobs run (it says so once); False for one
        that died first."""
        if not self._ready:
            try:
                self._ready = self._answer(0, block=False) is not None
            except WorkerDied:
                return False
        return self._ready

    def wait_ready(self, timeout_s: float = READY_WAIT_S) -> bool:
        """:meth:`ready`, waiting up to ``timeout_s`` for it."""
        deadline = time.monotonic() + timeout_s
        while not self.ready() and self.alive() \
                and self.up.poll(max(0.0, deadline - time.monotonic())):
            pass
        return self.ready()

    def alive(self) -> bool:
        return self.proc.poll() is None and not self.down.closed

    def stop(self) -> None:
        """End the worker now: it keeps nothing worth waiting for (one still importing would
        only see the closed pipe when done, ≈ 0.5 s later)."""
        for c in (self.down, self.up):
            c.close()
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()

    def _died(self) -> WorkerDied:
        return WorkerDied(f"the compile's worker process ended (exit code {self.proc.poll()})")

    def _send(self, *msg, data=()) -> None:
        try:
            self.down.send(msg)
            for d in data:
                self.down.send_bytes(d)
        except OSError as exc:
            raise self._died() from exc

    def _answer(self, job: int, block: bool = True):
        """Job ``job``'s answer ``(status, value)``, reading (and keeping) others' meanwhile;
        None if ``block`` is false and it has not come."""
        while job not in self.answers:
            if not block and not self.up.poll():
                return None
            try:
                j, status, value = self.up.recv()
            except (EOFError, OSError) as exc:
                raise self._died() from exc
            self.answers[j] = (status, value)
        return self.answers.pop(job)

    def put(self, value) -> "Ref":
        """``value`` sent to the worker once, to be passed to several jobs as the
        :class:`Ref` returned (a program's blocks go to its check and its meters);
        :meth:`drop` frees it."""
        ref = Ref(next(self.ids))
        self._send("put", ref.key, value)
        return ref

    def drop(self, *refs: "Ref") -> None:
        for r in refs:
            self._send("drop", r.key)

    def call(self, fn, *args) -> "Job":
        """``fn(*args)`` in the worker (``fn``: a module-level function; a :class:`Ref`
        argument is the value it stands for)."""
        job = next(self.ids)
        self._send("call", job, fn, args)
        return Job(self, job)

    def meters(self, make, args: tuple, collect) -> "MeterJob":
        """Meters ``make(*args)`` in the worker, fed by :meth:`MeterJob.add`, then
        ``collect(meters)`` (module-level functions)."""
        job = next(self.ids)
        self._send("meters", job, make, args, collect)
        return MeterJob(self, job)


class Ref:
    """A value held in the worker (:meth:`Worker.put`)."""

    __slots__ = ("key",)

    def __init__(self, key: int):
        self.key = key

    def __reduce__(self):
        return (Ref, (self.key,))


def _resolve(args: tuple, store: dict) -> tuple:
    return tuple(store[a.key] if isinstance(a, Ref) else a for a in args)


class Job:
    """A job's handle: :meth:`ready`, :meth:`result` (re-raising the job's error)."""

    def __init__(self, worker: Worker, job: int):
        self.worker, self.job, self._answer = worker, job, None

    def ready(self) -> bool:
        if self._answer is None:
            self._answer = self.worker._answer(self.job, block=False)
        return self._answer is not None

    def result(self):
        if self._answer is None:
            self._answer = self.worker._answer(self.job)
        status, value = self._answer
        if status == "error":
            raise value
        return value


class MeterJob(Job):
    """A meter job: :meth:`add` each chunk in order, then :meth:`result`."""

    def add(self, c: SampleChunk) -> None:
        if len(c):
            self.worker._send("chunk", self.job, int(c.k0), len(c),
                              data=[np.ascontiguousarray(getattr(c, f), dtype=t)
                                    for f, t in METER_FIELDS])

    def result(self):
        if self._answer is None:
            self.worker._send("end", self.job)
        return super().result()


# ---------------------------------------------------------------------------- the worker side


_EMPTY = np.empty((0, 6))


def _run_meters(job, make, args, collect, chunks: queue.Queue, reply) -> None:
    try:
        meters = make(*args)
        while True:
            c = chunks.get()
            if c is None:
                break
            for m in meters:
                m.add_chunk(c)
        reply(job, "ok", collect(meters))
    except BaseException as exc:
        reply(job, "error", _portable(exc))
        while chunks.get() is not None:     # the rest of the job's chunks: dropped
            pass


def _run_call(job, fn, args, reply) -> None:
    try:
        value = fn(*args)
    except BaseException as exc:
        reply(job, "error", _portable(exc))
        return
    reply(job, "ok", value)


def main(down_fd: int, up_fd: int) -> None:
    """The worker: read jobs and chunks until the parent closes the pipe (any failure of its
    own ends it with exit code 70, which the parent reports as :class:`WorkerDied`)."""
    try:
        _serve(down_fd, up_fd)
    except BaseException:
        os._exit(70)
    os._exit(0)


def _serve(down_fd: int, up_fd: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for name in PRELOAD:
        __import__(name)
    down = Connection(down_fd, writable=False)
    up = Connection(up_fd, readable=False)
    lock = threading.Lock()
    up.send((0, "ok", "ready"))

    def reply(job, status, value) -> None:
        with lock:
            try:
                up.send((job, status, value))
            except OSError:
                pass                        # the parent is gone

    feeds: dict[int, queue.Queue] = {}
    store: dict[int, object] = {}
    try:
        while True:
            msg = down.recv()
            kind, job = msg[0], msg[1]
            if kind == "put":
                store[job] = msg[2]
            elif kind == "drop":
                store.pop(job, None)
            elif kind == "call":
                threading.Thread(target=_run_call, args=(job, msg[2], _resolve(msg[3], store),
                                                         reply),
                                 daemon=True).start()
            elif kind == "meters":
                q = feeds[job] = queue.Queue(QUEUE_CHUNKS)
                threading.Thread(target=_run_meters, daemon=True,
                                 args=(job, msg[2], _resolve(msg[3], store), msg[4], q,
                                       reply)).start()
            elif kind == "chunk":
                k0, n = msg[2], msg[3]
                a = {f: np.frombuffer(down.recv_bytes(), t) for f, t in METER_FIELDS}
                feeds[job].put(SampleChunk(
                    k0=k0, position=a["position"].reshape(n, 6), velocity=_EMPTY,
                    acceleration=_EMPTY, jerk=_EMPTY, block=a["block"], line=a["block"][:0],
                    G=a["G"].reshape(n, 3), n=a["n"].reshape(n, 3)))
            elif kind == "end":
                feeds.pop(job).put(None)
    except (EOFError, OSError):
        pass                                # the parent closed its end, or died

