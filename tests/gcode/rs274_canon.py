"""``rs274 -g`` on a program text, for the unit tests of one code (cycles, splines, cutter
compensation, feed modes); the file-level differential oracle is ``rs274_oracle.py``.

rs274 keeps its tool data in a memory-mapped file ``$HOME/.tool.mmap`` (LinuxCNC 2.9's
``libtooldata``; ``/tmp`` without HOME), created with O_TRUNC by every rs274 process of the
user: two runs at the same time see each other's tool table (a "G41 D1" of one got the
other's diameter) or fail at random. Each run here gets the test's own ``HOME``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

RS274 = shutil.which("rs274")
needs_rs274 = pytest.mark.skipif(RS274 is None, reason="LinuxCNC's rs274 is not installed "
                                 "(Debian package linuxcnc-uspace)")

_CALL = re.compile(r"^\s*\d+ N\S* +([A-Z_0-9]+)\((.*)\)\s*$")
_KIND = {"STRAIGHT_TRAVERSE": "rapid", "STRAIGHT_FEED": "feed", "ARC_FEED": "arc",
         "DWELL": "dwell", "NURBS_FEED": "nurbs"}


def canon(text: str, tmp_path, tool_table=None):
    """(moves, feeds, error) of ``text`` run by ``rs274 -g`` (``-t tool_table`` if given; rs274
    reads it in inches): moves ``(kind, values)`` in program units (an arc: its first 6
    ARC_FEED values; a dwell ``(seconds, 0, 0)``; nurbs ``None``), the feeds set
    (``SET_FEED_RATE``, units/min), and ``None`` or the message rs274 stopped on."""
    path = tmp_path / "prog.ngc"
    path.write_text(text)
    private = tmp_path / "rs274-tmp"
    private.mkdir(exist_ok=True)
    table = ["-t", str(tool_table)] if tool_table is not None else []
    out = subprocess.run([RS274, *table, "-g", str(path)], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path, stdin=subprocess.DEVNULL,
                         env={**os.environ, "HOME": str(private), "TMPDIR": str(private)})
    moves, feeds = [], []
    for raw in out.stdout.splitlines():
        m = _CALL.match(raw)
        if not m:
            continue
        name, args = m.groups()
        if name == "SET_FEED_RATE":
            feeds.append(float(args))
        kind = _KIND.get(name)
        if kind is None:
            continue
        if kind == "nurbs":
            moves.append((kind, None))
            continue
        vals = [float(v) for v in args.split(",") if v.strip()]
        if kind == "dwell":
            moves.append((kind, (vals[0], 0.0, 0.0)))
        else:
            moves.append((kind, tuple(vals[:6] if kind == "arc" else vals[:3])))
    errors = [s.strip() for s in out.stderr.splitlines()
              if s.strip() and s.strip() != "executing"]
    return moves, feeds, errors[0] if errors else None
