"""Setpoint stream reader: summary-indexed, whole-chunk vectorized decode.

The file is memory-mapped; the footer and summary section locate every chunk, and each chunk is
decompressed and decoded at once: its MessageIndex records give every message's offset, the
record framing is checked against them with numpy (opcode, length, channel, log time, and that
the records tile the chunk exactly), and the setpoint rows are viewed as
``schema.SETPOINT_RECORD`` without a per-message Python loop.
"""
from __future__ import annotations

import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, Chunk, ChunkIndex,
                          Footer, Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from ..errors import StreamError
from ..samples import SampleChunk
from . import schema as S

_FOOTER_BYTES = 9 + 20
_MIN_FILE = 2 * len(MCAP0_MAGIC) + _FOOTER_BYTES
_SUMMARY_RECORDS = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.STATISTICS: Statistics,
                    Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT_INDEX: AttachmentIndex,
                    Opcode.METADATA_INDEX: MetadataIndex, Opcode.SUMMARY_OFFSET: SummaryOffset}
_RECORD_DTYPE = {S.SETPOINT_CHANNEL: S.SETPOINT_RECORD, S.PREVIEW_CHANNEL: S.SETPOINT_RECORD,
                 S.POSE_CHANNEL: S.POSE_RECORD}
MAX_UNCOMPRESSED_CHUNK = 256 << 20  # refuse absurd sizes from corrupted headers
MALFORMED = (struct.error, ValueError, UnicodeDecodeError, IndexError, OverflowError, KeyError,
             McapError)
"""What parsing a corrupted file can raise below us; reported as StreamError."""


def _read(cls, buf, start: int, length: int):
    """Decode one record body with the mcap library's reader code."""
    return cls.read(ReadDataStream(BytesIO(bytes(buf[start:start + length]))))


@dataclass
class Layout:
    """Where everything is in one file (offsets in bytes)."""

    size: int
    footer: Footer
    footer_offset: int
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    metadata_indexes: list[MetadataIndex] = field(default_factory=list)
    attachment_indexes: list[AttachmentIndex] = field(default_factory=list)


def parse_layout(buf, check_summary_crc: bool = True) -> Layout:
    """Check both magics and the footer, read the summary section; StreamError if malformed."""
    size = len(buf)
    if size < _MIN_FILE:
        raise StreamError(f"file too short for an MCAP file ({size} bytes)")
    if bytes(buf[:8]) != MCAP0_MAGIC:
        raise StreamError("leading MCAP magic missing (not an MCAP file)")
    if bytes(buf[size - 8:]) != MCAP0_MAGIC:
        raise StreamError("trailing MCAP magic missing (file truncated or incomplete)")
    fo = size - 8 - _FOOTER_BYTES
    opcode, length = struct.unpack_from("<BQ", buf, fo)
    if opcode != Opcode.FOOTER or length != 20:
        raise StreamError("footer record missing (file truncated or incomplete)")
    footer = _read(Footer, buf, fo + 9, 20)
    lay = Layout(size=size, footer=footer, footer_offset=fo)
    ss = footer.summary_start
    if ss == 0:
        raise StreamError("file has no summary section (not written by tiarapost)")
    if not 8 <= ss <= fo or not (footer.summary_offset_start == 0
                                 or ss <= footer.summary_offset_start <= fo):
        raise StreamError("footer summary offsets point outside the file")
    if check_summary_crc:
        if footer.summary_crc == 0:
            raise StreamError("summary CRC missing in footer")
        crc = zlib.crc32(buf[ss:fo + 9 + 16])
        if crc != footer.summary_crc:
            raise StreamError(f"summary CRC mismatch (footer {footer.summary_crc:#010x}, "
                              f"computed {crc:#010x})")
    pos = ss
    while pos < fo:
        if pos + 9 > fo:
            raise StreamError(f"summary record at byte {pos} overruns the footer")
        opcode, length = struct.unpack_from("<BQ", buf, pos)
        if pos + 9 + length > fo:
            raise StreamError(f"summary record at byte {pos} overruns the footer")
        cls = _SUMMARY_RECORDS.get(opcode)
        if cls is not None:
            rec = _read(cls, buf, pos + 9, length)
            if isinstance(rec, Schema):
                lay.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                lay.channels[rec.id] = rec
            elif isinstance(rec, Statistics):
                lay.statistics = rec
            elif isinstance(rec, ChunkIndex):
                lay.chunk_indexes.append(rec)
            elif isinstance(rec, MetadataIndex):
                lay.metadata_indexes.append(rec)
            elif isinstance(rec, AttachmentIndex):
                lay.attachment_indexes.append(rec)
        pos += 9 + length
    lay.chunk_indexes.sort(key=lambda c: c.chunk_start_offset)
    return lay


def _record_at(buf, offset: int, length: int | None, opcode: int, cls, lay: Layout):
    if offset < 8 or offset + 9 > lay.size:
        raise StreamError(f"index points outside the file (byte {offset})")
    op, ln = struct.unpack_from("<BQ", buf, offset)
    if op != opcode or (length is not None and ln + 9 != length) or offset + 9 + ln > lay.size:
        raise StreamError(f"index points at a bad record at byte {offset} "
                          f"(opcode {op:#04x}, expected {int(opcode):#04x})")
    return _read(cls, buf, offset + 9, ln)


def _message_index(buf, offset: int, lay: Layout) -> tuple[int, np.ndarray]:
    if offset + 15 > lay.size:
        raise StreamError(f"message index outside the file (byte {offset})")
    op, ln, channel, n = struct.unpack_from("<BQHI", buf, offset)
    if op != Opcode.MESSAGE_INDEX or n % 16 or n + 6 != ln or offset + 9 + ln > lay.size:
        raise StreamError(f"bad message index record at byte {offset}")
    return channel, np.frombuffer(buf, S.MESSAGE_INDEX_ENTRY, count=n // 16,
                                  offset=offset + 15).copy()


def _gather(data: bytes, offsets: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Rows of ``dtype`` at byte ``offsets`` (sorted) of ``data``, one frombuffer per run of
    back-to-back records rather than per record."""
    if offsets.size == 0:
        return np.empty(0, dtype)
    size = dtype.itemsize
    breaks = np.flatnonzero(np.diff(offsets) != size) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [offsets.size]])
    if starts.size == 1:
        return np.frombuffer(data, dtype, count=offsets.size, offset=int(offsets[0]))
    mv = memoryview(data)
    o = offsets.tolist()
    raw = b"".join([mv[o[s]:o[s] + size * (e - s)] for s, e in zip(starts.tolist(), ends.tolist())])
    return np.frombuffer(raw, dtype)


@dataclass
class DecodedChunk:
    """One MCAP chunk decoded: setpoint and tool-pose rows (structured arrays)."""

    index: ChunkIndex
    setpoints: np.ndarray
    poses: np.ndarray
    counts: dict[int, int]


_zstd = zstandard.ZstdDecompressor()


def decode_chunk(buf, ci: ChunkIndex, lay: Layout) -> DecodedChunk:
    """Decompress one chunk, check its CRC and record framing, return its rows (vectorized)."""
    chunk = _record_at(buf, ci.chunk_start_offset, ci.chunk_length, Opcode.CHUNK, Chunk, lay)
    if chunk.uncompressed_size > MAX_UNCOMPRESSED_CHUNK:
        raise StreamError(f"chunk at byte {ci.chunk_start_offset}: implausible size")
    try:
        if chunk.compression == "zstd":
            data = _zstd.decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame  # optional; only for files written with lz4
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise StreamError(f"unsupported chunk compression {chunk.compression!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError) as exc:
        raise StreamError(f"chunk at byte {ci.chunk_start_offset} does not decompress: {exc}") \
            from None
    where = f"chunk at byte {ci.chunk_start_offset}"
    if len(data) != chunk.uncompressed_size:
        raise StreamError(f"{where}: uncompressed size mismatch")
    if chunk.uncompressed_crc == 0:
        raise StreamError(f"{where}: chunk CRC missing")
    crc = zlib.crc32(data)
    if crc != chunk.uncompressed_crc:
        raise StreamError(f"{where}: chunk CRC mismatch (stored {chunk.uncompressed_crc:#010x}, "
                          f"computed {crc:#010x})")
    per_channel = {}
    for cid, off in ci.message_index_offsets.items():
        ch, entries = _message_index(buf, off, lay)
        if ch != cid or cid not in _RECORD_DTYPE:
            raise StreamError(f"{where}: message index for unexpected channel {ch}")
        per_channel[cid] = entries
    if not per_channel:
        raise StreamError(f"{where}: no message index")
    # framing: every indexed record is a Message of its channel with the format's fixed length
    # and the indexed log time, and together they tile the chunk exactly (nothing else in it)
    rows, offs, sizes = {}, [], []
    for c, e in per_channel.items():
        dt = _RECORD_DTYPE[c]
        o = e["offset"]
        if o.size and int(o.max()) + dt.itemsize > len(data):
            raise StreamError(f"{where}: message index offset beyond the chunk")
        r = _gather(data, o, dt)
        if (np.any(r["opcode"] != Opcode.MESSAGE)
                or np.any(r["length"] != dt.itemsize - S.RECORD_HEAD_BYTES)
                or np.any(r["channel"] != c) or np.any(r["log_time"] != e["log_time"])):
            raise StreamError(f"{where}: records do not match the message index "
                              "(corrupt or not a tiarapost stream)")
        rows[c] = r
        offs.append(o)
        sizes.append(np.full(o.shape[0], dt.itemsize, np.uint64))
    off = np.concatenate(offs)
    order = np.argsort(off, kind="stable")
    off = off[order]
    ends = off + np.concatenate(sizes)[order]
    if off.size == 0 or off[0] != 0 or np.any(ends[:-1] != off[1:]) or ends[-1] != len(data):
        raise StreamError(f"{where}: indexed records do not tile the chunk "
                          "(corrupt or not a tiarapost stream)")
    empty = np.empty(0, S.SETPOINT_RECORD)
    return DecodedChunk(ci, rows.get(S.SETPOINT_CHANNEL, empty),
                        rows.get(S.POSE_CHANNEL, np.empty(0, S.POSE_RECORD)),
                        {c: int(e.shape[0]) for c, e in per_channel.items()})


class StreamReader:
    """An open setpoint stream (see :func:`open_stream`). Use as a context manager.

    Attributes
    ----------
    path : str
    meta : StreamMeta
    sample_count : int
        Number of ``/setpoints`` messages (from the Statistics record).
    duration_s : float
        ``sample_count * T_s``.
    channel_counts : dict
        topic -> message count.
    layout : Layout
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        try:
            with open(self.path, "rb") as f:
                size = os.fstat(f.fileno()).st_size
                if size < _MIN_FILE:
                    raise StreamError(f"{self.path}: file too short for an MCAP file "
                                      f"({size} bytes)")
                self._mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except OSError as exc:
            raise StreamError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        try:
            lay = self.layout = parse_layout(self._mm)
            self._check_channels()
            md = [m for m in lay.metadata_indexes if m.name == S.METADATA_NAME]
            if not md:
                raise StreamError(f"metadata record {S.METADATA_NAME!r} missing "
                                  "(not a tiarapost stream)")
            rec = _record_at(self._mm, md[0].offset, md[0].length, Opcode.METADATA, Metadata, lay)
            self.meta, self._meta_samples = S.meta_from_record(rec.metadata)
            if lay.statistics is None:
                raise StreamError("statistics record missing")
        except StreamError as exc:
            raise StreamError(f"{self.path}: {exc}") from None
        except MALFORMED as exc:
            raise StreamError(f"{self.path}: malformed MCAP file ({type(exc).__name__}: {exc})") \
                from None
        counts = lay.statistics.channel_message_counts
        self.sample_count = int(counts.get(S.SETPOINT_CHANNEL, 0))
        self.duration_s = self.sample_count * self.meta.period_ns * 1e-9
        self.channel_counts = {lay.channels[c].topic: int(counts.get(c, 0))
                               for c in sorted(lay.channels)}

    def _check_channels(self) -> None:
        lay = self.layout
        for cid, (topic, sid) in S.CHANNELS.items():
            ch = lay.channels.get(cid)
            if ch is None or ch.topic != topic or ch.schema_id != sid \
                    or ch.message_encoding != S.MESSAGE_ENCODING:
                raise StreamError(f"channel {topic} missing or not as this format defines it "
                                  "(not a tiarapost stream)")
        for sid, (name, _text) in S.SCHEMAS.items():
            sc = lay.schemas.get(sid)
            if sc is None or sc.name != name or sc.encoding != S.SCHEMA_ENCODING:
                raise StreamError(f"schema {name} missing (not a tiarapost stream)")

    @property
    def buffer(self):
        return self._mm

    def program_text(self) -> bytes | None:
        """The attached source program, if any."""
        for a in self.layout.attachment_indexes:
            try:
                rec = _record_at(self._mm, a.offset, a.length, Opcode.ATTACHMENT, Attachment,
                                 self.layout)
            except MALFORMED as exc:
                raise StreamError(f"{self.path}: malformed attachment ({exc})") from None
            return rec.data
        return None

    def decoded(self) -> Iterator[DecodedChunk]:
        for ci in self.layout.chunk_indexes:
            try:
                yield decode_chunk(self._mm, ci, self.layout)
            except StreamError as exc:
                raise StreamError(f"{self.path}: {exc}") from None
            except MALFORMED as exc:
                raise StreamError(f"{self.path}: malformed chunk at byte {ci.chunk_start_offset} "
                                  f"({type(exc).__name__}: {exc})") from None

    def chunks(self) -> Iterator[SampleChunk]:
        """The samples, one :class:`SampleChunk` per MCAP chunk, in time order.

        ``G`` and ``n`` are sample-and-hold of ``/tool_pose`` (exact on its 10 ms grid and at
        every block end, held in between). Raises StreamError on a corrupt chunk.
        """
        period = np.uint64(self.meta.period_ns)
        g_last = np.full(3, np.nan)
        n_last = np.full(3, np.nan)
        for d in self.decoded():
            rows = d.setpoints
            if rows.shape[0] == 0:
                continue
            t = rows["log_time"]
            if np.any(t % period):
                raise StreamError(f"{self.path}: sample time not a multiple of the period")
            k = t // period
            G = np.empty((rows.shape[0], 3))
            N = np.empty((rows.shape[0], 3))
            kp = d.poses["log_time"] // period
            idx = np.searchsorted(kp, k, side="right") - 1
            have = idx >= 0
            G[have] = d.poses["g"][idx[have]]
            N[have] = d.poses["n"][idx[have]]
            G[~have] = g_last
            N[~have] = n_last
            if d.poses.shape[0]:
                g_last, n_last = d.poses["g"][-1], d.poses["n"][-1]
            yield SampleChunk(
                k0=int(k[0]),
                position=np.ascontiguousarray(rows["position"]),
                velocity=np.ascontiguousarray(rows["velocity"]),
                acceleration=np.ascontiguousarray(rows["acceleration"]),
                jerk=np.ascontiguousarray(rows["jerk"]),
                block=rows["block"].astype(np.int32),
                line=rows["line"].astype(np.int32),
                G=G, n=N)

    def close(self) -> None:
        mm = getattr(self, "_mm", None)
        if mm is not None:
            try:
                mm.close()
            except BufferError:  # numpy views still alive; released when they are
                pass
            self._mm = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_stream(path) -> StreamReader:
    """Open a setpoint stream for reading (checks magics, footer, summary CRC, metadata)."""
    return StreamReader(path)
