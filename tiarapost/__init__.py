"""tiarapost: CAM post-processor and trajectory compiler for the Tiara hexapod.

The public API is what this module re-exports; everything else is private.
"""
from __future__ import annotations

__version__ = "0.1.0"

from importlib import resources as _resources


def grammar_text(name: str = "rs274.lark") -> str:
    """The text of a grammar file shipped in ``tiarapost.grammars`` (top-level ``grammars/``)."""
    return _resources.files("tiarapost.grammars").joinpath(name).read_text(encoding="utf-8")
