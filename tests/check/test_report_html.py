"""The HTML feasibility report: parse the page and decode its embedded PNGs."""
from __future__ import annotations

import base64
import shutil
import struct
import subprocess
from html.parser import HTMLParser

import pytest

from tiarapost.blocks import Block, Pose
from tiarapost.check import check_program
from tiarapost.machine import load_machine
from tiarapost.report.html import render_html, write_html

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
Z = (0.0, 0.0, 1.0)


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.images, self.tags, self.text = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs))

    def handle_data(self, data):
        self.text.append(data)


def _blk(i, a, b):
    return Block(index=i, line=i + 1, column=1, kind="linear", start=Pose(a, Z), end=Pose(b, Z),
                 feed_mm_s=50.0)


@pytest.fixture(scope="module")
def page_and_report():
    m = load_machine()
    blocks = [_blk(0, (0.0, 0.0, 1990.0), (0.0, 0.0, 2100.0)),
              _blk(1, (0.0, 0.0, 2100.0), (300.0, 200.0, 2100.0)),
              _blk(2, (300.0, 200.0, 2100.0), (0.0, 0.0, 1959.0))]
    r = check_program(m, blocks)
    return m, r, render_html(r, m, program_name="t<1>.ngc", workspace_step_mm=80.0)


def test_page_parses_and_names_the_violation(page_and_report):
    _, r, page = page_and_report
    p = _Page()
    p.feed(page)
    p.close()
    text = " ".join(p.text)
    assert {"html", "head", "body", "table", "img"} <= set(p.tags)
    assert "NOT FEASIBLE" in text and "t<1>.ngc" in text       # escaped in source, text here
    assert "<1>" not in page                                    # …so not raw in the markup
    assert "stroke (below_home)" in text and "axis 4" in text


def test_embedded_images_are_pngs(page_and_report):
    _, _, page = page_and_report
    p = _Page()
    p.feed(page)
    assert len(p.images) == 3
    for img in p.images:
        head, data = img["src"].split(",", 1)
        assert head == "data:image/png;base64"
        png = base64.b64decode(data, validate=True)
        assert png[:8] == PNG_SIGNATURE and png[12:16] == b"IHDR"
        w, h = struct.unpack(">II", png[16:24])
        assert w >= 600 and h >= 300


def test_write_html_is_atomic_and_complete(page_and_report, tmp_path):
    m, r, _ = page_and_report
    out = tmp_path / "report.html"
    write_html(r, m, out, workspace_step_mm=80.0)
    assert out.read_text(encoding="utf-8").rstrip().endswith("</html>")
    assert [f.name for f in tmp_path.iterdir()] == ["report.html"]      # no temp left behind


@pytest.mark.skipif(not (shutil.which("chromium") or shutil.which("chromium-browser")),
                    reason="chromium not installed")
def test_chromium_screenshot(page_and_report, tmp_path):
    m, r, _ = page_and_report
    out = tmp_path / "report.html"
    write_html(r, m, out, workspace_step_mm=80.0)
    shot = tmp_path / "shot.png"
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    subprocess.run([exe, "--headless", "--no-sandbox", "--disable-gpu",
                    f"--screenshot={shot}", "--window-size=1200,2400", out.as_uri()],
                   check=True, timeout=60, capture_output=True)
    data = shot.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 20_000


# --- issue 15 item 8: what the pictures show ------------------------------------------------

def _tilted_blk(i, a, b, na, nb):
    return Block(index=i, line=10 * (i + 1), column=1, kind="linear", start=Pose(a, na),
                 end=Pose(b, nb), feed_mm_s=50.0)


@pytest.fixture(scope="module")
def tilted():
    """A program whose tool tilts to 10° about Y and back while it moves at two heights."""
    import numpy as np

    m = load_machine()
    t = np.radians(10.0)
    nt = (float(np.sin(t)), 0.0, float(np.cos(t)))
    blocks = [_tilted_blk(0, (0.0, 0.0, 2100.0), (150.0, 0.0, 2100.0), Z, nt),
              _tilted_blk(1, (150.0, 0.0, 2100.0), (150.0, 100.0, 2200.0), nt, nt),
              _tilted_blk(2, (150.0, 100.0, 2200.0), (0.0, 0.0, 2200.0), nt, Z)]
    return m, check_program(m, blocks)


def _cbar_labels(fig):
    return [a.get_ylabel() for a in fig.axes if a.get_label() == "<colorbar>"]


def _axes3d(fig):
    return [a for a in fig.axes if a.name == "3d"]


def test_workspace_xy_view_has_a_colour_bar_and_3d_z_matches_the_report(tilted):
    import matplotlib.pyplot as plt

    from tiarapost import workspace as wsm
    from tiarapost.report import feasibility_plots as fp

    m, r = tilted
    ws_fig = wsm.figure(wsm.compute(m, step_mm=80.0))
    rep_fig, _ = fp.workspace_view(r, m, step_mm=80.0)
    try:
        assert any("Z_B" in lab for lab in _cbar_labels(ws_fig))
        assert any("reachable" in lab for lab in _cbar_labels(rep_fig))
        (a,), (b,) = _axes3d(ws_fig), _axes3d(rep_fig)
        assert a.zaxis_inverted() and b.zaxis_inverted()       # Z_B toward the floor, both
        assert a.get_zlabel() == b.get_zlabel() == wsm.Z_AXIS_LABEL
    finally:
        plt.close(ws_fig)
        plt.close(rep_fig)


def test_xy_map_uses_the_programs_own_orientations_and_heights(tilted):
    import matplotlib.pyplot as plt
    import numpy as np

    from tiarapost import workspace as wsm
    from tiarapost.report import feasibility_plots as fp

    m, r = tilted
    reg = wsm.program_region(m, r.trace.G, r.trace.n, step_mm=80.0)
    tilts = np.degrees(np.arccos(reg.axes[:, 2]))
    assert tilts.min() < 0.1 and abs(tilts.max() - 10.0) < 0.1 and len(reg.axes) > 2
    assert reg.z_span_mm == pytest.approx((2100.0, 2200.0))
    # oracle: a column's share is the fraction of (axis, Z) combinations reachable there
    i, j = np.argwhere((reg.share > 0) & (reg.share < 1))[0]
    xy = [reg.x_mm[i, j], reg.y_mm[i, j]]
    ok = [wsm.reachable(m, np.array([[*xy, c[3]]]), c[:3])[0] for c in reg.combos]
    assert reg.share[i, j] == pytest.approx(np.mean(ok))
    # the untilted workspace at one height is not what the map shows
    flat = wsm.reachable(m, np.c_[reg.x_mm.ravel(), reg.y_mm.ravel(),
                                  np.full(reg.x_mm.size, 2100.0)], Z).reshape(reg.x_mm.shape)
    assert np.any(flat != reg.all_ok)
    fig, info = fp.workspace_view(r, m, step_mm=80.0)
    plt.close(fig)
    assert info["axes"] == len(reg.axes) and abs(info["tilt_max_deg"] - 10.0) < 0.1
    page = render_html(r, m, workspace_step_mm=80.0)
    p = _Page()
    p.feed(page)
    text = " ".join(p.text)
    assert "tilt up to 10.0°" in text and f"{info['combos']} (tool axis, height)" in text


def test_violation_start_and_worst_in_report_json_and_html(page_and_report):
    m, r, page = page_and_report
    v = next(v for b in r.blocks for v in b.violations if v.kind == "stroke")
    d = v.to_dict()
    assert d["start"]["at"] == v.span[0] < d["worst"]["at"] == v.at
    assert d["start"]["G"] != d["worst"]["G"] and d["worst"]["G"] == list(v.G)
    p = _Page()
    p.feed(page)
    text = " ".join(p.text)
    assert "starts at" in text and "worst at" in text
    start = ", ".join(f"{c:.2f}" for c in v.start_G)
    worst = ", ".join(f"{c:.2f}" for c in v.G)
    assert start in text and worst in text
    assert f"{v.span[0]:.3f}" in r.table() and f"{v.at:.3f}" in r.table()


def test_profiles_mark_source_lines_and_violation_start_and_worst(page_and_report, tilted):
    import numpy as np

    from tiarapost.report import feasibility_plots as fp

    m, r, _ = page_and_report
    x = fp._progress(r, m)
    xc, xl, labels = fp.line_marks(r, x)
    assert list(labels) == [b.line for b in r.blocks]          # 3 blocks on 3 lines
    assert np.all(np.diff(xl) > 0) and xl[0] == x[0]
    marks = fp.violation_marks(r)
    assert len(marks["start"]) >= 1
    assert np.all(marks["start"] <= marks["worst"]) and np.all(marks["worst"] <= marks["end"])
    assert np.any(marks["start"] < marks["worst"])
