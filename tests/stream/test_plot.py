"""tiarapost plot: PNG/SVG files, panel selection, decimation of long streams."""
from __future__ import annotations

import numpy as np
import pytest

from _streamgen import run_command as main
from tiarapost.errors import UsageError
from tiarapost.report.profiles import _envelope, parse_what


def test_plot_png_and_svg(good_file, tmp_path):
    png, svg = tmp_path / "p.png", tmp_path / "p.svg"
    assert main(["plot", str(good_file), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["plot", str(good_file), "-o", str(svg), "--what", "jerk,position"]) == 0
    assert b"<svg" in svg.read_bytes()[:2000]


def test_plot_bad_usage(good_file, tmp_path, capsys):
    assert main(["plot", str(good_file), "-o", str(tmp_path / "p.png"), "--what", "snap"]) == 2
    assert "snap" in capsys.readouterr().err
    assert main(["plot", str(good_file), "-o", str(tmp_path / "p.txt")]) == 2
    assert main(["plot", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "p.png")]) == 2
    with pytest.raises(UsageError):
        parse_what("")


def test_envelope_keeps_extremes():
    t = np.arange(1000) * 0.0003
    x = np.zeros((1000, 6))
    x[517, 3] = 9.0
    x[12, 0] = -4.0
    t2, x2 = _envelope(t, x, 100)
    assert t2.shape == (20,) and x2.shape == (20, 6)
    assert x2[:, 3].max() == 9.0 and x2[:, 0].min() == -4.0
    assert np.all(np.diff(t2) >= 0)


def test_commands_are_registered():
    from tiarapost.cli import COMMANDS

    assert {COMMANDS[c] for c in ("info", "verify", "plot")} == {"info", "verify", "plot"}
