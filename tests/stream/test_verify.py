"""verify_stream accepts good files and names the first problem of bad ones."""
from __future__ import annotations

import struct

import pytest
from _streamgen import PROGRAM, make_meta, rechunk, sample_chunks
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from _streamgen import run_command as main
from tiarapost.errors import StreamError
from tiarapost.samples import SampleChunk
from tiarapost.stream import open_stream, verify_stream, write_stream
from tiarapost.stream import writer as W
from tiarapost.stream.schema import QUANTUM
from tiarapost.stream._layout import parse_layout


def test_accepts_a_good_file(good_file):
    res = verify_stream(good_file)
    assert res.ok, res.problem
    assert res.problem is None and res.samples == 12000 and res.chunks == 6  # 3 + 3 side
    assert res.duration_s == pytest.approx(3.6 - 0.0003)   # (samples − 1) T
    # the exact motion's error (< 1e-6 mm) plus the rounding of positions to their grid
    assert 0 < res.max_continuity_error_mm < 1e-6 + QUANTUM["position"]


@pytest.mark.parametrize("cut", [1, 8, 37, 5000, -1])
def test_rejects_truncated(good_file, tmp_path, cut):
    data = good_file.read_bytes()
    bad = tmp_path / "t.mcap"
    bad.write_bytes(data[:cut] if cut > 0 else data[:len(data) // 2])
    res = verify_stream(bad)
    assert not res.ok
    assert "magic" in res.problem or "too short" in res.problem


def _chunk_payload_offset(path) -> int:
    data = path.read_bytes()
    lay = parse_layout(data)
    ci = lay.chunk_indexes[1]
    return ci.chunk_start_offset + ci.chunk_length - 1000  # inside the compressed data


def test_rejects_a_flipped_byte_inside_a_chunk(good_file, tmp_path):
    data = bytearray(good_file.read_bytes())
    data[_chunk_payload_offset(good_file)] ^= 0x01
    bad = tmp_path / "f.mcap"
    bad.write_bytes(bytes(data))
    res = verify_stream(bad)
    assert not res.ok and "CRC" in res.problem


def test_rejects_flipped_chunk_byte_even_with_a_recomputed_data_crc(good_file, tmp_path):
    """The chunk CRC alone catches a corrupted chunk (data-section CRC patched to match)."""
    import zlib

    data = bytearray(good_file.read_bytes())
    lay = parse_layout(bytes(data))
    ci = lay.chunk_indexes[0]
    data[ci.chunk_start_offset + ci.chunk_length - 500] ^= 0x10
    de = lay.footer.summary_start - 13
    assert data[de] == 0x0F
    struct.pack_into("<I", data, de + 9, zlib.crc32(bytes(data[:de])))
    bad = tmp_path / "g.mcap"
    bad.write_bytes(bytes(data))
    res = verify_stream(bad)
    assert not res.ok and "chunk" in res.problem


def test_rejects_samples_beyond_the_metadata_limits(tmp_path):
    path = tmp_path / "l.mcap"
    write_stream(path, sample_chunks(6000), make_meta(accel_mm_s2=8000.0))  # peak is 9000
    res = verify_stream(path)
    assert not res.ok and "|acceleration|" in res.problem and "exceeds" in res.problem
    write_stream(path, sample_chunks(6000), make_meta(jerk_mm_s3=1e5))
    assert "|jerk|" in verify_stream(path).problem
    write_stream(path, sample_chunks(6000), make_meta(vel_mm_s=300.0))
    assert "|velocity|" in verify_stream(path).problem
    write_stream(path, sample_chunks(6000),
                 make_meta(position_range_mm=((-30.0, 30.0),) * 6))   # |p| reaches 36.45
    assert "outside the metadata range" in verify_stream(path).problem


def test_rejects_a_gap_in_sample_times(tmp_path, monkeypatch):
    orig = W._StreamWriter.write_chunk

    def gappy(self, k0, a, next_block):  # shift every chunk after the first by 5 samples
        return orig(self, k0 + 5 if k0 else k0, a, next_block)

    monkeypatch.setattr(W._StreamWriter, "write_chunk", gappy)
    path = tmp_path / "gap.mcap"
    write_stream(path, sample_chunks(9000), make_meta())
    res = verify_stream(path)
    assert not res.ok and "not contiguous" in res.problem and "sample 4096" in res.problem


def test_rejects_positions_not_continuous_with_velocities(tmp_path):
    src = list(rechunk(sample_chunks(6000), 6000))[0]
    pos = src.position.copy()
    pos[3000:, 4] += 0.01  # a 10 µm jump
    path = tmp_path / "jump.mcap"
    write_stream(path, [SampleChunk(0, pos, src.velocity, src.acceleration, src.jerk, src.block,
                                    src.line, src.G, src.n)], make_meta())
    res = verify_stream(path)
    assert not res.ok and "samples 2999–3000 axis 4" in res.problem


def test_cli_verify_and_info(good_file, tmp_path, capsys):
    assert main(["verify", str(good_file)]) == 0
    assert "ok, 12000 samples" in capsys.readouterr().out
    assert main(["verify", str(good_file), "--json"]) == 0
    import json

    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["samples"] == 12000
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(good_file.read_bytes()[:-3])
    assert main(["verify", str(bad)]) == 1
    assert "magic" in capsys.readouterr().err
    assert main(["verify", str(tmp_path / "missing.mcap")]) == 2
    assert main(["info", str(good_file), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["samples"] == 12000 and info["channels"]["/setpoints"] == 12000
    assert info["summary"] == {"path_deviation_mm": 0.012, "segments": 7}
    assert info["limits"]["jerk_mm_s3"] == 4e5 and info["program_attached"]
    assert main(["info", str(good_file)]) == 0
    assert "/tool_pose" in capsys.readouterr().out
    assert main(["info", str(bad)]) == 1


@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "s.mcap"
    write_stream(path, sample_chunks(1500, blocks=3), make_meta(), PROGRAM)
    return path.read_bytes()


def _check_clean(tmp_path, data: bytes, name: str):
    path = tmp_path / name
    path.write_bytes(data)
    res = verify_stream(path)
    try:
        with open_stream(path) as r:
            for _ in r.chunks():
                pass
    except StreamError:
        pass
    return res


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_single_byte_flip_always_detected(small_file, tmp_path, data):
    pos = data.draw(st.integers(0, len(small_file) - 1))
    bit = data.draw(st.integers(0, 7))
    mutated = bytearray(small_file)
    mutated[pos] ^= 1 << bit
    res = _check_clean(tmp_path, bytes(mutated), "m.mcap")
    assert not res.ok, f"flip at byte {pos} bit {bit} not detected"
    assert res.problem


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, 20000), junk=st.binary(max_size=64))
def test_fuzz_truncation_and_junk(small_file, tmp_path, cut, junk):
    cut = min(cut, len(small_file) - 1)
    assert not _check_clean(tmp_path, small_file[:cut] + junk, "t.mcap").ok


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blob=st.binary(max_size=400))
def test_fuzz_random_bytes(small_file, tmp_path, blob):
    head, tail = small_file[:8], small_file[-8:]
    for data in (blob, head + blob + tail):
        assert not _check_clean(tmp_path, data, "r.mcap").ok


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_multi_byte_overwrite(small_file, tmp_path, data):
    pos = data.draw(st.integers(0, len(small_file) - 1))
    chunk = data.draw(st.binary(min_size=1, max_size=32))
    mutated = bytearray(small_file)
    mutated[pos:pos + len(chunk)] = chunk
    mutated = bytes(mutated)
    if mutated == small_file:
        return
    assert not _check_clean(tmp_path, mutated, "o.mcap").ok


@pytest.fixture(scope="module")
def uncompressed_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "u.mcap"
    write_stream(path, sample_chunks(1500, blocks=3), make_meta(), PROGRAM, compression="none")
    assert verify_stream(path).ok
    return path.read_bytes()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzz_chunk_content_with_crcs_recomputed(uncompressed_file, tmp_path, data):
    """Corrupt the records inside a chunk and fix every CRC, so the framing and sample checks
    (not the CRCs) must cope: a clean verdict or StreamError, never a traceback."""
    import zlib

    buf = bytearray(uncompressed_file)
    lay = parse_layout(uncompressed_file)
    ci = lay.chunk_indexes[0]
    head = 9 + 8 + 8 + 8 + 4 + 4 + 8  # Chunk record fields before its records
    start, size = ci.chunk_start_offset + head, ci.uncompressed_size
    pos = data.draw(st.integers(0, size - 1))
    blob = data.draw(st.binary(min_size=1, max_size=8))
    blob = blob[:size - pos]
    buf[start + pos:start + pos + len(blob)] = blob
    struct.pack_into("<I", buf, ci.chunk_start_offset + 9 + 24,
                     zlib.crc32(bytes(buf[start:start + size])))
    de = lay.footer.summary_start - 13
    struct.pack_into("<I", buf, de + 9, zlib.crc32(bytes(buf[:de])))
    res = _check_clean(tmp_path, bytes(buf), "c.mcap")
    assert res.ok or res.problem
