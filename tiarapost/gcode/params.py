"""The parameter table of RS274/NGC (LinuxCNC): numbered ``#1``–``#5602``, named local
``#<name>`` and global ``#<_name>`` parameters.

Contract between the language layer (expressions, O-word control flow: it owns this module
and may extend it) and the interpreter (offsets, G10, G28/G30, tools: it reads and writes
numbered parameters through :meth:`Parameters.get` / :meth:`Parameters.set` and provides the
read-only *live* parameters, e.g. #5420–#5428 the current position, through ``live``).

Numbers follow LinuxCNC's parameter table (docs/gcode.md, "Parameters"): #1–#30 are the
arguments of a subroutine call (local to it), #31–#5000 free, #5161–#5169 G28 home,
#5181–#5189 G30 home, #5210–#5219 G92 offset, #5220 the current coordinate system (1–9),
#5221–#5390 G54…G59.3 origins (stride 20: X Y Z A B C U V W and the XY rotation R at +9),
#5400–#5410 tool, #5420–#5428 current position (read-only, live).
"""
from __future__ import annotations

from typing import Callable

MAX_NUMBERED = 5602
"""Largest parameter number LinuxCNC 2.9 accepts."""


class Parameters:
    """Numbered and named parameters (values are floats; unset numbered ones read 0)."""

    __slots__ = ("numbered", "globals", "live")

    def __init__(self):
        self.numbered: dict[int, float] = {}
        self.globals: dict[str, float] = {}
        self.live: Callable[[int], float | None] | None = None
        """Set by the interpreter: ``live(n)`` is the value of a read-only parameter n (e.g.
        #5420–#5428) or ``None`` when n is an ordinary stored one."""

    def get(self, n: int) -> float:
        """Value of numbered parameter ``n`` (0.0 when never set)."""
        if self.live is not None:
            v = self.live(n)
            if v is not None:
                return v
        return self.numbered.get(n, 0.0)

    def set(self, n: int, value: float) -> None:
        """Store numbered parameter ``n`` (no range check here: the caller words the error)."""
        self.numbered[n] = float(value)
