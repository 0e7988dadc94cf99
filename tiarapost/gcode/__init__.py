"""G-code front end: RS274/NGC (LinuxCNC dialect) or the thesis' block CSV → 5-DOF blocks.

Public API::

    settings = GcodeSettings.from_machine(load_machine_config())
    program = parse_program("part.ngc", settings)       # -> Program(blocks, name, source_sha256)
    for block in iter_blocks(open("part.ngc"), settings, "part.ngc"): ...   # streaming
    program = read_thesis_csv("rect.csv", settings)
    program = load_program(path, settings)               # by extension

Errors are :class:`tiarapost.errors.ProgramErrors` (file:line:column, caret, every error).
The syntax is ``grammars/rs274.lark``; see docs/gcode.md.
"""
from __future__ import annotations

from .interpreter import tilts_of, tool_axis
from .program import Program, iter_blocks, load_program, parse_program
from .settings import GcodeSettings, load_setup_file
from .thesis_csv import read_thesis_csv

__all__ = ["GcodeSettings", "Program", "iter_blocks", "load_program", "load_setup_file",
           "parse_program", "read_thesis_csv", "tilts_of", "tool_axis"]
