"""Play what was verified (issue 13, items 2 and 3): one open file, no memory map, every chunk's
digest compared with the verified one as it is read."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from _streamgen import PROGRAM, cut, make_meta, sample_chunks, stored

from tiarapost.errors import StreamError
from tiarapost.machine import load_machine
from tiarapost.runtime.play import check_stream
from tiarapost.stream import open_stream, verify_stream, write_stream
from tiarapost.stream import schema as S
from tiarapost.stream._layout import parse_layout


def _positions(chunks) -> np.ndarray:
    return np.concatenate([c.position for c in chunks])


def test_truncated_under_an_open_reader_is_a_stream_error_not_sigbus(good_file):
    """With the memory map, reading a chunk past the new end of the file killed the process
    with SIGBUS (exit -7 here); now it is a StreamError. Run in a child so a signal would
    show as its exit status instead of killing the test run."""
    code = textwrap.dedent(f"""
        import os
        from tiarapost.errors import StreamError
        from tiarapost.stream import open_stream, verify_stream
        path = {str(good_file)!r}
        r = open_stream(path)
        assert verify_stream(r).ok
        os.truncate(path, os.path.getsize(path) // 3)
        try:
            for c in r.chunks():
                pass
        except StreamError as exc:
            print("StreamError:", exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, (out.returncode, out.stderr)
    assert "StreamError:" in out.stdout and "shortened" in out.stdout, out.stdout


def test_truncated_while_playing_stops_with_stream_error(good_file):
    with open_stream(good_file) as r:
        assert verify_stream(r).ok
        it = r.chunks()
        next(it)
        os.truncate(good_file, 2000)
        with pytest.raises(StreamError):
            for _ in it:
                pass


def test_in_place_rewrite_after_verification_is_detected(good_file):
    lay = parse_layout(good_file.read_bytes())
    # the second setpoint chunk (each follows its side chunk of /preview and /tool_pose)
    ci = [c for c in lay.chunk_indexes if S.SETPOINT_CHANNEL in c.message_index_offsets][1]
    number = lay.chunk_indexes.index(ci)
    with open_stream(good_file) as r:
        assert verify_stream(r).ok
        with open(good_file, "r+b") as f:            # one flipped bit inside chunk 1
            f.seek(ci.chunk_start_offset + ci.chunk_length - 700)
            b = f.read(1)
            f.seek(-1, os.SEEK_CUR)
            f.write(bytes([b[0] ^ 0x04]))
        it = r.chunks()
        next(it)                               # the first setpoint chunk is still verified
        with pytest.raises(StreamError, match=f"chunk {number} .*changed since verification"):
            next(it)


def test_in_place_rewrite_with_another_valid_stream_is_detected(tmp_path):
    """The replacement is a whole, valid stream of the same size (every CRC right): only
    the digests recorded by the verification can tell."""
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_stream(a, sample_chunks(9000), make_meta(), compression="none")
    write_stream(b, sample_chunks(9000, jerk=1.5e5), make_meta(), compression="none")
    assert a.stat().st_size == b.stat().st_size and verify_stream(b).ok
    with open_stream(a) as r:
        assert verify_stream(r).ok
        with open(a, "r+b") as f:
            f.write(b.read_bytes())
        with pytest.raises(StreamError, match="chunk 0 .*changed since verification"):
            next(r.chunks())


def test_rename_swap_after_open_is_harmless(good_file, tmp_path):
    ref = _positions(sample_chunks(12000))
    other = tmp_path / "other.mcap"
    write_stream(other, sample_chunks(12000, jerk=1e5), make_meta(), PROGRAM)
    with open_stream(good_file) as r:
        assert verify_stream(r).ok
        os.replace(other, good_file)              # the path now names another file
        got = _positions(r.chunks())
    np.testing.assert_array_equal(got, stored({"position": ref})["position"])


def test_check_stream_returns_the_verified_open_reader(good_file):
    m = load_machine()   # inside its strokes: the generator's ±36 mm moved to 100 mm
    chunks = [dataclasses.replace(c, position=c.position + 100.0) for c in sample_chunks(6000)]
    write_stream(good_file, chunks, make_meta(machine_hash=m.hash,
                                              position_range_mm=((0.0, 720.0),) * 6))
    reader, why = check_stream(str(good_file), m)
    assert why is None, why
    with reader:
        assert reader.verified is not None and reader.verified.ok
        assert len(reader.verified.chunk_digests) == len(reader.layout.chunk_indexes)
        data = bytearray(good_file.read_bytes())
        ci = reader.layout.chunk_indexes[0]
        data[ci.chunk_start_offset + 200] ^= 0x80
        with open(good_file, "r+b") as f:
            f.write(bytes(data))
        with pytest.raises(StreamError, match="changed since verification"):
            next(reader.chunks())


def test_a_reader_that_failed_verification_does_not_play(tmp_path):
    path = tmp_path / "m.mcap"
    write_stream(path, [cut(sample_chunks(6000), 0, 4500)], make_meta())   # ends in motion
    with open_stream(path) as r:
        res = verify_stream(r)
        assert not res.ok and r.verified is res
        with pytest.raises(StreamError, match="failed verification"):
            next(r.chunks())
    reader, why = check_stream(str(path), load_machine())
    assert reader is None and "not verified" in why


def test_expect_from_another_file_is_refused(good_file, tmp_path):
    other = tmp_path / "o.mcap"
    write_stream(other, sample_chunks(12000, jerk=1e5), make_meta())
    res = verify_stream(other)
    with open_stream(good_file) as r:
        with pytest.raises(StreamError, match="changed since verification"):
            next(r.chunks(expect=res))


def test_chunks_raise_only_stream_error(good_file):
    r = open_stream(good_file)
    verify_stream(r)
    r.close()
    with pytest.raises(StreamError):
        next(r.chunks())


def test_memory_is_bounded_by_about_a_chunk(tmp_path):
    """No slice of a map (which copied the whole data section for its CRC): the verify and
    read peaks stay a few MB for a 39 MB file."""
    import tracemalloc

    path = tmp_path / "big.mcap"
    write_stream(path, sample_chunks(150000), make_meta(), compression="none")
    size = path.stat().st_size
    tracemalloc.start()
    try:
        with open_stream(path) as r:
            assert verify_stream(r).ok
            assert sum(len(c) for c in r.chunks()) == 150000
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert size > 30e6 and peak < 12e6, (size, peak)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "s.mcap"
    os.mkfifo(fifo)
    with pytest.raises(StreamError, match="not a regular file"):
        open_stream(fifo)
    assert not verify_stream(fifo).ok
