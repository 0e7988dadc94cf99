"""BlockTable: the packed program gives back the parsed blocks, field for field."""
from __future__ import annotations

from pathlib import Path

import pytest

from tiarapost.blocktable import BlockTable, load_program_compact
from tiarapost.gcode import load_program

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.mark.parametrize("name", ["circle.ngc", "five_axis.ngc", "rectangle_blended.csv"])
def test_packed_program_equals_the_parsed_one(name):
    ref = load_program(EXAMPLES / name)
    got = load_program_compact(EXAMPLES / name)
    assert got.name == ref.name and got.source_sha256 == ref.source_sha256
    assert len(got.blocks) == len(ref.blocks)
    assert tuple(got.blocks) == ref.blocks
    assert got.blocks[2:5] == ref.blocks[2:5] and got.blocks[-1] == ref.blocks[-1]
    assert list(got.blocks.length_mm()) == pytest.approx([b.length_mm for b in ref.blocks])


def test_small_batches_and_empty():
    ref = load_program(EXAMPLES / "helix.ngc").blocks
    assert tuple(BlockTable.from_blocks(ref, batch=7)) == ref
    assert len(BlockTable.from_blocks(())) == 0
    with pytest.raises(IndexError):
        BlockTable.from_blocks(ref[:3])[3]


def test_narrowed_storage_gives_back_every_value_and_float64_columns():
    """Floats that are float32 values stored as float32, small ints narrower, a start pose
    stored only where it is not the previous block's end: the blocks and columns are the
    parsed ones, bit for bit (−0.0, a feed that is not a float32 value, a gap)."""
    import dataclasses

    import numpy as np

    from tiarapost.blocks import Pose
    from tiarapost.blocktable import columns

    ref = list(load_program(EXAMPLES / "five_axis.ngc").blocks)
    ref[3] = dataclasses.replace(ref[3], feed_mm_s=1 / 3, tolerance_mm=-0.0)
    ref[7] = dataclasses.replace(ref[7], start=Pose((1.0, -0.0, 2000.0), (0.0, 0.0, 1.0)))
    ref[8] = dataclasses.replace(ref[8], line=10 ** 7, tool=-3)
    table = BlockTable.from_blocks(ref, batch=5)
    assert tuple(table) == tuple(ref)
    assert [repr(b) for b in table] == [repr(b) for b in ref]       # −0.0 stays −0.0
    assert table.nbytes() < 100 * len(ref)                          # was 172 B a block
    for name in ("feed_mm_s", "tolerance_mm", "line", "tool", "start.G", "start.n", "end.G"):
        got, want = columns(table, name)[0], columns(ref, name)[0]
        assert got.dtype.kind == want.dtype.kind and got.dtype.itemsize >= 4
        assert np.array_equal(got.view(np.uint8), np.asarray(want, got.dtype).view(np.uint8))
    assert table[7].start.G == (1.0, -0.0, 2000.0) and table[8].line == 10 ** 7
    assert table[5:9] == tuple(ref[5:9])
