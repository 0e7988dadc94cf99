"""Bundled examples compiled and played on the simulator to completion, following errors
reported (issue 7). The long programs (48–500 s of motion) are measured in
docs/runtime.md, not here.

The simulated drives are velocity-mode amplifiers whose top slide speed is 10 V·K_v with the
K_v identified from Table 4.1 (127 mm/s on axis 1, docs/runtime.md "Limit of the model" and
"Is eq (4.1)'s output volts or DAC bits?"); the bundled machine file's G0 feed (100 mm/s) is
chosen to stay below it. Both rectangles play with the bundled machine file unchanged.
"""
import json
from pathlib import Path

import pytest

from tiarapost import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
def _compile_and_play(capsys, out, program, machine, interpolation):
    machine_args = ["--machine", machine] if machine else []
    rc = cli.main(["compile", str(EXAMPLES / program), *machine_args, "-o", str(out),
                   "--interpolation", interpolation])
    assert rc == 0, capsys.readouterr().err[-500:]
    capsys.readouterr()
    rc = cli.main(["play", str(out), *machine_args, "--json"])
    return rc, json.loads(capsys.readouterr().out)


def _assert_completed(rc, doc, out):
    assert rc == 0 and doc["completed"] and doc["stopped_by"] is None, doc["events"][-1:]
    from tiarapost.stream import open_stream

    with open_stream(out) as r:
        assert doc["cycles"] == r.sample_count
    fe = doc["max_following_error_counts"]
    assert len(fe) == 6 and all(0 < e < 100 for e in fe)        # limit is 2048 counts
    assert doc["deadline_misses"] == 0 and doc["loop_cost_us"]["p99"] is not None


@pytest.mark.parametrize("interpolation", ["joint", "cartesian"])
def test_thesis_rectangle_blocks_play_on_sim_with_the_bundled_machine(capsys, tmp_path,
                                                                      interpolation):
    out = tmp_path / "rect_csv.mcap"
    rc, doc = _compile_and_play(capsys, out, "rectangle_blended.csv", None, interpolation)
    _assert_completed(rc, doc, out)


@pytest.mark.parametrize("interpolation", ["joint", "cartesian"])
def test_rectangle_blended_plays_on_sim(capsys, tmp_path, interpolation):
    out = tmp_path / "rect.mcap"
    rc, doc = _compile_and_play(capsys, out, "rectangle_blended.ngc", None, interpolation)
    _assert_completed(rc, doc, out)
