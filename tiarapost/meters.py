"""The compile's meters — every sample's FK path deviation and tool-tip feed — and where they
run: in the process's worker (:class:`RemoteMeters`, :mod:`tiarapost.worker`) or on a thread
of this process (:class:`ThreadMeters`). Both pass the chunks through unchanged to the writer
and give the same ``wait()``: (the deviation report's dict, the feed statistics)."""
from __future__ import annotations

from typing import Iterable, Iterator

from .samples import SampleChunk

#: chunks the measurement thread may lag behind the writer (bounds the memory it holds)
MEASURE_QUEUE = 4


def make_meters(machine, blocks, sample_period_s: float) -> tuple:
    """The compile's meters: every sample's FK path deviation and tool-tip feed."""
    from .interp.deviation import DeviationMeter
    from .interp.feedrate import FeedMeter
    from .stream.schema import QUANTUM, quantize

    # measured on the values the stream stores (what the machine is sent), on their grid
    return (DeviationMeter(machine, blocks, stored=lambda x: quantize(x, "position"),
                           grid_mm=QUANTUM["position"]),
            FeedMeter(blocks, sample_period_s))


def collect_meters(meters: tuple) -> tuple[dict, dict]:
    """(The deviation report's dict, the feed statistics) of :func:`make_meters`' meters."""
    deviation, feed = meters
    return deviation.report().to_dict(sample_period_s=feed.T), feed.stats()


class RemoteMeters:
    """The meters in the worker ``worker`` (:mod:`tiarapost.worker`), built there from
    ``args`` (machine, blocks, sample period: values or its :class:`~tiarapost.worker.Ref`);
    each chunk goes to them as it passes."""

    def __init__(self, chunks: Iterable[SampleChunk], worker, args: tuple):
        self.chunks, self.job = chunks, worker.meters(make_meters, args, collect_meters)

    def __iter__(self) -> Iterator[SampleChunk]:
        for c in self.chunks:
            self.job.add(c)
            yield c

    def wait(self):
        return self.job.result()

    def close(self) -> None:
        pass


class ThreadMeters:
    """The meters (:func:`make_meters` of ``args``) on a thread of this process, where the
    worker is not used (see :func:`tiarapost.compiler.compile_program`): each chunk is measured
    there as it passes; at most ``MEASURE_QUEUE`` chunks wait. :meth:`wait` joins the thread
    (re-raising its error) and returns :func:`collect_meters`, :meth:`close` just stops it."""

    def __init__(self, chunks: Iterable[SampleChunk], args: tuple):
        from concurrent.futures import ThreadPoolExecutor

        self.chunks, self.meters = chunks, make_meters(*args)
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="measure")
        self.pending: list = []

    def _measure(self, c: SampleChunk) -> None:
        for m in self.meters:
            m.add_chunk(c)

    def __iter__(self) -> Iterator[SampleChunk]:
        for c in self.chunks:
            self.pending.append(self.pool.submit(self._measure, c))
            while len(self.pending) > MEASURE_QUEUE:
                self.pending.pop(0).result()
            yield c

    def wait(self):
        try:
            while self.pending:
                self.pending.pop(0).result()
            return collect_meters(self.meters)
        finally:
            self.close()
            self.meters = ()

    def close(self) -> None:
        """Stop the worker (after an error elsewhere: queued chunks are dropped)."""
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.pending.clear()
