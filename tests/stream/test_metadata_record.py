"""The per-block Metadata record written a slice at a time (issue 14): the same bytes as the
whole JSON text through ``mcap``'s ``Metadata.write``, and the data-section CRC still right."""
from __future__ import annotations

import io
import json
import zlib

import numpy as np
import pytest
from _streamgen import make_meta, sample_chunks
from mcap.records import Metadata
from mcap.stream_reader import StreamReader as McapStreamReader

from tiarapost.interp.feedrate import BlockFeeds
from tiarapost.stream import open_stream, verify_stream, write_stream
from tiarapost.stream import schema as S
from tiarapost.stream._records import _record, _write_metadata
from tiarapost.stream.writer import _Output

VALUES = [[], [1], [1, 2, 3], list(range(10)), [0.1, None, -2.5e-7, 1e300], (1, 2, 3, 4),
          [np.float64(0.25), np.int64(3), "a", "ü", {"k": [1, 2]}], np.arange(7.0), np.array([np.nan, 1.5, np.inf]),
          np.zeros((5, 2), int), np.zeros(0), np.float64(2.0), np.array(3.0), 5, None,
          "text", {"a": 1}]


@pytest.fixture
def small_slices(monkeypatch):
    monkeypatch.setattr(S, "JSON_SLICE_ITEMS", 3)   # every list crosses slice boundaries


@pytest.mark.parametrize("v", VALUES, ids=range(len(VALUES)))
def test_list_pieces_join_to_json_dumps(v, small_slices):
    assert "".join(S._json_list_pieces(v)) == json.dumps(v, default=S._json_default)


def _feeds(n, limiters=None):
    c = {"index": np.arange(n), "line": np.arange(n) + 2, "feed_mm_s": np.full(n, 10.0),
         "feed_achieved_mm_s": np.linspace(0, 10, n), "t_m_s": np.full(n, 0.1),
         "feed_ratio": np.where(np.arange(n) % 3, 0.5, np.nan)}
    if limiters is not None:
        c["limiter"] = np.arange(n) % len(limiters)
    return BlockFeeds(c, limiters)


@pytest.mark.parametrize("n", [0, 1, 7, 10])
def test_feed_columns_are_sliced_from_their_arrays(n, small_slices):
    """The per-block feed columns (arrays, and the ratio and limiter columns made JSON-ready a
    slice at a time, with no whole-column list) give the text of the row dicts; the deviation
    maxima likewise."""
    from tiarapost.interp.deviation_report import PerBlockMax

    feeds = _feeds(n, ["feed", "slide_velocity", None])
    rows = list(feeds)
    names = ["index", "line", "feed_mm_s", "feed_achieved_mm_s", "t_m_s", "feed_ratio",
             "limited_by"]
    old = "{" + ", ".join(f"{json.dumps(k)}: {json.dumps([r[k] for r in rows])}"
                          for k in names) + "}"
    assert "".join(S._columns_pieces(feeds)) == old
    cols = dict(feeds.columns())
    for k in ("feed_ratio", "limited_by"):
        assert [cols[k][i] for i in range(n)] == [r[k] for r in rows]
        if n:
            assert cols[k][-1] == rows[-1][k]
    pbm = PerBlockMax(np.array([0.5, np.nan, np.inf, 1e-3, 2.0])[:n])
    assert "".join(S._json_list_pieces(pbm)) == json.dumps(pbm.tolist())


def test_columns_pieces_are_the_old_whole_text(small_slices):
    rows = [{"index": i, "line": i + 1, "ratio": None if i % 2 else 0.5} for i in range(8)]
    old = "{" + ", ".join(f"{json.dumps(k)}: {json.dumps([r[k] for r in rows])}"
                          for k in rows[0]) + "}"
    assert "".join(S._columns_pieces(rows)) == old == S._columns_json(iter(rows))
    feeds = _feeds(10)
    old = "{" + ", ".join(f"{json.dumps(k)}: {json.dumps([r[k] for r in feeds])}"
                          for k in feeds[0]) + "}"
    assert "".join(S._columns_pieces(feeds)) == old
    assert S.rows_from_columns(json.loads(old)) == list(feeds)


def test_metadata_record_is_the_librarys_bytes(small_slices):
    extra = {"blocks": _feeds(11), "deviation": {"per_block_max_mm": [0.5, None] * 4}}
    values = S.split_per_block(extra)[1]
    assert all(isinstance(v, S.JsonPieces) for v in values.values())
    values = {"small": "ü ascii-not", **values}
    out = _Output(io.BytesIO())
    n = _write_metadata(out, S.BLOCKS_NAME, values)
    ref = _record(Metadata(name=S.BLOCKS_NAME, metadata={k: str(v) for k, v in values.items()}))
    data = out.f.getvalue()
    assert data == ref and n == len(ref) == out.pos and out.crc == zlib.crc32(ref)


def test_value_that_changes_between_passes_is_refused(monkeypatch):
    monkeypatch.setattr(S, "JSON_KEEP_BYTES", 2)      # too long to keep: encoded twice
    calls = []

    def make():
        calls.append(1)
        return iter(["[1]" if len(calls) == 1 else "[12]"])

    with pytest.raises(RuntimeError, match="sized 3"):
        _write_metadata(_Output(io.BytesIO()), "x", {"k": S.JsonPieces(make)})


@pytest.mark.parametrize("keep", [1 << 20, 5])
def test_short_value_is_encoded_once_long_one_twice(monkeypatch, keep):
    monkeypatch.setattr(S, "JSON_KEEP_BYTES", keep)
    calls = []

    def make():
        calls.append(1)
        return iter(["[1", ", 2", ", 3]"])

    out = _Output(io.BytesIO())
    _write_metadata(out, "x", {"k": S.JsonPieces(make)})
    assert out.f.getvalue() == _record(Metadata(name="x", metadata={"k": "[1, 2, 3]"}))
    assert len(calls) == (1 if keep > 9 else 2)


def test_stream_with_sliced_per_block_record(tmp_path, small_slices):
    path = tmp_path / "b.mcap"
    feeds = _feeds(50)
    extra = {"deviation": {"max_mm": 0.1, "per_block_max_mm": np.linspace(0, 1, 50)},
             "blocks": feeds}
    write_stream(path, sample_chunks(3000), make_meta(extra=extra))
    with open_stream(path) as r:
        assert r.meta.extra == {"deviation": {"max_mm": 0.1}}
        got = r.block_summary()
    assert got == {"blocks": list(feeds),
                   "deviation.per_block_max_mm": np.linspace(0, 1, 50).tolist()}
    assert verify_stream(path).ok
    with open(path, "rb") as f:       # data-section and summary CRCs, the library's reader
        assert sum(1 for _ in McapStreamReader(f, validate_crcs=True).records) > 3000
