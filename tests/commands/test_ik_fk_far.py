"""Issue 15 item 2: `ik` far outside the workspace and `fk` that does not converge."""
import json

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from tiarapost.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_ik_far_outside_gives_per_axis_reasons(capsys):
    code, out, err = run(capsys, "ik", "1200", "0", "2100", "--json")
    doc = json.loads(out)
    assert code == 1 and not doc["feasible"] and "Traceback" not in err
    kinds = {v["axis"]: v["kind"] for v in doc["violations"] if v["kind"] != "pivot"}
    assert kinds == {2: "unreachable", 3: "unreachable", 5: "stroke"}
    assert doc["rcond"] is None                       # no Jacobian without a root
    assert doc["pivot_angles_deg"][2] == [None, None]
    code, out, _ = run(capsys, "ik", "1200", "0", "2100")
    assert code == 1 and "axis 2: unreachable (leg too short) by 186.57" in out


_V = st.one_of(st.floats(-1e300, 1e300), st.floats(-1e-300, 1e-300), st.floats(-5e3, 5e3))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(G=st.tuples(_V, _V, _V), n=st.tuples(_V, _V, _V))
def test_ik_cli_never_tracebacks(G, n, capsys):
    code, out, err = run(capsys, "ik", "--json", "--", *map(repr, G + n))
    assert "Traceback" not in err
    if not np.any(n):
        assert code == 2 and "non-zero" in err
        return
    doc = json.loads(out)
    assert code == (0 if doc["feasible"] else 1)
    assert all(v.get("by_mm", 1.0) is not None and v.get("by_mm", 1.0) > 0
               for v in doc["violations"])


def test_fk_not_converged_says_so(capsys):
    code, out, err = run(capsys, "fk", "0", "0", "0", "700", "700", "700", "--json")
    doc = json.loads(out)
    assert code == 1 and doc["converged"] is False and "did not converge" in doc["error"]
    code, out, err = run(capsys, "fk", "0", "0", "0", "700", "700", "700")
    assert code == 1 and "did not converge after" in err and "residual 170" in err
    assert "not a solution" in err
