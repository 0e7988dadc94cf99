"""Decoding one chunk of a setpoint stream at once (vectorized), and its content digest.

A chunk's Chunk record and the MessageIndex records after it are read in one bounded read and
hashed (SHA-256); the chunk is decompressed, its CRC checked, and its Message records viewed as
numpy structured rows after checking their framing against the message index.
"""
from __future__ import annotations

import hashlib
import struct
import threading
import zlib
from dataclasses import dataclass

import numpy as np
import zstandard
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex

from ..errors import StreamError
from . import schema as S
from ._layout import Layout, _read, _source

_RECORD_DTYPE = {S.SETPOINT_CHANNEL: S.SETPOINT_RECORD, S.PREVIEW_CHANNEL: S.SETPOINT_RECORD,
                 S.POSE_CHANNEL: S.POSE_RECORD}
MAX_UNCOMPRESSED_CHUNK = 256 << 20  # refuse absurd sizes from corrupted headers
MAX_CHUNK_SPAN_BYTES = 2 * MAX_UNCOMPRESSED_CHUNK
"""Largest Chunk record plus its MessageIndex records read at once (bytes); a larger index
entry is corruption (a tiarapost chunk is ≈1 MiB raw)."""
DIGEST = "sha256"
"""hashlib algorithm of each chunk's content digest (what verification recorded): collision
resistant, unlike CRC-32; SHA-256 (SHA-NI) measured 22 ms per 36 MB against 48 ms for
BLAKE2b on this machine."""


def _message_index(span: bytes, offset: int, where: str) -> tuple[int, np.ndarray]:
    if offset + 15 > len(span):
        raise StreamError(f"{where}: message index outside its chunk's records")
    op, ln, channel, n = struct.unpack_from("<BQHI", span, offset)
    if op != Opcode.MESSAGE_INDEX or n % 16 or n + 6 != ln or offset + 9 + ln > len(span):
        raise StreamError(f"{where}: bad message index record")
    return channel, np.frombuffer(span, S.MESSAGE_INDEX_ENTRY, count=n // 16, offset=offset + 15)


_MESSAGE_HEAD = struct.Struct("<BQHIQQ")


def _scene_chunk(span: bytes, ci: ChunkIndex, data: bytes, where: str, digest: bytes):
    """A chunk of the optional 3-D scene (JSON messages of variable length): its CRC was
    checked; here every record must be a Message of a scene channel at the offset and log time
    its index says, and together they tile the chunk."""
    entries = []
    for cid, off in ci.message_index_offsets.items():
        ch, e = _message_index(span, off - ci.chunk_start_offset, where)
        if ch != cid:
            raise StreamError(f"{where}: message index for unexpected channel {ch}")
        entries += [(int(o), int(t), cid) for t, o in zip(e["log_time"].tolist(),
                                                          e["offset"].tolist())]
    entries.sort()
    pos = 0
    counts = {c: 0 for c in ci.message_index_offsets}
    for o, t, cid in entries:
        if o != pos or o + _MESSAGE_HEAD.size > len(data):
            raise StreamError(f"{where}: scene records do not tile the chunk")
        op, ln, ch, _seq, log_time, _pub = _MESSAGE_HEAD.unpack_from(data, o)
        if op != Opcode.MESSAGE or ch != cid or log_time != t or ln < 30:
            raise StreamError(f"{where}: scene record does not match its message index")
        pos = o + 9 + ln
        counts[cid] += 1
    if pos != len(data):
        raise StreamError(f"{where}: scene records do not tile the chunk")
    return DecodedChunk(ci, np.empty(0, S.SETPOINT_RECORD), np.empty(0, S.POSE_RECORD), counts,
                        digest)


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
    """One MCAP chunk decoded: setpoint and tool-pose rows (structured arrays), and the
    digest of the chunk's raw bytes (its Chunk record and MessageIndex records), if asked."""

    index: ChunkIndex
    setpoints: np.ndarray
    poses: np.ndarray
    counts: dict[int, int]
    digest: bytes = b""


_local = threading.local()


def _decompressor() -> zstandard.ZstdDecompressor:
    """This thread's decompressor: one is not safe to share between threads (two readers in
    two threads — a threaded Dask worker's batch verify — corrupted each other's output)."""
    d = getattr(_local, "zstd", None)
    if d is None:
        d = _local.zstd = zstandard.ZstdDecompressor()
    return d


def chunk_span(src, ci: ChunkIndex, lay: Layout) -> bytes:
    """The raw bytes of one chunk, read at once: its Chunk record and the MessageIndex
    records that follow it (the format puts them there; the summary gives both lengths)."""
    start, n = ci.chunk_start_offset, ci.chunk_length + ci.message_index_length
    if start < 8 or ci.chunk_length < 9 or start + n > lay.footer.summary_start:
        raise StreamError(f"chunk index points outside the data section (byte {start})")
    if n > MAX_CHUNK_SPAN_BYTES:
        raise StreamError(f"chunk at byte {start}: implausible size ({n} bytes)")
    return src.read(start, n)


def decode_chunk(src, ci: ChunkIndex, lay: Layout, expect_digest: bytes | None = None,
                 number: int = 0, want_digest: bool = False) -> DecodedChunk:
    """Read one chunk (one bounded read), compare its digest with ``expect_digest`` if given
    (``want_digest``: compute it anyway), decompress, check its CRC and record framing, return
    its rows (vectorized)."""
    span = chunk_span(_source(src), ci, lay)
    digest = b""
    if want_digest or expect_digest is not None:
        digest = hashlib.new(DIGEST, span).digest()
    if expect_digest is not None and digest != expect_digest:
        raise StreamError(f"chunk {number} (byte {ci.chunk_start_offset}) changed since "
                          "verification")
    where = f"chunk at byte {ci.chunk_start_offset}"
    op, ln = struct.unpack_from("<BQ", span, 0)
    if op != Opcode.CHUNK or ln + 9 != ci.chunk_length:
        raise StreamError(f"index points at a bad record at byte {ci.chunk_start_offset} "
                          f"(opcode {op:#04x}, expected {int(Opcode.CHUNK):#04x})")
    chunk = _read(Chunk, span, 9, ln)
    if chunk.uncompressed_size > MAX_UNCOMPRESSED_CHUNK:
        raise StreamError(f"{where}: implausible size")
    try:
        if chunk.compression == "zstd":
            data = _decompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame  # optional; only for files written with lz4
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise StreamError(f"unsupported chunk compression {chunk.compression!r}")
    except (zstandard.ZstdError, RuntimeError, ValueError) as exc:
        raise StreamError(f"{where} does not decompress: {exc}") from None
    if len(data) != chunk.uncompressed_size:
        raise StreamError(f"{where}: uncompressed size mismatch")
    if chunk.uncompressed_crc == 0:
        raise StreamError(f"{where}: chunk CRC missing")
    crc = zlib.crc32(data)
    if crc != chunk.uncompressed_crc:
        raise StreamError(f"{where}: chunk CRC mismatch (stored {chunk.uncompressed_crc:#010x}, "
                          f"computed {crc:#010x})")
    del chunk
    if ci.message_index_offsets and set(ci.message_index_offsets) <= set(S.SCENE_CHANNELS):
        return _scene_chunk(span, ci, data, where, digest)
    per_channel = {}
    for cid, off in ci.message_index_offsets.items():
        rel = off - ci.chunk_start_offset
        if rel < ci.chunk_length:
            raise StreamError(f"{where}: message index not after its chunk")
        ch, entries = _message_index(span, rel, where)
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
                        {c: int(e.shape[0]) for c, e in per_channel.items()}, digest)
