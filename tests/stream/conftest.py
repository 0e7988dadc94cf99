"""Fixtures for the stream tests; the generator lives in _streamgen.py (importable from here:
pytest runs with --import-mode=importlib, so this directory is put on sys.path)."""
from __future__ import annotations

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))

from _streamgen import PROGRAM, make_meta, sample_chunks  # noqa: E402

from tiarapost.stream import write_stream  # noqa: E402


@pytest.fixture
def good_file(tmp_path):
    path = tmp_path / "good.mcap"
    write_stream(path, sample_chunks(12000), make_meta(), PROGRAM)
    return path
