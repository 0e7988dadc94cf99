"""The path's block columns read from a BlockTable are those read from its Blocks."""
import numpy as np

from tiarapost.blocktable import BlockTable
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.interp._blockcols import block_columns, column_batches, table_columns
from tiarapost.machine import load_machine

TEXT = ("G90 G21 G64 P0.02\nG0 X0 Y0 Z2064\nG1 X-40 Y20 F3000\nX-38 Y21 A2\nG4 P0.1\n"
        "G2 X-20 Y26 R16\nG61 G1 X10 Y-5 B3\nM1\nG64 G1 X12\nG0 Z2070\nG1 X14 F900\nM2\n")


def test_table_columns_are_block_columns_bit_for_bit():
    m = load_machine()
    blocks = parse_program(TEXT, GcodeSettings.from_machine(m.config)).blocks
    table = BlockTable.from_blocks(blocks)
    for lo, hi in ((0, len(blocks)), (0, 1), (3, 7), (len(blocks) - 2, len(blocks))):
        a, b = block_columns(list(blocks[lo:hi])), table_columns(table, lo, hi)
        assert a.keys() == b.keys()
        for k in a:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
            assert np.array_equal(a[k], b[k]) or (a[k].dtype.kind == "f" and np.array_equal(
                a[k].view(np.int64), b[k].view(np.int64))), k
    for batch in (1, 4, 100):
        got, want = list(column_batches(table, batch)), list(column_batches(blocks, batch))
        assert len(got) == len(want)
        assert all(np.array_equal(x[k], y[k]) for x, y in zip(got, want) for k in x)
