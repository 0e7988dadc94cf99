"""Writer/reader round trip, MCAP validity with the mcap library's readers, atomic writes."""
from __future__ import annotations

import os
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from _streamgen import PROGRAM, make_meta, rechunk, sample_chunks, stored
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader as McapStreamReader

from tiarapost.errors import NumericalError, StreamError, UsageError
from tiarapost.samples import SampleChunk
from tiarapost.stream import open_stream, verify_stream, write_stream
from tiarapost.stream import schema as S

N = 12000


def _all(chunks):
    return {f: np.concatenate([getattr(c, f) for c in chunks])
            for f in ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")}


def test_roundtrip_samples_and_meta(tmp_path):
    path = tmp_path / "a.mcap"
    src = list(sample_chunks(N, chunk=3333))
    summary = write_stream(path, iter(src), make_meta(), PROGRAM)
    ref = stored(_all(src))
    assert summary.samples == N and summary.bytes == os.path.getsize(path)
    assert summary.duration_s == pytest.approx((N - 1) * 0.0003)   # (samples − 1) T
    np.testing.assert_array_equal(summary.peak_jerk_mm_s3, np.abs(ref["jerk"]).max(axis=0))
    np.testing.assert_array_equal(summary.last_position_mm, ref["position"][-1])
    with open_stream(path) as r:
        assert r.sample_count == N and r.duration_s == pytest.approx(3.6 - 0.0003)
        assert r.meta == make_meta(tiarapost_version=r.meta.tiarapost_version)
        assert r.meta.tiarapost_version
        assert r.program_text() == PROGRAM
        got = list(r.chunks())
    out = _all(got)
    assert [c.k0 for c in got] == list(np.cumsum([0] + [len(c) for c in got])[:-1])
    for f in ("position", "velocity", "acceleration", "jerk", "block", "line"):
        np.testing.assert_array_equal(out[f], ref[f], err_msg=f)
    # G, n are sample-and-hold of /tool_pose: exact on the 20 ms grid (every 67th sample)
    np.testing.assert_array_equal(out["G"][::67], ref["G"][::67])
    np.testing.assert_array_equal(out["n"], ref["n"])


def test_library_readers_read_every_message(good_file):
    with open(good_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.channel_message_counts[S.SETPOINT_CHANNEL] == N
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {"/setpoints", "/preview", "/tool_pose"}
        sp_times, pose_blocks, last = [], [], -1
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            assert msg.log_time >= last and msg.publish_time == msg.log_time
            last = msg.log_time
            if channel.topic == "/setpoints":
                sp_times.append(msg.log_time)
                assert schema.name == S.SETPOINT_SCHEMA_NAME and len(msg.data) == 204
                assert msg.data[:4] == b"\x00\x01\x00\x00"
            elif channel.topic == "/tool_pose":
                pose_blocks.append((msg.log_time // 300000,
                                    struct.unpack_from("<i", msg.data, 4 + 48)[0]))
        assert sp_times == [k * 300000 for k in range(N)]
        metas = list(reader.iter_metadata())
        assert metas[0].name == "tiarapost" and metas[0].metadata["samples"] == str(N)
        atts = list(reader.iter_attachments())
        assert atts[0].data == PROGRAM
    # time-windowed seeking through the chunk indexes
    with open(good_file, "rb") as f:
        msgs = list(make_reader(f).iter_messages(topics=["/setpoints"], starting_at=3_000_000_000,
                                                  ending_before=3_000_300_000))
        assert [m.log_time for _, _, m in msgs] == [3_000_000_000]
    # a pose on every block's last sample
    per = -(-N // 7)
    ends = {min((b + 1) * per, N) - 1 for b in range(7)}
    assert ends <= {k for k, _ in pose_blocks}
    # the streaming reader checks the chunk CRCs and (since we write it) the data-section CRC
    n_records = sum(1 for _ in McapStreamReader(open(good_file, "rb"), validate_crcs=True).records)
    assert n_records > N


def test_setpoint_cdr_layout(good_file):
    with open(good_file, "rb") as f:
        _, _, msg = next(make_reader(f).iter_messages(topics=["/setpoints"], starting_at=300000))
    ref = stored(_all(list(sample_chunks(N))))
    vals = struct.unpack_from("<24dIi", msg.data, 4)
    np.testing.assert_array_equal(vals[:6], ref["position"][1])
    np.testing.assert_array_equal(vals[18:24], ref["jerk"][1])
    assert vals[24] == ref["block"][1] and vals[25] == ref["line"][1]


def test_chunking_of_input_does_not_change_the_file(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    src = list(sample_chunks(9000, chunk=9000))
    write_stream(a, iter(src), make_meta(), PROGRAM)
    write_stream(b, rechunk(src, 701), make_meta(), PROGRAM)
    write_stream(tmp_path / "c.mcap", rechunk(src, 1), make_meta(), PROGRAM)
    assert a.read_bytes() == b.read_bytes() == (tmp_path / "c.mcap").read_bytes()


def test_writes_chunk_by_chunk(tmp_path):
    """Memory bound: the writer consumes the iterator lazily and writes as it goes."""
    seen = []

    def gen():
        for c in sample_chunks(30000, chunk=5000):
            seen.append(("chunk", c.k0))
            yield c

    write_stream(tmp_path / "a.mcap", gen(), make_meta(),
                 progress=lambda k, b: seen.append(("progress", k)))
    kinds = [kind for kind, _ in seen]
    assert kinds.index("progress") < len(kinds) - kinds[::-1].index("chunk") - 1
    assert seen[-1] == ("progress", 30000)


def test_atomic_write_on_error(tmp_path):
    path = tmp_path / "out.mcap"
    path.write_bytes(b"previous")

    def failing():
        yield from sample_chunks(9000, chunk=3000)
        raise RuntimeError("interpolator crashed")

    with pytest.raises(RuntimeError):
        write_stream(path, failing(), make_meta())
    assert path.read_bytes() == b"previous"
    assert os.listdir(tmp_path) == ["out.mcap"]


def test_writer_rejects_bad_chunks(tmp_path):
    path = tmp_path / "x.mcap"
    with pytest.raises(UsageError, match="k0"):
        write_stream(path, sample_chunks(100, k_start=5), make_meta())
    c = next(sample_chunks(50))
    bad = SampleChunk(0, c.position[:, :3], c.velocity, c.acceleration, c.jerk, c.block, c.line,
                      c.G, c.n)
    with pytest.raises(UsageError, match="position"):
        write_stream(path, [bad], make_meta())
    vel = c.velocity.copy()
    vel[7, 2] = np.nan
    with pytest.raises(NumericalError):
        write_stream(path, [SampleChunk(0, c.position, vel, c.acceleration, c.jerk, c.block,
                                        c.line, c.G, c.n)], make_meta())
    assert not path.exists() and os.listdir(tmp_path) == []


def test_empty_stream_is_written_but_does_not_verify(tmp_path):
    path = tmp_path / "e.mcap"
    s = write_stream(path, iter([]), make_meta())
    assert s.samples == 0
    res = verify_stream(path)
    assert not res.ok and "no setpoint samples" in res.problem


def test_finish_supplies_the_summary_after_the_last_sample(tmp_path):
    seen = []

    def gen():
        for c in sample_chunks(5000):
            seen.append(c.k0)
            yield c

    def finish():
        assert seen == [0, 5000][:len(seen)] and seen  # iterator fully consumed first
        return {"deviation": {"max_mm": 0.003}, "samples_seen": 5000}

    path = tmp_path / "f.mcap"
    write_stream(path, gen(), make_meta(), finish=finish)
    with open_stream(path) as r:
        assert r.meta.extra == {"deviation": {"max_mm": 0.003}, "samples_seen": 5000}
    assert verify_stream(path).ok


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_chunk_compressions_verify_and_read(tmp_path, compression):
    path = tmp_path / f"{compression}.mcap"
    write_stream(path, sample_chunks(5000), make_meta(), compression=compression)
    assert verify_stream(path).ok
    with open(path, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages(topics=["/setpoints"])) == 5000
    with pytest.raises(UsageError):
        write_stream(tmp_path / "x.mcap", sample_chunks(10), make_meta(), compression="brotli")


_REF = list(sample_chunks(9000, chunk=9000))


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(1, 5000), min_size=1, max_size=12))
def test_any_input_chunking_round_trips(tmp_path_factory, sizes):
    whole = _REF[0]
    chunks, k = [], 0
    for s in sizes + [9000]:
        if k >= 9000:
            break
        s = min(s, 9000 - k)
        chunks.append(SampleChunk(k, *(getattr(whole, f)[k:k + s] for f in (
            "position", "velocity", "acceleration", "jerk", "block", "line", "G", "n"))))
        k += s
    path = tmp_path_factory.mktemp("h") / "h.mcap"
    write_stream(path, iter(chunks), make_meta())
    with open_stream(path) as r:
        got = list(r.chunks())
    np.testing.assert_array_equal(np.concatenate([c.position for c in got]),
                                  stored({"position": whole.position})["position"])
    np.testing.assert_array_equal(np.concatenate([c.block for c in got]), whole.block)


@pytest.mark.parametrize("queue", [0, 1, 4])
def test_compression_pipeline_depth_does_not_change_the_file(tmp_path, monkeypatch, queue):
    """Chunks are compressed on a worker thread; sequence numbers etc. must not depend on it."""
    import tiarapost.stream.writer as W

    chunks = list(sample_chunks(30000))
    ref = tmp_path / "ref.mcap"
    write_stream(ref, iter(chunks), make_meta())
    monkeypatch.setattr(W, "COMPRESS_QUEUE", queue)
    out = tmp_path / f"q{queue}.mcap"
    write_stream(out, iter(chunks), make_meta())
    assert out.read_bytes() == ref.read_bytes()


def test_values_are_stored_on_the_format_grid(good_file):
    from tiarapost.stream.schema import QUANTUM

    with open_stream(good_file) as r:
        for c in r.chunks():
            for f in ("position", "velocity", "acceleration", "jerk"):
                x = getattr(c, f) / QUANTUM[f]
                np.testing.assert_array_equal(x, np.round(x), err_msg=f)
            np.testing.assert_array_equal(c.G / QUANTUM["g"], np.round(c.G / QUANTUM["g"]))


def test_per_block_lists_in_their_own_record(tmp_path):
    path = tmp_path / "b.mcap"
    rows = [{"index": i, "feed_mm_s": 10.0} for i in range(7)]
    extra = {"deviation": {"max_mm": 0.1, "per_block_max_mm": [0.1] * 7}, "blocks": rows}
    write_stream(path, sample_chunks(3000), make_meta(extra=extra))
    with open_stream(path) as r:
        assert r.meta.extra == {"deviation": {"max_mm": 0.1}}     # the small summary only
        assert r.block_summary() == {"blocks": rows, "deviation.per_block_max_mm": [0.1] * 7}
    assert verify_stream(path).ok
    with open(path, "rb") as f:
        assert sum(1 for _ in McapStreamReader(f, validate_crcs=True).records) > 3000
    with open(path, "rb") as f:
        names = {m.name for m in make_reader(f).get_summary().metadata_indexes}
    assert names == {"tiarapost", "tiarapost.blocks"}


def test_format_version_1_is_refused_with_advice(tmp_path, monkeypatch):
    from tiarapost.stream import schema as S

    path = tmp_path / "v1.mcap"
    monkeypatch.setattr(S, "FORMAT_VERSION", 1)
    write_stream(path, sample_chunks(3000), make_meta())
    monkeypatch.undo()
    with pytest.raises(StreamError, match="format version 1 .* compile the program again"):
        open_stream(path)
    res = verify_stream(path)
    assert not res.ok and "format version 1" in res.problem


def test_values_off_the_grid_are_refused(tmp_path, monkeypatch):
    from tiarapost.stream import schema as S

    path = tmp_path / "off.mcap"
    from tiarapost.stream import _chunkwriter as CW

    monkeypatch.setattr(S, "quantize", lambda x, f: np.asarray(x, dtype=float))
    monkeypatch.setattr(CW, "_Q24", np.full(24, 2.0 ** -40))   # far finer than the format's
    monkeypatch.setattr(CW, "_Q_ROWS", np.full(24 * 16, 2.0 ** -40))
    monkeypatch.setattr(CW, "_INV_Q_ROWS", np.full(24 * 16, 2.0 ** 40))
    write_stream(path, sample_chunks(3000), make_meta())
    monkeypatch.undo()
    res = verify_stream(path)
    assert not res.ok and "not on the format's grid" in res.problem


def test_hand_packed_chunk_records_are_the_library_s():
    """_records._chunk_head and _chunk_index_record give mcap's own bytes (Chunk.write,
    ChunkIndex.write), so the compressed data is written without a copy into a record."""
    from mcap.records import Chunk, ChunkIndex

    from tiarapost.stream import _records as W

    for comp in ("zstd", "lz4", ""):
        data = bytes(range(200)) * 3
        lib = W._record(Chunk(compression=comp, data=data, message_start_time=7,
                              message_end_time=2**63 + 5, uncompressed_crc=0xDEADBEEF,
                              uncompressed_size=123456))
        assert W._chunk_head(7, 2**63 + 5, 123456, 0xDEADBEEF, comp, len(data)) + data == lib
        for offsets in ({}, {1: 99}, {2: 10**12, 3: 5, 1: 7}):
            ci = ChunkIndex(message_start_time=1, message_end_time=2, chunk_start_offset=3,
                            chunk_length=4, message_index_offsets=offsets,
                            message_index_length=5, compression=comp, compressed_size=6,
                            uncompressed_size=7)
            assert W._chunk_index_record(ci) == W._record(ci)


def test_packed_chunk_indexes_are_the_library_s_records():
    """ChunkIndexes (the writer's summary group, packed as chunks are written) holds exactly the
    library's ChunkIndex records in order, and counts them."""
    from mcap.records import ChunkIndex

    from tiarapost.stream import _records as W

    packed, objects = W.ChunkIndexes(), []
    for i, offsets in enumerate(({1: 99}, {2: 10**12, 3: 5}, {}, {4: 2**63, 5: 1})):
        ci = ChunkIndex(message_start_time=i, message_end_time=2**63 + i,
                        chunk_start_offset=10**9 * i, chunk_length=4 + i,
                        message_index_offsets=offsets, message_index_length=5 * i,
                        compression=("zstd", "lz4", "")[i % 3], compressed_size=6,
                        uncompressed_size=7 + i)
        packed.append(ci)
        objects.append(ci)
    assert len(packed) == 4 and packed.records() == b"".join(W._record(c) for c in objects)
    assert len(W.ChunkIndexes()) == 0 and W.ChunkIndexes().records() == b""


def test_chunks_of_one_row_buffer_write_the_same_file(tmp_path):
    """SampleChunks whose fields are columns of one (n, 30) row buffer (as the interpolators
    yield them: the writer copies the 24 motion values in one pass) write the same bytes as
    chunks of separate arrays; with a scene too."""
    from tiarapost.machine import load_machine

    fields = ("position", "velocity", "acceleration", "jerk", "G", "n")
    rows = []
    for c in sample_chunks(9000, chunk=4096):
        buf = np.empty((len(c), 30))
        col = 0
        views = {}
        for f in fields:
            w = getattr(c, f).shape[1]
            buf[:, col:col + w] = getattr(c, f)
            views[f] = buf[:, col:col + w]
            col += w
        rows.append(SampleChunk(c.k0, block=c.block, line=c.line, **views))
    m = load_machine()
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_stream(a, sample_chunks(9000, chunk=4096), make_meta(), scene_machine=m)
    write_stream(b, rows, make_meta(), scene_machine=m)
    assert a.read_bytes() == b.read_bytes()
    assert verify_stream(b).ok


@pytest.mark.parametrize("batch,queue", [(1, 3), (3, 0), (20, 1)])
def test_scene_batch_does_not_change_the_file(tmp_path, monkeypatch, batch, queue):
    """The scene updates of several setpoint chunks are built at once and split back into
    one scene chunk per setpoint chunk (stream/_scene.py): the file is the same bytes for any
    batch and queue depth, the last, partial batch included."""
    import tiarapost.stream._chunkwriter as CW
    import tiarapost.stream.writer as W
    from tiarapost.machine import load_machine

    m = load_machine()
    chunks = list(sample_chunks(30000, chunk=7000))
    ref = tmp_path / "ref.mcap"
    write_stream(ref, iter(chunks), make_meta(), scene_machine=m)
    monkeypatch.setattr(CW, "SCENE_BATCH", batch)
    monkeypatch.setattr(W, "COMPRESS_QUEUE", queue)
    out = tmp_path / f"b{batch}.mcap"
    write_stream(out, iter(chunks), make_meta(), scene_machine=m)
    assert out.read_bytes() == ref.read_bytes()
    with open_stream(out) as r:
        assert r.channel_counts["/scene"] == r.channel_counts["/tf"] > 20


def test_hand_packed_attachment_is_the_library_s():
    """_records._write_attachment writes mcap's own Attachment record (Attachment.write, its
    CRC included) with the data as it is, and returns its length."""
    import io
    import zlib

    from mcap.records import Attachment

    from tiarapost.stream import _records as R
    from tiarapost.stream.writer import _Output

    for name, data in (("p.ngc", b"G1 X1\n" * 1000), ("ü", b""), ("", bytes(range(256)))):
        out = _Output(io.BytesIO())
        n = R._write_attachment(out, name, "text/plain", data)
        ref = R._record(Attachment(create_time=0, log_time=0, name=name,
                                   media_type="text/plain", data=data))
        assert out.f.getvalue() == ref and n == len(ref) == out.pos
        assert out.crc == zlib.crc32(ref)


@pytest.mark.parametrize("x", [np.zeros(0), np.array([0.5]), np.linspace(0, 1, 10),
                               np.array([np.nan, 1e-300, np.inf, -2.5e-7, -np.inf, 3.0, np.nan])])
def test_float_list_pieces_are_json_of_the_per_block_list(x, monkeypatch):
    """The per-block deviation column a slice at a time: the text of json.dumps(PerBlockMax's
    list), non-finite as null, whatever the slice boundaries."""
    import json

    from tiarapost.interp.deviation_report import PerBlockMax
    from tiarapost.stream import _records as R
    from tiarapost.stream import schema as S

    for items in (2, 3, 1 << 16):
        monkeypatch.setattr(S, "JSON_SLICE_ITEMS", items)
        assert "".join(R._float_list_pieces(x)) == json.dumps(PerBlockMax(x).tolist())


def test_per_block_max_array_writes_the_same_file_as_its_list(tmp_path, monkeypatch):
    """A PerBlockMax in the summary (written from its array a slice at a time) gives the
    same stream bytes as its JSON-ready list."""
    from tiarapost.interp.deviation_report import PerBlockMax
    from tiarapost.stream import schema as S

    monkeypatch.setattr(S, "JSON_SLICE_ITEMS", 3)
    per = PerBlockMax(np.where(np.arange(20) % 4, np.linspace(0, 1e-3, 20), np.nan))
    files = []
    for v in (per, per.tolist()):
        path = tmp_path / f"{len(files)}.mcap"
        extra = {"deviation": {"max_mm": 1e-3, "per_block_max_mm": v}}
        write_stream(path, sample_chunks(3000), make_meta(extra=extra), program_text=b"G1 X1\n")
        files.append(path.read_bytes())
    assert files[0] == files[1]
    with open_stream(tmp_path / "0.mcap") as r:
        assert r.block_summary() == {"deviation.per_block_max_mm": per.tolist()}
