"""Setpoint stream writer: whole MCAP chunks assembled with numpy, one file written atomically.

The file in order: magic, Header, Schema and Channel records, the data section's chunks
(:mod:`._chunkwriter`: records built as numpy rows, compressed on a worker thread), the
metadata and the program attachment, DataEnd, the summary section, Footer, magic. The Chunk
record's head, the MessageIndex, ChunkIndex, Metadata and Attachment records are packed by
hand (:mod:`._records`, byte for byte the library's, tested); every other record (Header,
Schema, Channel, the indexes, Statistics, SummaryOffset, DataEnd, Footer) is serialised by
the ``mcap`` library's record classes. Unlike
``mcap.Writer`` this writer always fills in the data-section CRC.
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace

import numpy as np
from mcap.opcode import Opcode
from mcap.records import (AttachmentIndex, DataEnd, Footer, Header, MetadataIndex,
                          Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

from .. import __version__
from ..errors import UsageError
from ..outputs import atomic_output
from ..samples import SampleChunk
from . import schema as S
from ._chunkwriter import _compressor, _StreamWriter
from ._records import (_float_list_pieces, _record, _schemas_channels,
                       _write_attachment, _write_metadata)
from .batch import Batcher

CHUNK_SAMPLES = 4096  # setpoint samples per MCAP chunk: ≈1 MiB uncompressed, ≈1.2 s of motion
ZSTD_LEVEL = 1        # docs/stream-format.md has the level/speed/size measurements
COMPRESS_QUEUE = 3    # chunks built ahead of the one being compressed (bounds memory)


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


def _summary(out: _Output, w: _StreamWriter, schemas: list, channels: list,
             metadata: list[MetadataIndex], attachments: list[AttachmentIndex]) -> None:
    """DataEnd (with the data-section CRC), the summary section, Footer (with summary CRC), magic.
    ``w.chunk_indexes`` is a :class:`~._records.ChunkIndexes` (its records already packed)."""
    out.write(_record(DataEnd(data_section_crc=out.crc)))
    summary_start = out.pos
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
        group = recs.records() if opcode == Opcode.CHUNK_INDEX else \
            b"".join(_record(r) for r in recs)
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


def _write(f, chunks: Iterable[SampleChunk], meta: S.StreamMeta, program_text: bytes | None,
           progress: Callable[[int, int], None] | None, finish: Callable[[], dict] | None,
           codec: tuple, scene_machine=None) -> _StreamWriter:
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
    w = _StreamWriter(out, meta, codec, COMPRESS_QUEUE, scene)
    batch = Batcher()

    def write_piece(n: int, last: bool) -> None:
        k0, piece = batch.take(n)
        w.write_chunk(k0, piece, None if last else batch.next_block())
        if progress is not None:
            progress(batch.k0, int(piece["block"][-1]))

    try:
        for c in chunks:
            batch.add(c)
            while batch.pending() > CHUNK_SAMPLES:  # keep >= 1 sample of look-ahead
                write_piece(CHUNK_SAMPLES, last=False)
        if batch.pending():
            write_piece(batch.pending(), last=True)
    finally:
        w.close()

    samples = w.counts[S.SETPOINT_CHANNEL]
    if finish is not None:
        extra = finish()
        if not isinstance(extra, dict):
            raise UsageError("write_stream: finish() must return a dict")
        meta = replace(meta, extra=dict(extra))
    metadata, attachments = [], []
    records = {S.METADATA_NAME: S.meta_to_record(meta, samples)}
    per_block = S.split_per_block(meta.extra)[1]
    per_dev = (meta.extra.get("deviation") or {}).get("per_block_max_mm")
    if isinstance(getattr(per_dev, "array", None), np.ndarray):   # a PerBlockMax: sliced
        per_block["deviation.per_block_max_mm"] = S.JsonPieces(
            lambda: _float_list_pieces(per_dev.array))
    if per_block:
        records[S.BLOCKS_NAME] = per_block
    for name, values in records.items():
        offset = out.pos
        length = _write_metadata(out, name, values)
        metadata.append(MetadataIndex(offset=offset, length=length, name=name))
    if program_text is not None:
        name = meta.program_name or "program"
        offset = out.pos
        length = _write_attachment(out, name, S.ATTACHMENT_MEDIA_TYPE, program_text)
        attachments.append(AttachmentIndex(
            offset=offset, length=length, create_time=0, log_time=0,
            data_size=len(program_text), name=name, media_type=S.ATTACHMENT_MEDIA_TYPE))
    _summary(out, w, schemas, channels, metadata, attachments)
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
    codec = _compressor(compression, zstd_level)  # UsageError before any file is created
    with atomic_output(path, "wb", what="stream", buffering=1 << 20) as f:
        w = _write(f, chunks, meta, program_text, progress, finish, codec, scene_machine)
    samples = w.counts[S.SETPOINT_CHANNEL]
    empty = np.zeros(6)
    return WriteSummary(
        path=path, samples=samples, duration_s=max(samples - 1, 0) * meta.period_ns * 1e-9,
        bytes=os.path.getsize(path), peak_jerk_mm_s3=w.peaks["jerk"],
        peak_accel_mm_s2=w.peaks["acceleration"], peak_vel_mm_s=w.peaks["velocity"],
        first_position_mm=w.first if w.first is not None else empty,
        last_position_mm=w.last if w.last is not None else empty,
        chunks=len(w.chunk_indexes))
