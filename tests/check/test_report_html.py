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
