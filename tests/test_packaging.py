"""The wheel carries its data: the grammar (top-level grammars/) and the bundled machine file.

CI runs the suite against a non-editable install (`pip install .`, then `pytest` from the
checkout, which does not put the source tree on sys.path), so these prove the wheel's contents.
"""
from importlib import resources

import tiarapost
from tiarapost.machine import bundled_machine_path


def test_grammar_ships_as_package_data():
    assert resources.files("tiarapost.grammars").joinpath("rs274.lark").is_file()
    text = tiarapost.grammar_text("rs274.lark")
    assert "start" in text and len(text) > 200


def test_bundled_machine_ships():
    assert bundled_machine_path().is_file()


def test_public_api_resolves():
    for name in tiarapost.__all__:
        assert getattr(tiarapost, name) is not None
    m = tiarapost.load_machine()
    ik = tiarapost.inverse(m, [0.0, 0.0, 2100.0])
    assert ik.feasible.all()
    assert abs(tiarapost.forward(m, ik.slides).G[0, 2] - 2100.0) < 1e-6
