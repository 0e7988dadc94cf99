"""MCAP records of the writer other than the Message rows, serialised without ``mcap.Writer``.

The Chunk record's head (so the compressed data is written without a copy into a record), the
MessageIndex records (from arrays), the ChunkIndex records of the summary (one ``struct.pack``
each, packed as the chunks are written: :class:`ChunkIndexes`), the Metadata records (written
value by value; a per-block float column a slice at a time, :func:`_float_list_pieces`) and
the program's Attachment (its data written as it is) are packed here, byte for byte what the
``mcap`` library's record classes write (tested); every other record goes through those
classes (:func:`_record`). Also the /setpoints record template and the format's
Schema and Channel records. The Message rows themselves are ``schema.SETPOINT_RECORD`` /
``schema.POSE_RECORD`` numpy rows (:mod:`._chunkwriter`).
"""
from __future__ import annotations

import json
import struct
import zlib

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Schema

from . import schema as S

_SP_SIZE = S.SETPOINT_RECORD.itemsize
_CHUNK_HEAD = struct.Struct("<BQQQQII")


def _record(rec) -> bytes:
    """Serialise one mcap record with the library's own writer code."""
    b = RecordBuilder()
    rec.write(b)
    return b.end()


def _setpoint_template(n: int) -> np.ndarray:
    """``n`` /setpoints records with their constant bytes filled in (format 3: sequence 0)."""
    sp = np.zeros(n, S.SETPOINT_RECORD)
    sp["opcode"] = Opcode.MESSAGE
    sp["length"] = _SP_SIZE - S.RECORD_HEAD_BYTES
    sp["channel"] = S.SETPOINT_CHANNEL
    sp["cdr"] = S.CDR_LE_HEADER
    return sp


def _message_index(channel: int, log_time: np.ndarray, offset: np.ndarray) -> bytes:
    """A MessageIndex record (opcode 0x07) built from arrays instead of per-entry struct calls."""
    entries = np.empty(log_time.shape[0], S.MESSAGE_INDEX_ENTRY)
    entries["log_time"] = log_time
    entries["offset"] = offset
    n = entries.nbytes
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + n, channel, n) + entries.tobytes()


def _chunk_head(t_first: int, t_last: int, size: int, crc: int, compression: str,
                data_len: int) -> bytes:
    """A Chunk record (opcode 0x06) up to its compressed records, byte for byte what
    ``mcap.records.Chunk.write`` gives (tested), so the data need not be copied into it."""
    comp = compression.encode()
    body = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + data_len
    return (_CHUNK_HEAD.pack(Opcode.CHUNK, body, t_first, t_last, size, crc, len(comp))
            + comp + struct.pack("<Q", data_len))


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


class ChunkIndexes:
    """The summary's ChunkIndex records, packed (:func:`_chunk_index_record`) as each chunk is
    written: ≈ 90 B a chunk in one ``bytearray`` instead of a ``ChunkIndex`` object with its
    dict and ints (≈ 670 B, tracemalloc); a 1M-block program has ≈ 84,000 chunks (≈ 2.5 per
    4096 samples), ≈ 56 MB as objects (issue 14). ``append`` takes what ``list.append`` took
    (the chunk writer's ``chunk_indexes``), ``len`` counts the chunks, ``records()`` is the
    summary's ChunkIndex group, bytes identical to packing the objects there."""

    def __init__(self) -> None:
        self._packed = bytearray()
        self._n = 0

    def append(self, ci: ChunkIndex) -> None:
        self._packed += _chunk_index_record(ci)
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def records(self) -> bytes:
        return bytes(self._packed)


def _write_metadata(out, name: str, values: dict) -> int:
    """A Metadata record (opcode 0x0C: name, then the string map), byte for byte
    ``Metadata.write``'s, written value by value to ``out`` (``write(bytes)``, ``pos``). A
    value is a ``str`` or a ``schema.JsonPieces``: the per-block record of a 1M-block program
    is ≈ 80 MB of JSON, which is sized first (``nbytes()``, one encoding pass that keeps
    nothing) and then encoded again and written a slice at a time (``pieces()``), so neither
    its whole text nor a bytes copy of it is held (and the running data-section CRC stays one
    pass, no seeking back). Returns the record's length (the reader parses it with the
    library's ``Metadata.read``)."""
    enc_name = name.encode()
    sizes = {k: v.nbytes() if hasattr(v, "pieces") else len(v.encode())
             for k, v in values.items()}
    map_len = sum(len(k.encode()) + 8 + n for k, n in sizes.items())
    body = 4 + len(enc_name) + 4 + map_len
    start = out.pos
    out.write(struct.pack("<BQI", Opcode.METADATA, body, len(enc_name)) + enc_name
              + struct.pack("<I", map_len))
    for k, v in values.items():
        kb = k.encode()
        out.write(struct.pack("<I", len(kb)) + kb + struct.pack("<I", sizes[k]))
        at = out.pos
        for piece in (v.pieces() if hasattr(v, "pieces") else (v,)):
            out.write(piece.encode())
        if out.pos - at != sizes[k]:   # a value that encodes differently the second time
            raise RuntimeError(f"metadata {name!r}: value {k!r} wrote {out.pos - at} bytes, "
                               f"sized {sizes[k]}")
    assert out.pos - start == 9 + body
    return 9 + body


def _write_attachment(out, name: str, media_type: str, data: bytes) -> int:
    """An Attachment record (opcode 0x09), byte for byte ``Attachment.write``'s (tested),
    written to ``out`` with ``data`` as it is: the library's builder copies the data three
    times (≈ 18 MB each for the source of a 1M-block program). Returns the record's length."""
    head = b"".join([struct.pack("<QQ", 0, 0), *(struct.pack("<I", len(b)) + b for b in (
        name.encode(), media_type.encode())), struct.pack("<Q", len(data))])
    body = len(head) + len(data) + 4
    out.write(struct.pack("<BQ", Opcode.ATTACHMENT, body) + head)
    out.write(data)
    out.write(struct.pack("<I", zlib.crc32(data, zlib.crc32(head))))
    return 9 + body


def _float_list_pieces(x: np.ndarray):
    """``json.dumps`` of ``x`` (1-D floats) as a list with ``null`` for a non-finite value
    (``interp.deviation_report.PerBlockMax.tolist()``'s list),
    :data:`schema.JSON_SLICE_ITEMS` items at a time, so a 1M-block column never exists as
    Python floats (≈ 40 MB); the pieces joined are exactly the whole ``json.dumps``."""
    if not len(x):
        yield "[]"
        return
    yield "["
    for i in range(0, len(x), S.JSON_SLICE_ITEMS):
        part = x[i:i + S.JSON_SLICE_ITEMS]
        items = part.astype(object)
        items[~np.isfinite(part)] = None
        yield (", " if i else "") + json.dumps(items.tolist())[1:-1]
    yield "]"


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
