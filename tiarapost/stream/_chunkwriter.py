"""Setpoint samples to MCAP chunks: records built as numpy rows, compressed on a worker thread.

The per-message Python path of ``mcap.Writer.add_message`` (≈4 µs per call) is the bottleneck for
500,000 messages, so the hot bytes — the Message records of a chunk and their MessageIndex
entries — are built as rows of packed numpy structured arrays (``schema.SETPOINT_RECORD``),
in a ring of record buffers handed to the compression thread without a copy. Each setpoint
chunk has a side chunk before it (/preview and /tool_pose) and, with a scene, a scene chunk
after it; chunks are written in order with their MessageIndex records, and their ChunkIndex
entries kept for the summary (:mod:`.writer`). The scene chunks of :data:`SCENE_BATCH`
setpoint chunks are built together: each is queued in its place and filled in when its batch
is built (so the bytes do not depend on the batch).
"""
from __future__ import annotations

import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import zstandard
from mcap.opcode import Opcode
from mcap.records import ChunkIndex

from ..errors import NumericalError, UsageError
from . import schema as S
from ._records import ChunkIndexes, _chunk_head, _message_index, _setpoint_template

_SP_SIZE = S.SETPOINT_RECORD.itemsize
_POSE_SIZE = S.POSE_RECORD.itemsize
_FIELDS6 = ("position", "velocity", "acceleration", "jerk")

_ROWS_PER_GROUP = 16
_Q24 = np.repeat([S.QUANTUM[f] for f in _FIELDS6], 6)
_Q_ROWS = np.tile(_Q24, _ROWS_PER_GROUP)     # the grid of 16 rows of 24 values side by side
_INV_Q_ROWS = 1.0 / _Q_ROWS
SCENE_BATCH = 8
"""Setpoint chunks whose 3-D scene updates are built in one batch (≈ 200 updates at 20 Hz):
its ≈ 60 small numpy calls cost about as much for 200 updates as for 25 (the scene's thread
CPU a sample, joint raster: 0.14 one chunk at a time, 0.058 batches of 4, 0.047 of 8, 0.047 of
16). Holds the compressed chunks of at most that many setpoint chunks more in the queue
(≈ 0.15 MB each with their indexes)."""


def _scale(X: np.ndarray, factors: np.ndarray) -> None:
    """X (n, 24, C-contiguous) times the per-column ``factors`` (:data:`_Q_ROWS`: 16 rows'
    worth) in place, over rows grouped 16 at a time into long rows (a 384-wide inner loop:
    ≈ 1.4× faster than broadcasting a 24-wide row)."""
    m = X.shape[0] - X.shape[0] % _ROWS_PER_GROUP
    rows = X[:m].reshape(-1, factors.size)
    np.multiply(rows, factors, out=rows)
    X[m:] *= factors[:X.shape[1]]


def _column_extremes(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column max and min of X (n, c). numpy reduces axis 0 of an (n, 24) array one row at
    a time (≈ 5× slower): here over rows grouped 16 at a time into long contiguous rows."""
    n, c = X.shape
    m = n - n % _ROWS_PER_GROUP
    parts = [X[:m].reshape(-1, c * _ROWS_PER_GROUP)] if m else []
    hi = [p.max(axis=0).reshape(-1, c) for p in parts] + [X[m:]]
    lo = [p.min(axis=0).reshape(-1, c) for p in parts] + [X[m:]]
    return np.concatenate(hi).max(axis=0), np.concatenate(lo).min(axis=0)


def _rows_at(buf: np.ndarray, width: int) -> np.ndarray:
    """A writable view of the uint8 ``buf`` whose row ``i`` is ``buf[i:i + width]``: records
    of ``width`` bytes put at byte offsets by one fancy assignment (no index per byte)."""
    return np.lib.stride_tricks.as_strided(buf, (max(buf.size - width + 1, 0), width), (1, 1))


def _compressor(name: str, level: int):
    """``(mcap compression name, bytes -> bytes)`` for ``"zstd"`` (default), ``"lz4"``, ``"none"``."""
    if name == "zstd":
        return "zstd", zstandard.ZstdCompressor(level=level).compress
    if name == "lz4":
        try:
            import lz4.frame
        except ImportError:
            raise UsageError("lz4 compression needs the lz4 package") from None
        return "lz4", lz4.frame.compress
    if name == "none":
        return "", bytes
    raise UsageError(f"unknown chunk compression {name!r} (zstd, lz4 or none)")


class _StreamWriter:
    """Writes the chunks of a stream to ``out`` (``write(bytes)``, ``pos``: the writer's
    ``_Output``), at most ``queue`` chunks built ahead of the one being compressed."""

    def __init__(self, out, meta: S.StreamMeta, codec: tuple, queue: int, scene=None):
        self.out = out
        self.queue_depth = queue + (3 * SCENE_BATCH if scene is not None else 0)
        # queued chunks before the oldest is written: with a scene, room for a batch's
        # chunks (side, setpoint, scene each) whose scene chunks wait for the batch
        self.ring_size = queue + 2   # setpoint record buffers in turn (one reused when compressed)
        self.scene = scene                              # a _scene.SceneTrack, or None
        self.compression, self.compress = codec         # from _compressor
        self.period_ns = meta.period_ns
        self.stride = max(1, int(round(S.PREVIEW_INTERVAL_NS / self.period_ns)))
        self.chunk_indexes = ChunkIndexes()   # packed as they come, not kept as objects
        self.counts = {cid: 0 for cid in (*S.CHANNELS, *(S.SCENE_CHANNELS if scene else ()))}
        # messages written (indexed) per channel
        self.t_end = 0
        self._peak = np.zeros(18)        # max |velocity|, |acceleration|, |jerk| per slide
        self.peaks = {f: self._peak[6 * i:6 * i + 6]
                      for i, f in enumerate(("velocity", "acceleration", "jerk"))}
        self._pose = np.empty(0, S.POSE_RECORD)   # /tool_pose records, constant bytes filled in
        self._ring: list = []
        self._ring_n = 0
        self._ring_at = 0
        self._sp_offsets = np.empty(0, np.uint64)
        self.first = self.last = None
        # compression and CRC run on a worker thread (both release the GIL) while the next
        # chunk is built; chunks are written in order by the calling thread
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-compress")
        self.queue: deque = deque()   # [future, i, t_first, t_last, size, index] per chunk
        self._scene_slots: list = []     # queue entries of the scene chunks not yet built

    def _pack(self, datas: list) -> list[tuple[bytes, int]]:
        return [(self.compress(d), zlib.crc32(d)) for d in datas]

    def close(self) -> None:
        """Write every queued chunk and stop the worker."""
        try:
            while self.queue:
                self._write_next()
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def _buffer(self, n: int) -> list:
        """``[records, future]``: a setpoint record buffer for ≥ ``n`` samples (constant bytes
        filled in) from a ring of ``ring_size`` handed to the worker without a copy; a buffer is
        reused once its compression is done (its future)."""
        if self._ring_n < n:
            self._ring = [None] * self.ring_size
            self._ring_n = n
        i = self._ring_at
        self._ring_at = (i + 1) % self.ring_size
        if self._ring[i] is None:
            first = next((r[0] for r in self._ring if r is not None), None)
            self._ring[i] = [_setpoint_template(self._ring_n) if first is None
                             else first.copy(), None]
        slot = self._ring[i]
        if slot[1] is not None:
            slot[1].result()
        return slot

    def write_chunk(self, k0: int, a: dict[str, np.ndarray], next_block: int | None) -> None:
        """Queue the chunks of the samples ``k0 …`` in ``a`` (a ``Batcher.take`` piece): ``X``
        (n, 24, the four motion fields side by side; scaled in place), ``block``, ``line``,
        ``G``, ``n``."""
        n = a["block"].shape[0]
        t = np.arange(k0 * self.period_ns, (k0 + n) * self.period_ns, self.period_ns,
                      dtype=np.uint64)
        # the 24 values of every sample, on the format's grid (schema.QUANTUM) in one pass;
        # the grids are powers of two, so x·(1/q) is x/q exactly
        X = np.ascontiguousarray(a["X"])   # (a copy from the Batcher: ours)
        _scale(X, _INV_Q_ROWS)             # in grid steps
        np.rint(X, out=X)
        hi, lo = _column_extremes(X)
        peak = np.maximum(hi, -lo)[6:] * _Q24[6:]
        if not np.all(np.isfinite(peak)):
            raise NumericalError(f"write_stream: non-finite velocity, acceleration or jerk in "
                                 f"samples {k0}..{k0 + n - 1}")
        np.maximum(self._peak, peak, out=self._peak)
        blk = np.asarray(a["block"])

        slot = self._buffer(n)
        sp = slot[0][:n]                   # opcode, length, channel, sequence 0, CDR header
        sp["log_time"] = t
        sp["publish_time"] = t
        values = sp.view(S.SETPOINT_VALUES)["values"]
        _scale(X, _Q_ROWS)                 # back to mm (contiguous), then into the records
        np.copyto(values, X)
        sp["block"] = blk
        sp["line"] = a["line"]
        position = values[:, :6]
        if self.first is None:
            self.first = position[0].copy()
        self.last = position[-1].copy()

        on_grid = np.arange((-k0) % self.stride, n, self.stride)   # k ≡ 0 (mod stride)
        pose_at = np.empty(n, bool)                # on the grid, or a block's last sample
        np.not_equal(blk[:-1], blk[1:], out=pose_at[:-1])
        pose_at[-1] = next_block is None or blk[-1] != next_block
        pose_at[on_grid] = True
        pose_sel = np.flatnonzero(pose_at)
        if self._pose.size < pose_sel.size:
            self._pose = np.zeros(n, S.POSE_RECORD)
            self._pose["opcode"] = Opcode.MESSAGE
            self._pose["length"] = _POSE_SIZE - S.RECORD_HEAD_BYTES
            self._pose["channel"] = S.POSE_CHANNEL
            self._pose["cdr"] = S.CDR_LE_HEADER          # sequence 0
        pose = self._pose[:pose_sel.size].copy()
        t_pose = t[pose_sel]
        pose["log_time"] = t_pose
        pose["publish_time"] = t_pose
        pose["g"] = S.quantize(a["G"][pose_sel], "g")     # only the rows sent are quantized
        pose["n"] = S.quantize(a["n"][pose_sel], "n")
        pose["block"] = blk[pose_sel]

        # The side chunk (written before the setpoint chunk): /preview and /tool_pose in time
        # order, a sample's preview before its pose; the setpoint chunk holds /setpoints alone,
        # so its records repeat at a fixed stride (docs/stream-format.md, "Sizes").
        # Every grid sample has a pose, so a pose's record follows the previews up to its own.
        pv = sp[on_grid]
        pv["channel"] = S.PREVIEW_CHANNEL
        has_pv = (pose_sel + k0) % self.stride == 0
        pose_off = (np.arange(pose_sel.size) * _POSE_SIZE
                    + np.cumsum(has_pv) * _SP_SIZE).astype(np.uint64)
        pv_off = pose_off[has_pv] - np.uint64(_SP_SIZE)
        side = np.empty(pose_sel.size * _POSE_SIZE + on_grid.size * _SP_SIZE, np.uint8)
        _rows_at(side, _SP_SIZE)[pv_off] = pv.view(np.uint8).reshape(-1, _SP_SIZE)
        _rows_at(side, _POSE_SIZE)[pose_off] = pose.view(np.uint8).reshape(-1, _POSE_SIZE)
        side_index = ((S.PREVIEW_CHANNEL, t[on_grid], pv_off),
                      (S.POSE_CHANNEL, t_pose, pose_off))
        if self._sp_offsets.size < n:
            self._sp_offsets = np.arange(n, dtype=np.uint64) * np.uint64(_SP_SIZE)
        slot[1] = self._queue([(side, side_index),
                               (memoryview(sp.view(np.uint8)),
                                ((S.SETPOINT_CHANNEL, t, self._sp_offsets[:n]),))])
        if self.scene is not None:
            self.scene.take(k0, {"block": blk, "position": position, "G": a["G"], "n": a["n"]})
            entry = [None] * 6               # its scene chunk, filled in by _build_scene
            self._scene_slots.append(entry)
            self.queue.append(entry)
            if self.scene.pending() >= SCENE_BATCH:
                self._build_scene()

    def _build_scene(self) -> None:
        """Build the scene chunks of the setpoint chunks taken and queue them in their places
        (an empty one: ``False``, nothing written)."""
        built = self.scene.build()
        entries = iter(self._submit([x for x in built if x is not None]))
        for slot, extra in zip(self._scene_slots, built):
            slot[:] = [False] * 6 if extra is None else next(entries)
        self._scene_slots = []

    def _submit(self, chunks: list) -> list[list]:
        """Compress the chunks ``[(data, index)]`` on the worker, one task for all (a task
        costs ≈ 10–30 µs of this thread's time): ``data`` a chunk's records, bytes or a uint8
        buffer left untouched until the future is done; ``index`` its ``(channel, log times,
        offsets)``. Returns their queue entries."""
        future = self.pool.submit(self._pack, [data for data, _index in chunks]) if chunks else None
        entries = []
        for i, (data, index) in enumerate(chunks):
            t_first = min(int(tt[0]) for _c, tt, _o in index if tt.size)   # sorted per channel
            t_last = max(int(tt[-1]) for _c, tt, _o in index if tt.size)
            entries.append([future, i, t_first, t_last, len(data), index])
        return entries

    def _queue(self, chunks: list):
        """Queue chunks (:meth:`_submit`), writing the oldest ones beyond the queue's depth.
        Returns their future."""
        entries = self._submit(chunks)
        self.queue.extend(entries)
        while len(self.queue) > self.queue_depth:
            self._write_next()
        return entries[0][0]

    def _write_next(self) -> None:
        """Write the oldest queued chunk (waiting for its compression) and its message indexes."""
        if self.queue[0][0] is None:         # a scene chunk whose batch is not built yet
            self._build_scene()
        future, i, t_first, t_last, size, index = self.queue.popleft()
        if future is False:                  # no scene chunk after this setpoint chunk
            return
        compressed, crc = future.result()[i]
        head = _chunk_head(t_first, t_last, size, crc, self.compression, len(compressed))
        start = self.out.pos
        self.out.write(head)
        self.out.write(compressed)              # not copied into a record buffer
        mi_start = self.out.pos
        offsets = {}
        for cid, times, offs in index:
            if times.size:
                offsets[cid] = self.out.pos
                self.out.write(_message_index(cid, times, offs))
                self.counts[cid] += int(times.size)
        self.chunk_indexes.append(ChunkIndex(
            message_start_time=t_first, message_end_time=t_last,
            chunk_start_offset=start, chunk_length=mi_start - start,
            message_index_offsets=offsets, message_index_length=self.out.pos - mi_start,
            compression=self.compression, compressed_size=len(compressed),
            uncompressed_size=size))
        self.t_end = max(self.t_end, t_last)
