"""The thesis block CSV (§5.5 Wr_Tp, §5.6)."""
import pytest

from tiarapost.errors import ProgramErrors
from tiarapost.gcode import GcodeSettings, load_program, read_thesis_csv
from tiarapost.gcode.thesis_csv import COLUMNS

HEAD = ",".join(COLUMNS)


def write(tmp_path, body, header=HEAD):
    p = tmp_path / "b.csv"
    p.write_text(f"# comment\n{header}\n{body}")
    return p


def test_blocks_dwell_and_blend(tmp_path):
    p = write(tmp_path, "0,-100,2064,0,0,1,-200,100,2064,0,0,1,20,single,0.05\n"
                        "-200,100,2064,0,0,1,0,-100,2064,0,0,1.0001,32,blended,0\n")
    bs = read_thesis_csv(p, GcodeSettings()).blocks
    assert [b.kind for b in bs] == ["linear", "dwell", "linear"]
    assert bs[0].blend == "exact" and bs[0].feed_mm_s == 20.0 and bs[1].dwell_s == 0.05
    assert bs[2].blend == "blended" and bs[2].end.n == (0.0, 0.0, 1.0)   # normalised
    assert [b.line for b in bs] == [3, 3, 4]
    assert load_program(p, GcodeSettings()).blocks == bs


def test_optional_tolerance_column(tmp_path):
    p = write(tmp_path, "0,0,2064,0,0,1,1,0,2064,0,0,1,20,blended,0,0.01\n",
              header=HEAD + ",tolerance_mm")
    (b,) = read_thesis_csv(p).blocks
    assert b.tolerance_mm == 0.01


@pytest.mark.parametrize("body, line, column, fragment", [
    ("0,0,2064,0,0,1,1,0,2064,0,0,1,-5,single,0\n", 3, 31, "feed_mm_s must be > 0"),
    ("0,0,2064,0,0,1,1,0,2064,0,0,1,5,fast,0\n", 3, 33, "move must be"),
    ("0,0,2064,0,0,2,1,0,2064,0,0,1,5,single,0\n", 3, 10, "not a unit vector"),
    ("0,0,x,0,0,1,1,0,2064,0,0,1,5,single,0\n", 3, 5, "start_z: expected a number"),
    ("0,0,2064,0,0,1,1,0,2064\n", 3, 1, "expected 15 fields"),
    ("0,0,2064,0,0,1,1,0,2064,0,0,1,5,single,0\n9,0,2064,0,0,1,1,0,2064,0,0,1,5,single,0\n",
     4, 1, "previous block ended"),
])
def test_errors(tmp_path, body, line, column, fragment):
    with pytest.raises(ProgramErrors) as e:
        read_thesis_csv(write(tmp_path, body))
    err = e.value.errors[0]
    assert (err.line, err.column) == (line, column) and fragment in err.message


def test_bad_header_and_empty(tmp_path):
    with pytest.raises(ProgramErrors) as e:
        read_thesis_csv(write(tmp_path, "", header="a,b"))
    assert "bad header" in str(e.value)
    p = tmp_path / "e.csv"
    p.write_text("")
    with pytest.raises(ProgramErrors):
        read_thesis_csv(p)
    with pytest.raises(ProgramErrors):
        read_thesis_csv(tmp_path / "missing.csv")
