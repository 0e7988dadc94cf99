"""Where embarrassingly parallel work runs: in this process, or on a Dask cluster.

One protocol, :class:`Executor`: ``map(fn, items)`` yields ``fn(item)`` for every item *in the
order of the items* (so a reduction over the results is the same on every executor and the
results are bit-for-bit those of the serial path), calling ``progress(done, total)`` as results
arrive. Two implementations:

* :class:`SerialExecutor` — a plain loop (the reference; tests compare against it);
* :class:`DaskExecutor` — ``dask.distributed``: a ``LocalCluster`` of ``workers`` processes
  (one thread each; the numpy work holds the GIL too long for threads) started for the job and
  shut down after it, or a running scheduler at ``scheduler`` (``tcp://host:8786``).

Ctrl-C (or SIGTERM, which the CLI turns into the same exception) cancels every pending task,
kills the local workers (:func:`_kill_workers`), closes the client and shuts a local cluster
down, so no worker process outlives the command.
"""
from __future__ import annotations

import logging
import os
import signal
import threading
import warnings
from contextlib import contextmanager
from typing import Callable, Iterable, Iterator, Protocol

from ..errors import UsageError

#: seconds to wait for a scheduler given by --scheduler before saying it cannot be reached
CONNECT_TIMEOUT_S = 10.0
#: seconds the client and a local cluster get to close
CLOSE_TIMEOUT_S = 20.0
INSTALL_HINT = "pip install 'tiarapost[scale]' (dask.distributed)"
#: The nanny starts its workers with ``MALLOC_TRIM_THRESHOLD_=65536``; setting it at all turns
#: off glibc's adaptive mmap threshold, so every large numpy temporary of the IK kernels is a
#: fresh mmap/munmap and its pages fault in again: a third of a worker's time went to the kernel
#: (1 worker ran at 0.6× this process). Unset, the worker allocates as this process does.
#: (``dask worker`` on other machines: docs/scale-out.md.)
LOCAL_WORKER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


class ClusterError(UsageError):
    """The cluster cannot be used: scheduler unreachable, dask not installed (exit 2)."""


class Executor(Protocol):
    """Runs ``fn`` over items; results in item order."""

    workers: int

    def map(self, fn: Callable, items: Iterable, progress: Callable | None = None) -> Iterator:
        ...

    def close(self) -> None:
        ...


class SerialExecutor:
    """In this process, one item after another."""

    workers = 1

    def map(self, fn, items, progress=None):
        items = list(items)
        for i, item in enumerate(items):
            r = fn(item)
            if progress is not None:
                progress(i + 1, len(items))
            yield r

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class DaskExecutor:
    """On ``dask.distributed``: a LocalCluster of ``workers`` processes, or ``scheduler``."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 timeout_s: float | None = None):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ClusterError(f"Dask is not installed: {INSTALL_HINT}") from None
        self.cluster = None
        self.client = None
        # distributed's loggers in this process stay quiet while the executor lives: a nanny
        # silences them only until it closes, and the scheduler may still log (a traceback
        # at INFO) as it closes after the nannies
        log = logging.getLogger("distributed")
        self._log_level = log.level
        log.setLevel(logging.CRITICAL)
        self.timeout_s = timeout_s
        """Give up (TimeoutError) when no result arrives for this long; ``None``: wait."""
        with _signals_deferred() as pending:
            try:
                self._connect(Client, LocalCluster, workers, scheduler)
            except BaseException:
                self.close(force=True)
                raise
        if pending:   # Ctrl-C or SIGTERM while the cluster was starting: shut it down, then stop
            self.close(force=True)
            _raise_for(pending[0])
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def _connect(self, Client, LocalCluster, workers, scheduler) -> None:
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"cannot reach the Dask scheduler at {scheduler}: "
                                   f"{exc}") from None
            except ValueError as exc:
                raise ClusterError(f"--scheduler {scheduler!r}: {exc}") from None
        else:
            n = int(workers or os.cpu_count() or 1)
            with warnings.catch_warnings():   # its HTTP health port moves if 8787 is taken
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                self.cluster = self._local(LocalCluster, n)
            self.client = Client(self.cluster)

    @staticmethod
    def _local(LocalCluster, n: int):
        import dask

        with dask.config.set(LOCAL_WORKER_CONFIG):
            return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                dashboard_address=None, host="127.0.0.1",
                                silence_logs=logging.CRITICAL)

    def map(self, fn, items, progress=None):
        from distributed import as_completed

        items = list(items)
        futures = self.client.map(fn, items, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        done = {}
        nxt = 0
        try:
            for count, fut in enumerate(as_completed(futures, timeout=self.timeout_s), start=1):
                done[index[fut.key]] = fut.result()
                fut.release()
                if progress is not None:
                    progress(count, len(items))
                while nxt in done:         # yield in item order as soon as possible
                    yield done.pop(nxt)
                    nxt += 1
        except BaseException:
            try:
                self.client.cancel(futures)
            except Exception:  # noqa: BLE001 - the cluster may be going; close() follows
                pass
            raise

    def close(self, force: bool = False) -> None:
        """Close the client and shut a local cluster down. ``force`` (after Ctrl-C, a signal or
        an error): the local workers are killed first — a worker busy in a long task would
        otherwise hold the cluster's orderly shutdown for as long as the task runs."""
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        if force and cluster is not None:
            with _signals_deferred():       # a second Ctrl-C must not cut this short
                _kill_workers(cluster)
        try:
            if client is not None:
                client.close(timeout=CLOSE_TIMEOUT_S)
            if cluster is not None:
                cluster.close(timeout=CLOSE_TIMEOUT_S)
        finally:
            if hasattr(self, "_log_level"):
                logging.getLogger("distributed").setLevel(self._log_level)
                del self._log_level

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        self.close(force=exc_type is not None)


def _kill_workers(cluster) -> None:
    """SIGKILL every worker process of a LocalCluster. Each nanny is told first that its worker
    is going for good: a nanny whose worker dies otherwise starts a new one, and closing the
    cluster then waits until that worker has started (imported numpy, tiarapost, joined the
    scheduler) before stopping it — seconds, or a minute on a loaded machine, and a worker born
    after the command's last look at its children."""
    nannies = list(getattr(cluster, "workers", {}).values())
    for nanny in nannies:
        close_gracefully = getattr(nanny, "close_gracefully", None)
        if close_gracefully is not None:
            close_gracefully(reason="tiarapost-cancel")
    for nanny in nannies:
        proc = getattr(getattr(nanny, "process", None), "process", None)
        pid = getattr(proc, "pid", None)
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


@contextmanager
def _signals_deferred():
    """While a cluster starts, a terminating signal is recorded instead of raised: raised in
    the middle of ``LocalCluster()`` it would leave worker processes that nothing owns."""
    pending: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return
    sigs = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
    old = {s: signal.signal(s, lambda signum, frame: pending.append(signum)) for s in sigs}
    try:
        yield pending
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _raise_for(signum: int):
    from ..errors import Terminated

    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def add_executor_arguments(parser) -> None:
    """--workers N, --scheduler ADDRESS (docs/scale-out.md)."""
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="run on a local Dask cluster of N worker processes (0: in this "
                             "process; default: in this process unless --scheduler is given)")
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on the running Dask scheduler at ADDRESS (tcp://host:8786)")


def executor_from_args(args):
    """The executor the command line asks for (a context manager)."""
    workers = getattr(args, "workers", None)
    scheduler = getattr(args, "scheduler", None)
    if workers is not None and workers < 0:
        raise UsageError(f"--workers must be ≥ 0, got {workers}")
    if scheduler and workers:
        raise UsageError("--workers starts a local cluster; --scheduler uses a running one: "
                         "give one of them")
    if scheduler or workers:
        return DaskExecutor(workers=workers, scheduler=scheduler)
    return SerialExecutor()
