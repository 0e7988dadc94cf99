"""Setpoint stream writer: whole MCAP chunks assembled with numpy, one file written atomically.

The per-message Python path of ``mcap.Writer.add_message`` (≈4 µs per call) is the bottleneck for
500,000 messages, so the hot bytes — the Message records of a chunk and their MessageIndex
entries — are built as rows of packed numpy structured arrays (``schema.SETPOINT_RECORD``),
in a ring of record buffers handed to the compression thread without a copy. The Chunk
record's head and the ChunkIndex records are packed here (byte for byte the library's, tested:
the compressed data is not copied into a record buffer); every other record (Header, Schema,
Channel, Metadata, Attachment, their indexes, Statistics, SummaryOffset, DataEnd, Footer) is
serialised by the ``mcap`` library's record classes. Unlike ``mcap.Writer`` this writer always
fills in the data-section CRC.
"""
from __future__ import annotations

import os
import struct
import zlib
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, ChunkIndex, DataEnd,
                          Footer, Header, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from .. import __version__
from ..errors import NumericalError, UsageError
from ..outputs import atomic_output
from ..samples import SampleChunk
from . import schema as S
from .batch import Batcher

CHUNK_SAMPLES = 4096  # setpoint samples per MCAP chunk: ≈1 MiB uncompressed, ≈1.2 s of motion
ZSTD_LEVEL = 1        # docs/stream-format.md has the level/speed/size measurements
COMPRESS_QUEUE = 3    # chunks built ahead of the one being compressed (bounds memory)
_RING = COMPRESS_QUEUE + 2  # setpoint record buffers in turn (one is reused when compressed)
_SP_SIZE = S.SETPOINT_RECORD.itemsize
_POSE_SIZE = S.POSE_RECORD.itemsize
_FIELDS6 = ("position", "velocity", "acceleration", "jerk")


@dataclass(frozen=True)
class WriteSummary:
    """What :func:`write_stream` wrote.

    Attributes
    ----------
    path : str
    samples : int
        Number of ``/setpoints`` messages.
    duration_s : float
        ``(samples − 1) * T_s``: time from the first sample to the last (docs/interpolation.md).
    bytes : int
        File size.
    peak_jerk_mm_s3, peak_accel_mm_s2, peak_vel_mm_s : ndarray, shape (6,)
        max |jerk|, |acceleration|, |velocity| per slide over the stream.
    first_position_mm, last_position_mm : ndarray, shape (6,)
    chunks : int
        Number of MCAP chunks.
    """

    path: str
    samples: int
    duration_s: float
    bytes: int
    peak_jerk_mm_s3: np.ndarray
    peak_accel_mm_s2: np.ndarray
    peak_vel_mm_s: np.ndarray
    first_position_mm: np.ndarray
    last_position_mm: np.ndarray
    chunks: int


_Q24 = np.repeat([S.QUANTUM[f] for f in _FIELDS6], 6)
_INV_Q24 = 1.0 / _Q24


_ROWS_PER_GROUP = 16


def _column_extremes(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-column max and min of X (n, c). numpy reduces axis 0 of an (n, 24) array one row at
    a time (≈ 5× slower): here over rows grouped 16 at a time into long contiguous rows."""
    n, c = X.shape
    m = n - n % _ROWS_PER_GROUP
    parts = [X[:m].reshape(-1, c * _ROWS_PER_GROUP)] if m else []
    hi = [p.max(axis=0).reshape(-1, c) for p in parts] + [X[m:]]
    lo = [p.min(axis=0).reshape(-1, c) for p in parts] + [X[m:]]
    return np.concatenate(hi).max(axis=0), np.concatenate(lo).min(axis=0)


def _setpoint_template(n: int) -> np.ndarray:
    """``n`` /setpoints records with their constant bytes filled in (format 3: sequence 0)."""
    sp = np.zeros(n, S.SETPOINT_RECORD)
    sp["opcode"] = Opcode.MESSAGE
    sp["length"] = _SP_SIZE - S.RECORD_HEAD_BYTES
    sp["channel"] = S.SETPOINT_CHANNEL
    sp["cdr"] = S.CDR_LE_HEADER
    return sp


def _record(rec) -> bytes:
    """Serialise one mcap record with the library's own writer code."""
    b = RecordBuilder()
    rec.write(b)
    return b.end()


class _Output:
    """The open temp file, tracking its length and the running data-section CRC."""

    def __init__(self, f):
        self.f = f
        self.pos = 0
        self.crc = 0

    def write(self, data) -> None:
        self.f.write(data)
        self.crc = zlib.crc32(data, self.crc)
        self.pos += len(data)


def _message_index(channel: int, log_time: np.ndarray, offset: np.ndarray) -> bytes:
    """A MessageIndex record (opcode 0x07) built from arrays instead of per-entry struct calls."""
    entries = np.empty(log_time.shape[0], S.MESSAGE_INDEX_ENTRY)
    entries["log_time"] = log_time
    entries["offset"] = offset
    n = entries.nbytes
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + n, channel, n) + entries.tobytes()


class _StreamWriter:
    def __init__(self, out: _Output, meta: S.StreamMeta, compression: str, level: int,
                 scene=None):
        self.out = out
        self.scene = scene                              # a _scene.SceneTrack, or None
        self.compression, self.compress = _compressor(compression, level)
        self.period_ns = meta.period_ns
        self.stride = max(1, int(round(S.PREVIEW_INTERVAL_NS / self.period_ns)))
        self.chunk_indexes: list[ChunkIndex] = []
        self.counts = {cid: 0 for cid in (*S.CHANNELS, *(S.SCENE_CHANNELS if scene else ()))}
        # messages written (indexed) per channel
        self.t_end = 0
        self.peaks = {f: np.zeros(6) for f in ("jerk", "acceleration", "velocity")}
        self._ring: list = []
        self._ring_n = 0
        self._ring_at = 0
        self._sp_offsets = np.empty(0, np.uint64)
        self.first = self.last = None
        # compression and CRC run on a worker thread (both release the GIL) while the next
        # chunk is built; chunks are written in order by the calling thread
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-compress")
        self.queue: deque = deque()

    def _pack(self, data: bytes) -> tuple[bytes, int]:
        return self.compress(data), zlib.crc32(data)

    def close(self) -> None:
        """Write every queued chunk and stop the worker."""
        try:
            while self.queue:
                self._write_next()
        finally:
            self.pool.shutdown(wait=True, cancel_futures=True)

    def _buffer(self, n: int) -> list:
        """``[records, future]``: a setpoint record buffer for ≥ ``n`` samples (constant bytes
        filled in) from a ring of ``_RING`` handed to the worker without a copy; a buffer is
        reused once its compression is done (its future)."""
        if self._ring_n < n:
            self._ring = [None] * _RING
            self._ring_n = n
        i = self._ring_at
        self._ring_at = (i + 1) % _RING
        if self._ring[i] is None:
            first = next((r[0] for r in self._ring if r is not None), None)
            self._ring[i] = [_setpoint_template(self._ring_n) if first is None
                             else first.copy(), None]
        slot = self._ring[i]
        if slot[1] is not None:
            slot[1].result()
        return slot

    def write_chunk(self, k0: int, a: dict[str, np.ndarray], next_block: int | None) -> None:
        """Queue the chunks of the samples ``k0 …`` in ``a``: ``X`` (n, 24, the four motion
        fields side by side; or ``position`` … ``jerk``), ``block``, ``line``, ``G``, ``n``."""
        n = a["block"].shape[0]
        k = np.arange(k0, k0 + n, dtype=np.uint64)
        t = k * np.uint64(self.period_ns)
        # the 24 values of every sample, on the format's grid (schema.QUANTUM) in one pass;
        # the grids are powers of two, so x·(1/q) is x/q exactly
        X = a.get("X")
        if X is None:
            X = np.concatenate([a[f] for f in _FIELDS6], axis=1, dtype=float)
        X *= _INV_Q24                      # in grid steps (a copy from the Batcher: ours)
        np.rint(X, out=X)
        hi, lo = _column_extremes(X)
        peak = np.maximum(hi, -lo)[6:] * _Q24[6:]
        if not np.all(np.isfinite(peak)):
            raise NumericalError(f"write_stream: non-finite velocity, acceleration or jerk in "
                                 f"samples {k0}..{k0 + n - 1}")
        for i, f in enumerate(("velocity", "acceleration", "jerk")):
            np.maximum(self.peaks[f], peak[6 * i:6 * i + 6], out=self.peaks[f])
        blk = np.asarray(a["block"])

        slot = self._buffer(n)
        sp = slot[0][:n]                   # opcode, length, channel, sequence 0, CDR header
        sp["log_time"] = t
        sp["publish_time"] = t
        values = sp.view(S.SETPOINT_VALUES)["values"]
        np.multiply(X, _Q24, out=values)   # back to mm, straight into the records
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
        pose = np.empty(pose_sel.size, S.POSE_RECORD)
        pose["opcode"] = Opcode.MESSAGE
        pose["length"] = _POSE_SIZE - S.RECORD_HEAD_BYTES
        pose["channel"] = S.POSE_CHANNEL
        pose["sequence"] = 0
        pose["log_time"] = t[pose_sel]
        pose["publish_time"] = t[pose_sel]
        pose["cdr"] = S.CDR_LE_HEADER
        pose["g"] = S.quantize(a["G"][pose_sel], "g")     # only the rows sent are quantized
        pose["n"] = S.quantize(a["n"][pose_sel], "n")
        pose["block"] = blk[pose_sel]

        # The side chunk (written before the setpoint chunk): /preview and /tool_pose in time
        # order, a sample's preview before its pose; the setpoint chunk holds /setpoints alone,
        # so its records repeat at a fixed stride (docs/stream-format.md, "Sizes").
        pv = sp[on_grid]
        pv["channel"] = S.PREVIEW_CHANNEL
        key = np.concatenate([on_grid * 2, pose_sel * 2 + 1])
        order = np.argsort(key, kind="stable")
        is_pose = order >= on_grid.size
        size = np.where(is_pose, _POSE_SIZE, _SP_SIZE)
        off = np.concatenate([[0], np.cumsum(size)[:-1]])
        side = np.empty(int(size.sum()), np.uint8)
        side[(off[~is_pose][:, None] + np.arange(_SP_SIZE)).ravel()] = pv.view(np.uint8)
        side[(off[is_pose][:, None] + np.arange(_POSE_SIZE)).ravel()] = pose.view(np.uint8)
        off = off.astype(np.uint64)
        side_index = ((S.PREVIEW_CHANNEL, t[on_grid], off[~is_pose]),
                      (S.POSE_CHANNEL, t[pose_sel], off[is_pose]))
        self._queue(side, side_index)
        if self._sp_offsets.size < n:
            self._sp_offsets = np.arange(n, dtype=np.uint64) * np.uint64(_SP_SIZE)
        slot[1] = self._queue(memoryview(sp.view(np.uint8)),
                              ((S.SETPOINT_CHANNEL, t, self._sp_offsets[:n]),))
        if self.scene is not None:
            extra = self.scene.chunk(k0, {"block": blk, "position": position, "G": a["G"],
                                          "n": a["n"]})
            if extra is not None:
                self._queue(*extra)

    def _queue(self, data, index):
        """Compress ``data`` (a chunk's records: bytes or a uint8 buffer, left untouched until
        its future is done) on the worker; ``index``: its ``(channel, log times, offsets)``.
        Returns the future."""
        t_first = min(int(tt[0]) for _c, tt, _o in index if tt.size)   # times sorted per channel
        t_last = max(int(tt[-1]) for _c, tt, _o in index if tt.size)
        future = self.pool.submit(self._pack, data)
        self.queue.append((future, t_first, t_last, len(data), index))
        while len(self.queue) > COMPRESS_QUEUE:
            self._write_next()
        return future

    def _write_next(self) -> None:
        """Write the oldest queued chunk (waiting for its compression) and its message indexes."""
        future, t_first, t_last, size, index = self.queue.popleft()
        compressed, crc = future.result()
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


def _chunk_head(t_first: int, t_last: int, size: int, crc: int, compression: str,
                data_len: int) -> bytes:
    """A Chunk record (opcode 0x06) up to its compressed records, byte for byte what
    ``mcap.records.Chunk.write`` gives (tested), so the data need not be copied into it."""
    comp = compression.encode()
    body = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + data_len
    return (_CHUNK_HEAD.pack(Opcode.CHUNK, body, t_first, t_last, size, crc, len(comp))
            + comp + struct.pack("<Q", data_len))


_CHUNK_HEAD = struct.Struct("<BQQQQII")


def _chunk_index_record(ci: ChunkIndex) -> bytes:
    """A ChunkIndex record (opcode 0x08), byte for byte ``ChunkIndex.write``'s (tested): one
    ``struct.pack`` instead of a dozen builder calls per chunk in the summary."""
    comp = ci.compression.encode()
    offs = ci.message_index_offsets
    n = len(offs)
    body = 8 * 4 + 4 + 10 * n + 8 + 4 + len(comp) + 16
    fmt = f"<BQQQQQI{'HQ' * n}QI{len(comp)}sQQ"
    flat = [x for kv in offs.items() for x in kv]
    return struct.pack(fmt, Opcode.CHUNK_INDEX, body, ci.message_start_time,
                       ci.message_end_time, ci.chunk_start_offset, ci.chunk_length, 10 * n,
                       *flat, ci.message_index_length, len(comp), comp, ci.compressed_size,
                       ci.uncompressed_size)


def _write_big_metadata(out: _Output, name: str, values: dict[str, str]) -> int:
    """A Metadata record (opcode 0x0C: name, then the string map) written value by value:
    the per-block record of a 1M-block program is ≈ 80 MB of JSON, which ``Metadata.write``
    would hold twice more (its record buffer and the bytes of it). Returns the record's length
    (the reader parses it with the library's ``Metadata.read``)."""
    enc_name = name.encode()
    sizes = {k: len(k.encode()) + len(v.encode()) + 8 for k, v in values.items()}
    map_len = sum(sizes.values())
    body = 4 + len(enc_name) + 4 + map_len
    out.write(struct.pack("<BQI", Opcode.METADATA, body, len(enc_name)) + enc_name
              + struct.pack("<I", map_len))
    for k, v in values.items():
        kb, vb = k.encode(), v.encode()
        out.write(struct.pack("<I", len(kb)) + kb + struct.pack("<I", len(vb)))
        out.write(vb)
    return 9 + body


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


def _summary(out: _Output, w: _StreamWriter, metadata: list[MetadataIndex],
             attachments: list[AttachmentIndex]) -> None:
    """DataEnd (with the data-section CRC), the summary section, Footer (with summary CRC), magic."""
    out.write(_record(DataEnd(data_section_crc=out.crc)))
    summary_start = out.pos
    schemas, channels = _schemas_channels(w.scene is not None)
    groups: list[tuple[int, list]] = [
        (Opcode.SCHEMA, schemas),
        (Opcode.CHANNEL, channels),
        (Opcode.STATISTICS, [Statistics(
            message_count=sum(w.counts.values()), schema_count=len(schemas),
            channel_count=len(channels), attachment_count=len(attachments),
            metadata_count=len(metadata), chunk_count=len(w.chunk_indexes),
            message_start_time=0, message_end_time=w.t_end,
            channel_message_counts={c: v for c, v in w.counts.items() if v})]),
        (Opcode.CHUNK_INDEX, w.chunk_indexes),
        (Opcode.ATTACHMENT_INDEX, attachments),
        (Opcode.METADATA_INDEX, metadata),
    ]
    body = bytearray()
    offsets = []
    for opcode, recs in groups:
        write = _chunk_index_record if opcode == Opcode.CHUNK_INDEX else _record
        group = b"".join(write(r) for r in recs)
        if group:
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(body),
                                         group_length=len(group)))
            body += group
    summary_offset_start = summary_start + len(body)
    body += b"".join(_record(o) for o in offsets)
    footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                              summary_offset_start)
    crc = zlib.crc32(footer_head, zlib.crc32(body))
    out.write(bytes(body))
    out.write(_record(Footer(summary_start=summary_start,
                             summary_offset_start=summary_offset_start, summary_crc=crc)))
    out.write(MCAP0_MAGIC)


def _schemas_channels(scene: bool) -> tuple[list[Schema], list[Channel]]:
    """The format's Schema and Channel records (with the optional 3-D scene's)."""
    schemas = [Schema(id=i, name=nm, encoding=S.SCHEMA_ENCODING, data=txt)
               for i, (nm, txt) in S.SCHEMAS.items()]
    channels = [Channel(id=i, topic=tp, message_encoding=S.MESSAGE_ENCODING, schema_id=sid,
                        metadata={}) for i, (tp, sid) in S.CHANNELS.items()]
    if scene:
        schemas += [Schema(id=i, name=nm, encoding=S.SCENE_SCHEMA_ENCODING, data=txt)
                    for i, (nm, txt) in S.scene_schemas().items()]
        channels += [Channel(id=i, topic=tp, message_encoding=S.SCENE_MESSAGE_ENCODING,
                             schema_id=sid, metadata={})
                     for i, (tp, sid) in S.SCENE_CHANNELS.items()]
    return schemas, channels


def _write(f, chunks: Iterable[SampleChunk], meta: S.StreamMeta, program_text: bytes | None,
           progress: Callable[[int, int], None] | None, finish: Callable[[], dict] | None,
           compression: str, level: int, scene_machine=None) -> _StreamWriter:
    out = _Output(f)
    out.write(MCAP0_MAGIC)
    out.write(_record(Header(profile=S.PROFILE, library=f"tiarapost/{__version__}")))
    schemas, channels = _schemas_channels(scene_machine is not None)
    for rec in (*schemas, *channels):
        out.write(_record(rec))
    scene = None
    if scene_machine is not None:
        from ._scene import SceneTrack

        scene = SceneTrack(scene_machine, meta.period_ns)
    w = _StreamWriter(out, meta, compression, level, scene)
    batch = Batcher()
    try:
        for c in chunks:
            batch.add(c)
            while batch.pending() > CHUNK_SAMPLES:  # keep >= 1 sample of look-ahead
                k0, piece = batch.take(CHUNK_SAMPLES)
                w.write_chunk(k0, piece, batch.next_block())
                if progress is not None:
                    progress(batch.k0, int(piece["block"][-1]))
        if batch.pending():
            k0, piece = batch.take(batch.pending())
            w.write_chunk(k0, piece, None)
            if progress is not None:
                progress(batch.k0, int(piece["block"][-1]))
    finally:
        w.close()

    samples = w.counts[S.SETPOINT_CHANNEL]
    if finish is not None:
        extra = finish()
        if not isinstance(extra, dict):
            raise UsageError("write_stream: finish() must return a dict")
        meta = replace(meta, extra=dict(extra))
    metadata, attachments = [], []
    offset = out.pos
    rec = _record(Metadata(name=S.METADATA_NAME, metadata=S.meta_to_record(meta, samples)))
    out.write(rec)
    metadata.append(MetadataIndex(offset=offset, length=len(rec), name=S.METADATA_NAME))
    per_block = S.split_per_block(meta.extra)[1]
    if per_block:
        offset = out.pos
        length = _write_big_metadata(out, S.BLOCKS_NAME, per_block)
        metadata.append(MetadataIndex(offset=offset, length=length, name=S.BLOCKS_NAME))
    if program_text is not None:
        att = Attachment(create_time=0, log_time=0, name=meta.program_name or "program",
                         media_type=S.ATTACHMENT_MEDIA_TYPE, data=bytes(program_text))
        offset = out.pos
        rec = _record(att)
        out.write(rec)
        attachments.append(AttachmentIndex(
            offset=offset, length=len(rec), create_time=0, log_time=0,
            data_size=len(att.data), name=att.name, media_type=att.media_type))
    _summary(out, w, metadata, attachments)
    return w


def write_stream(path, chunks: Iterable[SampleChunk], meta: S.StreamMeta,
                 program_text: bytes | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 finish: Callable[[], dict] | None = None,
                 *, compression: str = "zstd", zstd_level: int = ZSTD_LEVEL,
                 scene_machine=None) -> WriteSummary:
    """Write a setpoint stream to ``path`` atomically (:func:`tiarapost.outputs.atomic_output`:
    a temp file in the same directory, renamed, with the umask's permissions).

    Parameters
    ----------
    path : str or PathLike
    chunks : iterable of SampleChunk
        Contiguous samples starting at k0 = 0; consumed once, chunk by chunk (memory bounded).
    meta : StreamMeta
        Stored as the ``"tiarapost"`` Metadata record (``tiarapost_version`` is filled in).
    program_text : bytes, optional
        The source program, stored as an attachment named ``meta.program_name``.
    progress : callable(int, int), optional
        Called after each MCAP chunk with the number of samples written so far and the block
        index of the last of them.
    finish : callable() -> dict, optional
        Called once after the last sample (before the metadata is written); its dict replaces
        ``meta.extra`` (the compiler's summary, e.g. path deviation known only at the end).
    compression : {"zstd", "lz4", "none"}
        Chunk compression (default zstd at ``zstd_level``).
    scene_machine : Machine, optional
        Also write the machine for Foxglove's 3-D panel (``/scene``, ``/tf``; docs/foxglove.md)
        from the commanded samples, in chunks of their own.

    Returns
    -------
    WriteSummary

    Raises
    ------
    UsageError
        Malformed or non-contiguous SampleChunks.
    NumericalError
        A non-finite sample.
    OutputError
        ``path`` is not a regular file (a directory, device, FIFO) or cannot be written
        (:mod:`tiarapost.outputs`). On any error, or a signal, the temp file is removed and
        ``path`` is left untouched.
    """
    path = os.fspath(path)
    if meta.period_ns <= 0:
        raise UsageError(f"write_stream: sample period {meta.sample_period_s!r} s is not positive")
    if not meta.tiarapost_version:
        meta = replace(meta, tiarapost_version=__version__)
    _compressor(compression, zstd_level)  # UsageError before any file is created
    with atomic_output(path, "wb", what="stream", buffering=1 << 20) as f:
        w = _write(f, chunks, meta, program_text, progress, finish, compression, zstd_level,
                   scene_machine)
    samples = w.counts[S.SETPOINT_CHANNEL]
    empty = np.zeros(6)
    return WriteSummary(
        path=path, samples=samples, duration_s=max(samples - 1, 0) * meta.period_ns * 1e-9,
        bytes=os.path.getsize(path), peak_jerk_mm_s3=w.peaks["jerk"],
        peak_accel_mm_s2=w.peaks["acceleration"], peak_vel_mm_s=w.peaks["velocity"],
        first_position_mm=w.first if w.first is not None else empty,
        last_position_mm=w.last if w.last is not None else empty,
        chunks=len(w.chunk_indexes))
