"""Helpers of the language tests: run a program text through tiarapost (collecting its
messages) and through LinuxCNC's ``rs274 -g`` (its MESSAGE and STRAIGHT_FEED calls)."""
from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tiarapost.errors import ProgramErrors
from tiarapost.gcode import GcodeSettings, parse_program

ORIGIN = GcodeSettings(start_G=(0.0, 0.0, 0.0), work_offsets={})
RS274 = shutil.which("rs274")
needs_rs274 = pytest.mark.skipif(RS274 is None, reason="LinuxCNC's rs274 is not installed "
                                                       "(Debian package linuxcnc-uspace)")


def run(text: str, path=None, settings=ORIGIN):
    """(blocks, messages [(kind, text)], errors [ProgramError]) of a program text (or file)."""
    msgs = []
    sink = lambda file, line, kind, t: msgs.append((kind, t))  # noqa: E731
    try:
        prog = parse_program(path if path is not None else text, settings, sink=sink)
        return prog.blocks, msgs, []
    except ProgramErrors as exc:
        return None, msgs, exc.errors


def messages(text: str) -> list[str]:
    """The DEBUG/MSG texts of a program that must run without error."""
    blocks, msgs, errors = run(text)
    assert not errors, "\n".join(str(e) for e in errors)
    return [t for k, t in msgs if k in ("DEBUG", "MSG")]


def error_of(text: str):
    """The first error of a program that must fail."""
    blocks, msgs, errors = run(text)
    assert errors, "expected an error"
    return errors[0]


_MESSAGE = re.compile(r'MESSAGE\("(.*)"\)')
_FEED = re.compile(r"(STRAIGHT_FEED|STRAIGHT_TRAVERSE)\(([^)]*)\)")


def rs274(tmp_path, text: str, name: str = "prog.ngc"):
    """(messages, end points [(x, y, z)], stderr text) of ``rs274 -g`` on the program."""
    path = tmp_path / name
    path.write_text(text)
    proc = subprocess.run([RS274, "-g", str(path)], capture_output=True, text=True, timeout=60,
                          cwd=tmp_path, stdin=subprocess.DEVNULL)
    out = proc.stdout
    msgs = _MESSAGE.findall(out)
    moves = [tuple(float(v) for v in m.group(2).split(",")[:3]) for m in _FEED.finditer(out)]
    return msgs, moves, proc.stderr + out
