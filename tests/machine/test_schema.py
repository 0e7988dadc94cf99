"""Machine file schema (issue 13 item 6): types, units, ranges, cross-field rules, every error
reported at once with the field, value, expected range and unit; did-you-mean for unknown names."""
import copy
import json
import math
import string
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tiarapost.cli import main
from tiarapost.errors import MachineFileError
from tiarapost.machine import bundled_machine_path, load_machine, load_machine_config
from tiarapost.machine.schema import BY_SECTION, FIELDS, LENGTH_MAX_MM


def _bundled_doc() -> dict:
    return tomllib.loads(bundled_machine_path().read_text())


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def _dump(doc: dict) -> str:
    """A minimal TOML writer for machine-file documents (top-level keys, then the tables)."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for sec, table in doc.items():
        if isinstance(table, dict):
            lines.append(f"[{sec}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _variant(tmp_path, old, new, name="m.toml"):
    text = bundled_machine_path().read_text()
    assert old in text
    p = tmp_path / name
    p.write_text(text.replace(old, new, 1))
    return p


def _error(p) -> MachineFileError:
    with pytest.raises(MachineFileError) as e:
        load_machine(p)
    assert str(p) in str(e.value)
    return e.value


def test_dumper_round_trips_the_bundled_file(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text(_dump(_bundled_doc()))
    assert load_machine_config(p).raw == _bundled_doc()


# every absurd case of issue 13 item 6, each accepted with exit 0 before the schema
@pytest.mark.parametrize("old,new,field,expect", [
    ("H_frame = 1000.0", "H_frame = 1e9", "frame.H_frame", "(0, 10000] mm"),
    ("H_L = [46.0,", "H_L = [1e9,", "frame.H_L[0]", "[0, 10000] mm"),
    ("H_L = [46.0,", "H_L = [900.0,", "frame.stroke[0]", "expected > 0 mm"),
    ("Kp = [0.0016, 0.0033, 0.002,", "Kp = [0.0016, 0.0033, -0.002,", "servo.Kp[2]",
     "(0, 1] V/count"),
    ("Kd = [0.000049,", "Kd = [-0.000049,", "servo.Kd[0]", "[0, 1] V/(count/sample)"),
    ("Ki = [0.0000004,", "Ki = [-0.0000004,", "servo.Ki[0]", "[0, 1]"),
    ("dac_bits = 13", "dac_bits = 1000", "servo.dac_bits", "an integer in [8, 24] bits"),
    ("vel_peak = 600.0", "vel_peak = true", "dynamics.vel_peak", "(a boolean)"),
    ("R_low = 965.0", 'R_low = "965"', "frame.R_low", "(a string)"),
    ("encoder_lines = 2048", "encoder_lines = 2048.5", "servo.encoder_lines", "not an integer"),
    ("quadrature = 4", "quadrature = 3", "servo.quadrature", "one of {1, 2, 4}"),
    ("sample_period = 0.0003", "sample_period = 1.0", "servo.sample_period", "[1e-05, 0.1] s"),
    ("Leg_Distance = [1418.0,", "Leg_Distance = [-1418.0,", "legs.Leg_Distance[0]", "mm"),
    ("R_plat = 270.0", "R_plat = 270.0\nR_plta = 1.0", "platform.R_plta", "did you mean 'R_plat'"),
    ("format = 1", "format = true", "format", "(a boolean)"),
    ("W_off = 40.0", "W_off = 40000.0", "frame.W_off", "[-10000, 10000] mm"),
    ("aplatv = [73.88,", "aplatv = [730.88,", "platform.aplatv[0]", "[-360, 360] deg"),
    ("start_n = [0.0, 0.0, 1.0]", "start_n = [0.0, 0.0, 0.5]", "program.start_n",
     "unit vector"),
    ("start_G = [0.0, 0.0, 1990.0]", "start_G = [0.0, 0.0, 1000.0]", "program.start_G",
     "unreachable"),
    ("vector2 = [-99.5, 0.0, -9.82]", "vector2 = [0.0, 98.1, 49.988]", "slide_wedge.vector2",
     "parallel"),
    ("rapid_feed = 100.0", "rapid_feed = 700.0", "dynamics.rapid_feed", "vel_peak"),
    ("actplth = 25.4", "actplth = 2000.0", "frame.actplth", "R_low"),
    ('name = "Tiara hexapod (MMRI), nominal"', "name = 5", "name", "string"),
    ("slide_axis = [[0.0, 0.0, 1.0],", "slide_axis = [[0.0, 0.0, 2.0],", "frame.slide_axis[0][2]",
     "[-1, 1]"),
])
def test_absurd_values_are_rejected(tmp_path, old, new, field, expect):
    err = _error(_variant(tmp_path, old, new))
    line = next(m for f, m in err.problems if f == field)
    assert expect in line, line
    assert f"{field}: " in str(err)


def test_value_and_unit_in_the_message(tmp_path):
    err = _error(_variant(tmp_path, "H_frame = 1000.0", "H_frame = 1e9"))
    assert str(err).endswith("frame.H_frame: got 1000000000.0 (out of range); expected a number in "
                             "(0, 10000] mm")


def test_every_error_reported_at_once(tmp_path):
    p = _variant(tmp_path, "dac_bits = 13", 'dac_bits = 1000\nbogus = 1')
    p.write_text(p.read_text().replace("vel_peak = 600.0", "vel_peak = true")
                 .replace("Kp = [0.0016,", "Kp = [-1.0,").replace("R_low = 965.0", ""))
    err = _error(p)
    fields = [f for f, _ in err.problems]
    assert set(fields) == {"servo.dac_bits", "servo.bogus", "dynamics.vel_peak", "servo.Kp[0]",
                           "frame.R_low"}
    lines = str(err).splitlines()
    assert lines[0] == f"{p}: 5 errors" and len(lines) == 6
    assert all(any(line.strip().startswith(f + ":") for line in lines[1:]) for f in fields)


def test_did_you_mean(tmp_path):
    err = _error(_variant(tmp_path, "[servo]", "[srevo]"))
    assert "[srevo]: unknown section; did you mean 'servo'?" in str(err)
    assert "[servo]: missing section" in str(err)
    err = _error(_variant(tmp_path, "H_frame = 1000.0", "H_frme = 1000.0"))
    assert "frame.H_frme: unknown key in [frame]; did you mean 'H_frame'?" in str(err)
    err = _error(_variant(tmp_path, "format = 1", "format = 1\nKp = 1.0"))
    assert "Kp: unknown key; it belongs in [servo]" in str(err)
    err = _error(_variant(tmp_path, "[work_offsets]", "[work_offsets]\ng54 = [0.0, 0.0, 0.0]"))
    assert "work_offsets.g54: unknown key in [work_offsets]; did you mean 'G54'" in str(err)
    err = _error(_variant(tmp_path, "[work_offsets]",
                          "[overrides]\nleg_lenght = [1.0]\n[work_offsets]"))
    assert "overrides.leg_lenght: unknown key in [overrides]; did you mean 'leg_length'?" \
        in str(err)


def test_overrides_validated(tmp_path):
    six = lambda v: "[" + ", ".join([v] * 6) + "]"  # noqa: E731
    ok = _variant(tmp_path, "[work_offsets]",
                  f"[overrides]\nleg_length = {six('1600.0')}\nstroke = {six('700.0')}\n"
                  f"slide_axis = {six('[0.0, 0.0, 1.0]')}\n[work_offsets]")
    m = load_machine(ok)
    assert m.overridden == ("L", "U", "stroke") and np.allclose(m.stroke, 700.0)
    for bad, field in [(f"leg_length = {six('-1600.0')}", "overrides.leg_length[0]"),
                       (f"stroke = {six('0.0')}", "overrides.stroke[0]"),
                       (f"slide_axis = {six('[0.0, 0.6, 0.6]')}", "overrides.slide_axis[0]"),
                       ("platform_joint = [[1.0, 2.0, 3.0]]", "overrides.platform_joint"),
                       ("slide_joint_home = 5", "overrides.slide_joint_home")]:
        err = _error(_variant(tmp_path, "[work_offsets]", f"[overrides]\n{bad}\n[work_offsets]"))
        assert field in [f for f, _ in err.problems], str(err)


def test_work_offsets_validated(tmp_path):
    ok = _variant(tmp_path, "[work_offsets]", "[work_offsets]\nG54 = [10, 20.5, -30]")
    assert np.allclose(load_machine_config(ok).program.work_offsets["G54"], [10, 20.5, -30])
    err = _error(_variant(tmp_path, "[work_offsets]", '[work_offsets]\nG55 = [0, "x", 1e6]'))
    assert {f for f, _ in err.problems} == {"work_offsets.G55[1]", "work_offsets.G55[2]"}


# ---- property: any field of the bundled file made wrong is refused, never a traceback -----------

def _invalid_scalar(fd):
    """Strategy of scalar values that ``fd`` must refuse (wrong type or out of range)."""
    wrong_type = st.one_of(st.booleans(), st.text(string.ascii_letters + string.digits + " .-",
                                                   max_size=8),
                           st.just([]), st.just({"a": 1}),
                           st.sampled_from([math.nan, math.inf, -math.inf]))
    r = fd.range
    if fd.kind == "int":
        lo, hi = (min(r.choices), max(r.choices)) if r.choices else (r.lo, r.hi)
        bad = st.one_of(st.integers(max_value=int(lo) - 1), st.integers(min_value=int(hi) + 1),
                        st.integers(min_value=int(lo), max_value=int(hi)),
                        st.floats(allow_nan=False, allow_infinity=False))
        bad = bad.filter(lambda x: isinstance(x, float) or not r.contains(x))
    else:
        bad = st.one_of(st.floats(max_value=r.lo, allow_nan=False),
                        st.floats(min_value=r.hi, allow_nan=False),
                        st.integers(max_value=int(r.lo) - 1),
                        st.integers(min_value=int(r.hi) + 1, max_value=10**15))
        bad = bad.filter(lambda x: math.isinf(x) or not r.contains(float(x)))
    return st.one_of(wrong_type, bad)


@st.composite
def _mutation(draw):
    fd = draw(st.sampled_from(FIELDS))
    doc = _bundled_doc()
    table = doc if not fd.section else doc.setdefault(fd.section, {})
    if fd.section == "overrides":
        good = np.zeros(fd.shape) + (1.0 if fd.key in ("leg_length", "stroke") else 0.0)
        table[fd.key] = good.tolist()
    elif fd.section == "work_offsets":
        table[fd.key] = [0.0, 0.0, 0.0]
    how = draw(st.sampled_from(["element", "element", "shape", "missing", "unknown"]))
    if how == "missing" and not fd.required:
        how = "element"
    if how == "missing":
        del table[fd.key]
    elif how == "unknown":
        table[fd.key + draw(st.sampled_from(["x", "_", "2"]))] = table[fd.key]
    elif how == "shape" or not fd.shape:
        if fd.shape and how == "shape":
            n = draw(st.integers(0, 8).filter(lambda k: k != fd.shape[0]))
            table[fd.key] = [1.0] * n if draw(st.booleans()) else 1.0
        else:
            table[fd.key] = draw(_invalid_scalar(fd))
    else:
        value = copy.deepcopy(table[fd.key])
        idx = [draw(st.integers(0, d - 1)) for d in fd.shape]
        cell = value
        for i in idx[:-1]:
            cell = cell[i]
        cell[idx[-1]] = draw(_invalid_scalar(fd))
        table[fd.key] = value
    return fd, how, doc


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much])
@given(_mutation())
def test_any_invalid_field_is_refused_with_one_message(tmp_path, capsys, mutation):
    fd, how, doc = mutation
    p = tmp_path / "mutated.toml"
    p.write_text(_dump(doc))
    with pytest.raises(MachineFileError) as e:
        load_machine(p)
    assert e.value.problems and str(p) in str(e.value)
    capsys.readouterr()
    code = main(["machine", "--machine", str(p)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.startswith(f"tiarapost machine: {p}: ") and "Traceback" not in err
    assert len(err.splitlines()) == len(e.value.problems) + (len(e.value.problems) > 1)


def test_unit_vector_rows_and_lengths_bounded():
    """Every field has finite bounds (so every field has out-of-range values)."""
    for fd in FIELDS:
        r = fd.range
        assert r.choices or (math.isfinite(r.lo) and math.isfinite(r.hi)), fd.name
        if fd.unit == "mm" and not r.choices:
            assert max(abs(r.lo), abs(r.hi)) <= LENGTH_MAX_MM, fd.name
    assert BY_SECTION["servo"]["dac_bits"].kind == "int"
