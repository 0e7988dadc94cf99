"""Setpoint stream reader: summary-indexed, whole-chunk vectorized decode, no memory map.

The file is read through one open descriptor with explicit ``pread`` calls
(:mod:`._filebuf`): the footer and summary section locate every chunk, and each chunk — its
Chunk record and the MessageIndex records after it, one read — is decompressed and decoded at
once: the MessageIndex entries give every message's offset, the record framing is checked
against them with numpy (opcode, length, channel, log time, and that the records tile the chunk
exactly), and the setpoint rows are viewed as ``schema.SETPOINT_RECORD`` without a per-message
Python loop. Memory is about one chunk plus the summary section.

Every chunk's raw bytes are hashed (SHA-256) as they are read; :func:`~.verify.verify_stream`
keeps the digests, and :meth:`StreamReader.chunks` of a verified reader compares them, so what
is played is byte for byte what was verified (an in-place rewrite stops the run with
StreamError; a rename over the path is harmless, the descriptor holds the verified inode).
"""
from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
from mcap.opcode import Opcode
from mcap.records import Attachment, Metadata

from ..errors import StreamError
from ..samples import SampleChunk
from . import schema as S
from ._chunk import DecodedChunk, decode_chunk
from ._filebuf import FileSource
from ._layout import _MIN_FILE, MALFORMED, _record_at, parse_layout


class StreamReader:
    """An open setpoint stream (see :func:`open_stream`). Use as a context manager.

    The file is opened once; every later read (verification, samples, attachment) goes
    through the same descriptor with bounded ``pread`` calls (no memory map).

    Attributes
    ----------
    path : str
    meta : StreamMeta
    sample_count : int
        Number of ``/setpoints`` messages (from the Statistics record).
    duration_s : float
        ``(sample_count − 1) * T_s``, first to last sample (docs/interpolation.md).
    channel_counts : dict
        topic -> message count.
    layout : Layout
    verified : VerifyResult or None
        Set by :func:`~tiarapost.stream.verify_stream` when this reader passed; from then on
        :meth:`chunks` compares every chunk with the digest recorded by the verification.
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        self.verified = None
        self._src = FileSource(self.path)
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    def _open(self) -> None:
        size = self._src.size
        if size < _MIN_FILE:
            raise StreamError(f"{self.path}: file too short for an MCAP file ({size} bytes)")
        try:
            lay = self.layout = parse_layout(self._src)
            self._check_channels()
            md = [m for m in lay.metadata_indexes if m.name == S.METADATA_NAME]
            if not md:
                raise StreamError(f"metadata record {S.METADATA_NAME!r} missing "
                                  "(not a tiarapost stream)")
            rec = _record_at(self._src, md[0].offset, md[0].length, Opcode.METADATA, Metadata,
                             lay)
            self.meta, self.meta_samples = S.meta_from_record(rec.metadata)
            if lay.statistics is None:
                raise StreamError("statistics record missing")
        except StreamError as exc:
            msg = str(exc)
            raise StreamError(msg if msg.startswith(self.path) else f"{self.path}: {msg}") \
                from None
        except MALFORMED as exc:
            raise StreamError(f"{self.path}: malformed MCAP file ({type(exc).__name__}: {exc})") \
                from None
        counts = lay.statistics.channel_message_counts
        self.sample_count = int(counts.get(S.SETPOINT_CHANNEL, 0))
        self.duration_s = max(self.sample_count - 1, 0) * self.meta.period_ns * 1e-9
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
        # the optional 3-D scene: both channels or neither, as this format defines them
        scene = [lay.channels.get(cid) for cid in S.SCENE_CHANNELS]
        if any(scene):
            for ch, (cid, (topic, sid)) in zip(scene, S.SCENE_CHANNELS.items()):
                sc = lay.schemas.get(sid)
                if (ch is None or ch.topic != topic or ch.schema_id != sid
                        or ch.message_encoding != S.SCENE_MESSAGE_ENCODING or sc is None
                        or sc.name != S.SCENE_SCHEMA_NAMES[sid]
                        or sc.encoding != S.SCENE_SCHEMA_ENCODING):
                    raise StreamError(f"channel {topic} not as this format defines it")
        known = {*S.CHANNELS, *S.SCENE_CHANNELS}
        extra = sorted(set(lay.channels) - known)
        if extra:
            raise StreamError(f"channel {lay.channels[extra[0]].topic} is not part of this "
                              "format (not a tiarapost stream)")

    @property
    def source(self) -> FileSource:
        """The open file (``read(offset, length)``, ``crc32(start, end)``, ``size``)."""
        return self._src

    def program_text(self) -> bytes | None:
        """The attached source program, if any."""
        for a in self.layout.attachment_indexes:
            try:
                rec = _record_at(self._src, a.offset, a.length, Opcode.ATTACHMENT, Attachment,
                                 self.layout)
            except StreamError as exc:
                raise StreamError(f"{self.path}: attachment: {exc}") from None
            except MALFORMED as exc:
                raise StreamError(f"{self.path}: malformed attachment ({exc})") from None
            return rec.data
        return None

    def block_summary(self) -> dict:
        """The compiler's per-block lists (:data:`~.schema.BLOCKS_NAME` record), parsed on
        request only: ``{"blocks": [...], "deviation.per_block_max_mm": [...]}`` or ``{}``."""
        import json

        for m in self.layout.metadata_indexes:
            if m.name != S.BLOCKS_NAME:
                continue
            try:
                rec = _record_at(self._src, m.offset, m.length, Opcode.METADATA, Metadata,
                                 self.layout)
                out = {k: json.loads(v) for k, v in rec.metadata.items()}
                for k in S.PER_BLOCK_KEYS:      # stored as columns (schema._columns_json)
                    if isinstance(out.get(k), dict):
                        out[k] = S.rows_from_columns(out[k])
                return out
            except StreamError as exc:
                raise StreamError(f"{self.path}: per-block metadata: {exc}") from None
            except (MALFORMED, ValueError) as exc:
                raise StreamError(f"{self.path}: malformed per-block metadata ({exc})") from None
        return {}

    def decoded(self, digests=None, want_digests: bool = False) -> Iterator[DecodedChunk]:
        """Every chunk decoded, in file order; with ``digests`` (one per chunk), each chunk
        read must have that digest; ``want_digests``: each DecodedChunk carries its digest.
        Any failure is a StreamError naming the file."""
        cis = self.layout.chunk_indexes
        if digests is not None and len(digests) != len(cis):
            raise StreamError(f"{self.path}: {len(cis)} chunks, the verified stream had "
                              f"{len(digests)}")
        for i, ci in enumerate(cis):
            try:
                yield decode_chunk(self._src, ci, self.layout,
                                   None if digests is None else digests[i], i, want_digests)
            except StreamError as exc:
                raise StreamError(f"{self.path}: {exc}") from None
            except (*MALFORMED, OSError, MemoryError, RuntimeError, TypeError) as exc:
                raise StreamError(f"{self.path}: unreadable chunk at byte "
                                  f"{ci.chunk_start_offset} ({type(exc).__name__}: {exc})") \
                    from None

    def chunks(self, expect=None) -> Iterator[SampleChunk]:
        """The samples, one :class:`SampleChunk` per MCAP chunk, in time order.

        ``G`` and ``n`` are sample-and-hold of ``/tool_pose`` (exact on its 10 ms grid and at
        every block end, held in between). ``expect``: a passing
        :class:`~tiarapost.stream.VerifyResult` of this file (default: :attr:`verified`, set
        when this reader was verified); each chunk's bytes must then be the ones verified,
        else ``StreamError("… chunk N … changed since verification")``. Raises StreamError,
        and only StreamError, on any read failure or corrupt chunk.
        """
        expect = self.verified if expect is None else expect
        digests = None
        if expect is not None:
            if not expect.ok:
                raise StreamError(f"{self.path}: stream failed verification: {expect.problem}")
            digests = expect.chunk_digests
        period = np.uint64(self.meta.period_ns)
        g_last = np.full(3, np.nan)
        n_last = np.full(3, np.nan)
        poses = np.empty(0, S.POSE_RECORD)
        for d in self.decoded(digests):
            if d.poses.shape[0]:        # a side chunk: the poses of the setpoint chunk after it
                poses = d.poses
            rows = d.setpoints
            if rows.shape[0] == 0:
                continue
            t = rows["log_time"]
            if np.any(t % period):
                raise StreamError(f"{self.path}: sample time not a multiple of the period")
            k = t // period
            G = np.empty((rows.shape[0], 3))
            N = np.empty((rows.shape[0], 3))
            kp = poses["log_time"] // period
            idx = np.searchsorted(kp, k, side="right") - 1
            have = idx >= 0
            G[have] = poses["g"][idx[have]]
            N[have] = poses["n"][idx[have]]
            G[~have] = g_last
            N[~have] = n_last
            if poses.shape[0]:
                g_last, n_last = poses["g"][-1], poses["n"][-1]
                poses = np.empty(0, S.POSE_RECORD)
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
        src = getattr(self, "_src", None)
        if src is not None:
            src.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_stream(path) -> StreamReader:
    """Open a setpoint stream for reading (checks magics, footer, summary CRC, metadata)."""
    return StreamReader(path)
