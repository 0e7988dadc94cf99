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
