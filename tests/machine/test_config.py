"""Machine file loading: every missing or malformed field is an error naming file and field."""
import numpy as np
import pytest

from tiarapost.errors import MachineFileError
from tiarapost.machine import bundled_machine_path, load_machine, load_machine_config


def _variant(tmp_path, old, new):
    text = bundled_machine_path().read_text()
    assert old in text
    p = tmp_path / "m.toml"
    p.write_text(text.replace(old, new, 1))
    return p


def test_bundled_loads():
    cfg = load_machine_config()
    assert cfg.servo.blu_mm == pytest.approx(20 / 8192)
    assert cfg.dynamics.jerk_mm_s3 == 400000
    assert np.allclose(cfg.program.start_G, [0, 0, 1990])
    assert len(cfg.hash) == 64


@pytest.mark.parametrize("old,new,field", [
    ("R_low = 965.0", "", "frame.R_low"),
    ("R_low = 965.0", "R_low = \"big\"", "frame.R_low"),
    ("H_L = [46.0, 37.0, 44.1, 44.3, 45.7, 42.0]", "H_L = [46.0, 37.0]", "frame.H_L"),
    ("vel_peak = 600.0", "vel_peak = -1.0", "dynamics.vel_peak"),
    ("[servo]", "[servox]", "[servo]"),
    ("jerk_peak = 400000.0", "jerk_peak = nan", "dynamics.jerk_peak"),
])
def test_bad_field_is_named(tmp_path, old, new, field):
    p = _variant(tmp_path, old, new)
    with pytest.raises(MachineFileError) as e:
        load_machine_config(p)
    assert field in str(e.value) and str(p) in str(e.value)


def test_unreadable_and_invalid_toml(tmp_path):
    with pytest.raises(MachineFileError, match="cannot read"):
        load_machine_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [1,")
    with pytest.raises(MachineFileError, match="not valid TOML"):
        load_machine_config(bad)


def test_overrides_replace_chain_values(tmp_path):
    p = _variant(tmp_path, "[work_offsets]",
                 "[overrides]\nleg_length = [1600.0, 1600.0, 1600.0, 1600.0, 1600.0, 1600.0]\n"
                 "[work_offsets]")
    m = load_machine(p)
    assert np.allclose(m.L, 1600.0) and m.overridden == ("L",)
    p2 = _variant(tmp_path, "[work_offsets]", "[overrides]\nleg_lenght = [1.0]\n[work_offsets]")
    with pytest.raises(MachineFileError, match="overrides.leg_lenght"):
        load_machine(p2)


def test_design_change_propagates(tmp_path):
    """A modified machine is a parameter edit: a longer leg gap lengthens that leg."""
    p = _variant(tmp_path, "Leg_Gap = [8.14,", "Leg_Gap = [9.14,")
    m = load_machine(p)
    assert m.L[0] == pytest.approx(1597.14)
