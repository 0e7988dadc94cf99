"""Stream file layout: magics, footer, summary section, single records (bounded reads).

Everything here reads through a source with ``read(offset, length)`` and ``size``
(:class:`~._filebuf.FileSource` for files, :class:`~._filebuf.BytesSource` for bytes).
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (AttachmentIndex, Channel, ChunkIndex, Footer, MetadataIndex, Schema,
                          Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from ..errors import StreamError
from ._filebuf import BytesSource

_FOOTER_BYTES = 9 + 20
_MIN_FILE = 2 * len(MCAP0_MAGIC) + _FOOTER_BYTES
_SUMMARY_RECORDS = {Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.STATISTICS: Statistics,
                    Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT_INDEX: AttachmentIndex,
                    Opcode.METADATA_INDEX: MetadataIndex, Opcode.SUMMARY_OFFSET: SummaryOffset}
MAX_SUMMARY_BYTES = 64 << 20
"""Largest summary section read into memory (bytes); one hour of motion needs ≈0.3 MB."""
MALFORMED = (struct.error, ValueError, UnicodeDecodeError, IndexError, OverflowError, KeyError,
             McapError)
"""What parsing a corrupted file can raise below us; reported as StreamError."""


def _read(cls, data, start: int, length: int):
    """Decode one record body (bytes ``data[start:start+length]``) with the mcap library."""
    return cls.read(ReadDataStream(BytesIO(data[start:start + length])))


def _source(src):
    return BytesSource(src) if isinstance(src, (bytes, bytearray, memoryview)) else src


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


def parse_layout(src, check_summary_crc: bool = True) -> Layout:
    """Check both magics and the footer, read the summary section; StreamError if malformed.

    ``src``: bytes, or a :class:`~._filebuf.FileSource` (read with bounded ``pread``s)."""
    src = _source(src)
    size = src.size
    if size < _MIN_FILE:
        raise StreamError(f"file too short for an MCAP file ({size} bytes)")
    if src.read(0, 8) != MCAP0_MAGIC:
        raise StreamError("leading MCAP magic missing (not an MCAP file)")
    fo = size - 8 - _FOOTER_BYTES
    tail = src.read(fo, _FOOTER_BYTES + 8)
    if tail[-8:] != MCAP0_MAGIC:
        raise StreamError("trailing MCAP magic missing (file truncated or incomplete)")
    opcode, length = struct.unpack_from("<BQ", tail, 0)
    if opcode != Opcode.FOOTER or length != 20:
        raise StreamError("footer record missing (file truncated or incomplete)")
    footer = _read(Footer, tail, 9, 20)
    lay = Layout(size=size, footer=footer, footer_offset=fo)
    ss = footer.summary_start
    if ss == 0:
        raise StreamError("file has no summary section (not written by tiarapost)")
    if not 8 <= ss <= fo or not (footer.summary_offset_start == 0
                                 or ss <= footer.summary_offset_start <= fo):
        raise StreamError("footer summary offsets point outside the file")
    if fo - ss > MAX_SUMMARY_BYTES:
        raise StreamError(f"summary section implausibly large ({fo - ss} bytes)")
    summary = src.read(ss, fo - ss) + tail[:9 + 16]   # the summary CRC covers up to its field
    if check_summary_crc:
        if footer.summary_crc == 0:
            raise StreamError("summary CRC missing in footer")
        crc = zlib.crc32(summary)
        if crc != footer.summary_crc:
            raise StreamError(f"summary CRC mismatch (footer {footer.summary_crc:#010x}, "
                              f"computed {crc:#010x})")
    end = fo - ss
    pos = 0
    while pos < end:
        if pos + 9 > end:
            raise StreamError(f"summary record at byte {ss + pos} overruns the footer")
        opcode, length = struct.unpack_from("<BQ", summary, pos)
        if pos + 9 + length > end:
            raise StreamError(f"summary record at byte {ss + pos} overruns the footer")
        cls = _SUMMARY_RECORDS.get(opcode)
        if cls is not None:
            rec = _read(cls, summary, pos + 9, length)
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


def record_head(src, offset: int, lay: Layout) -> tuple[int, int]:
    """(opcode, body length) of the record at ``offset``."""
    if offset < 8 or offset + 9 > lay.size:
        raise StreamError(f"record outside the file (byte {offset})")
    return struct.unpack("<BQ", src.read(offset, 9))


def _record_at(src, offset: int, length: int | None, opcode: int, cls, lay: Layout):
    op, ln = record_head(src, offset, lay)
    if op != opcode or (length is not None and ln + 9 != length) or offset + 9 + ln > lay.size:
        raise StreamError(f"index points at a bad record at byte {offset} "
                          f"(opcode {op:#04x}, expected {int(opcode):#04x})")
    return _read(cls, src.read(offset + 9, ln), 0, ln)
