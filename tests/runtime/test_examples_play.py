"""A bundled example compiled and played on the simulator to completion, following errors
reported (the long thesis moves stay in benchmarks / are skipped in test_rt_log.py).

The simulated drives are velocity-mode amplifiers whose top slide speed is 10 V·K_v with the
K_v identified from Table 4.1 (127 mm/s on axis 1, docs/runtime.md "Limit of the model"),
below the bundled machine's 200 mm/s rapid feed that the joint interpolator runs at. The
test therefore compiles against a copy of the bundled machine file with the slide speed
limits at 100 mm/s (everything else, the kinematics and the servo, unchanged), so the
stream is one the simulated machine can follow.
"""
import json
import re
from pathlib import Path

import pytest

from tiarapost import cli

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
#: slide speed limits (mm/s) within every simulated axis' 10 V·K_v top speed
SIM_SAFE_SPEED_MM_S = 100.0


@pytest.fixture(scope="module")
def sim_machine(tmp_path_factory):
    from tiarapost.machine.config import bundled_machine_path

    text = bundled_machine_path().read_text()
    for key in ("vel_peak", "rapid_feed"):
        text, n = re.subn(rf"^{key}\s*=\s*[0-9.eE+-]+", f"{key} = {SIM_SAFE_SPEED_MM_S}",
                          text, flags=re.M)
        assert n == 1, key
    path = tmp_path_factory.mktemp("machine") / "tiara_sim_speeds.toml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("interpolation", ["joint", "cartesian"])
def test_rectangle_blended_plays_on_sim(capsys, tmp_path, sim_machine, interpolation):
    out = tmp_path / "rect.mcap"
    rc = cli.main(["compile", str(EXAMPLES / "rectangle_blended.ngc"), "--machine",
                   sim_machine, "-o", str(out), "--interpolation", interpolation])
    assert rc == 0, capsys.readouterr().err[-500:]
    capsys.readouterr()
    rc = cli.main(["play", str(out), "--machine", sim_machine, "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and doc["completed"] and doc["stopped_by"] is None, doc["events"][-1:]
    from tiarapost.stream import open_stream

    with open_stream(out) as r:
        assert doc["cycles"] == r.sample_count
    fe = doc["max_following_error_counts"]
    assert len(fe) == 6 and all(0 < e < 100 for e in fe)        # limit is 2048 counts
    assert doc["deadline_misses"] == 0 and doc["loop_cost_us"]["p99"] is not None
