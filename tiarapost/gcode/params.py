"""The parameter table of RS274/NGC (LinuxCNC): numbered ``#1``–``#5601``, named local
``#<name>`` and global ``#<_name>`` parameters.

Contract between the language layer (expressions, O-word control flow: it owns this module)
and the interpreter (offsets, G10, G28/G30, tools: it reads and writes numbered parameters
through :meth:`Parameters.get` / :meth:`Parameters.set` and provides the read-only *live*
parameters, e.g. #5420–#5428 the current position, through ``live``, and the predefined
named ones such as ``#<_x>`` through ``live_named``).

Numbers follow LinuxCNC's parameter table (docs/gcode.md, "Parameters"): #1–#30 are the
arguments of a subroutine call (local to it), #31–#5000 free, #5161–#5169 G28 home,
#5181–#5189 G30 home, #5210–#5219 G92 offset, #5220 the current coordinate system (1–9),
#5221–#5390 G54…G59.3 origins (stride 20: X Y Z A B C U V W and the XY rotation R at +9),
#5399–#5413 and #5420–#5428 read-only (M66 result, tool, current position).

Scoping (LinuxCNC, checked with ``rs274``): a call saves the caller's #1–#30, sets them to
the call's arguments (0 for those not given) and restores them on return; named parameters
without a leading ``_`` belong to the subroutine level that assigned them (a subroutine does
not see its caller's); ``#<_name>`` are global. Reading a named parameter never assigned is an
error; an unset numbered one reads 0.
"""
from __future__ import annotations

from typing import Callable

MAX_NUMBERED = 5601
"""Largest parameter number LinuxCNC 2.9 accepts (``#5602`` is "out of range")."""
CALL_ARGUMENTS = 30
"""#1–#30: a subroutine's arguments, saved and restored around a call."""
READ_ONLY = ((5399, 5413), (5420, 5428))
"""Inclusive ranges of numbered parameters a program may not assign (LinuxCNC 2.9)."""


def check_number(n: int) -> str | None:
    """``None`` if ``#n`` may be read, else the reason ("parameter number out of range")."""
    if 1 <= n <= MAX_NUMBERED:
        return None
    return f"parameter number out of range: #{n} (numbered parameters are #1 to #{MAX_NUMBERED})"


def check_writable(n: int) -> str | None:
    """``None`` if a program may assign ``#n``, else the reason."""
    why = check_number(n)
    if why is None and any(lo <= n <= hi for lo, hi in READ_ONLY):
        why = f"parameter #{n} is read-only"
    return why


class Parameters:
    """Numbered and named parameters (values are floats; unset numbered ones read 0).

    ``frames`` is the stack of named-local tables, one per subroutine level (``frames[0]`` is
    the main program's); :meth:`enter` / :meth:`leave` push and pop one around a call."""

    __slots__ = ("numbered", "globals", "live", "live_named", "frames", "_saved")

    def __init__(self):
        self.numbered: dict[int, float] = {}
        self.globals: dict[str, float] = {}
        self.live: Callable[[int], float | None] | None = None
        """Set by the interpreter: ``live(n)`` is the value of a read-only parameter n (e.g.
        #5420–#5428) or ``None`` when n is an ordinary stored one."""
        self.live_named: Callable[[str], float | None] | None = None
        """Set by the interpreter: ``live_named("_x")`` is the value of a predefined global
        (LinuxCNC's ``#<_x>``, ``#<_metric>`` …) or ``None`` when it has none."""
        self.frames: list[dict[str, float]] = [{}]
        self._saved: list[list[float]] = []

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

    # -- named ------------------------------------------------------------------------------
    def get_named(self, name: str) -> float | None:
        """Value of ``#<name>`` (``name`` normalised: lower case, no blanks), ``None`` if it
        was never assigned. Globals (``_name``) are asked of ``live_named`` first."""
        if name[:1] == "_":
            if self.live_named is not None:
                v = self.live_named(name)
                if v is not None:
                    return v
            v = self.globals.get(name)
            if v is None:
                v = _PREDEFINED.get(name)
                if v is not None and name == "_call_level":
                    v = float(len(self.frames) - 1)
            return v
        return self.frames[-1].get(name)

    def set_named(self, name: str, value: float) -> None:
        """Assign ``#<name>`` (a global when it starts with ``_``, else a local of this level)."""
        if name[:1] == "_":
            self.globals[name] = float(value)
        else:
            self.frames[-1][name] = float(value)

    # -- subroutine levels ------------------------------------------------------------------
    @property
    def level(self) -> int:
        """0 in the main program, 1 in a subroutine it calls, …"""
        return len(self.frames) - 1

    def enter(self, args: list[float]) -> None:
        """Start a subroutine level: save #1–#30, set them to ``args`` (then 0), new locals."""
        num = self.numbered
        self._saved.append([num.get(k, 0.0) for k in range(1, CALL_ARGUMENTS + 1)])
        for k in range(CALL_ARGUMENTS):
            num[k + 1] = float(args[k]) if k < len(args) else 0.0
        self.frames.append({})

    def leave(self, value: float | None) -> None:
        """End a subroutine level: restore #1–#30 and the caller's locals; ``#<_value>`` is
        the returned value (0 and ``#<_value_returned>`` = 0 when none)."""
        saved = self._saved.pop()
        for k, v in enumerate(saved):
            self.numbered[k + 1] = v
        self.frames.pop()
        self.globals["_value"] = 0.0 if value is None else float(value)
        self.globals["_value_returned"] = 0.0 if value is None else 1.0


_PREDEFINED = {"_value": 0.0, "_value_returned": 0.0, "_call_level": 0.0, "_task": 0.0,
               "_vmajor": 2.0, "_vminor": 9.0}
"""Predefined globals the language layer itself provides (LinuxCNC 2.9; ``_task`` = 0: not
running under LinuxCNC's task, as in ``rs274``)."""
