"""The one error hierarchy of tiarapost.

Every error a user can cause derives from :class:`TiaraError`. The CLI maps each class to an
exit code (:attr:`TiaraError.exit_code`) and prints ``str(error)``; it never shows a traceback.
Exit codes follow the command-line contract: 1 = the program/file is infeasible or invalid,
2 = bad usage or unreadable input.
"""
from __future__ import annotations

import re

from dataclasses import dataclass


class TiaraError(Exception):
    """Base of every tiarapost error. ``exit_code`` is what the CLI returns for it."""

    exit_code = 2


class UsageError(TiaraError):
    """Bad command-line arguments or API use (exit 2)."""

    exit_code = 2


class OutputError(UsageError):
    """An output cannot be written where asked: a directory, device or FIFO, a missing or
    read-only directory (exit 2). See :mod:`tiarapost.outputs`."""


class MachineFileError(TiaraError):
    """A machine/setup file is missing, unreadable, or has a missing or malformed field (exit 2).

    The message names the file and the field.
    """

    exit_code = 2

    def __init__(self, path: str, field: str | None, message: str):
        self.path = str(path)
        self.field = field
        #: every (field, message) this error reports; one, unless built by :meth:`collected`
        self.problems: tuple[tuple[str | None, str], ...] = ((field, message),)
        where = f"{self.path}: {field}" if field else self.path
        super().__init__(f"{where}: {message}")

    @classmethod
    def collected(cls, path: str, problems) -> "MachineFileError":
        """One error reporting several ``(field, message)`` problems of one file, one line each
        (the plain single-problem error when there is one). ``field`` is the first problem's."""
        problems = tuple(problems)
        if len(problems) == 1:
            return cls(path, *problems[0])
        lines = "".join(f"\n  {f}: {m}" if f else f"\n  {m}" for f, m in problems)
        err = cls(path, None, f"{len(problems)} errors{lines}")
        err.field = problems[0][0]
        err.problems = problems
        return err


@dataclass(frozen=True)
class SourceLocation:
    """A place in a source file: 1-based line and column."""

    file: str
    line: int
    column: int


#: columns of the echoed source line under a ProgramError (windowed around the error)
ECHO_WIDTH = 120
_ELLIPSIS = "…"


def _char(ch: str) -> str:
    """One source character as shown: a tab → a space, other control characters (C0, DEL,
    C1, U+2028/9) escaped like ``\\x1b``, so no terminal escape sequence reaches the screen."""
    if ch == "\t":
        return " "
    o = ord(ch)
    if o < 0x20 or 0x7F <= o < 0xA0 or o in (0x2028, 0x2029):
        return f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}"
    return ch


def printable(text: str) -> str:
    """``text`` with control characters escaped (:func:`_char`): safe to print."""
    return "".join(map(_char, text)) if not text.isprintable() else text


def echo_line(source_line: str, column: int, width: int = ECHO_WIDTH) -> tuple[str, int]:
    """``(shown, caret)``: ``source_line`` with control characters escaped, cut to about
    ``width`` columns around ``column`` (1-based) with ``…`` where cut; ``caret`` is the
    0-based screen column of the error's first character in ``shown``."""
    text = source_line.rstrip("\r\n").rstrip()
    col = min(max(int(column) - 1, 0), len(text))
    lo = max(0, col - width // 2)
    hi = min(len(text), lo + width)
    lo = max(0, min(lo, hi - width))
    left = [_char(c) for c in text[lo:col]]
    right = [_char(c) for c in text[col:hi]]
    # escapes widen the text: trim it back to width, keeping the error column in view
    while sum(map(len, left)) + sum(map(len, right)) > width and len(left) > width // 4:
        left.pop(0)
        lo += 1
    while sum(map(len, left)) + sum(map(len, right)) > width and len(right) > 1:
        right.pop()
        hi -= 1
    head = _ELLIPSIS if lo > 0 else ""
    tail = _ELLIPSIS if hi < len(text) else ""
    shown_left = head + "".join(left)
    return shown_left + "".join(right) + tail, len(shown_left)


_N_WORD = re.compile(r"\s*(?:/\s*)?[Nn]\s*(\d{1,9})(?![0-9.])")
"""An N word first on a line (after an optional block delete)."""


class ProgramError(TiaraError):
    """A part program is malformed (exit 1: invalid). Carries file, 1-based line and column.

    ``source_line`` is the offending line's text, used to draw a caret under ``column``.
    A program may have several errors; :class:`ProgramErrors` groups them.
    """

    exit_code = 1

    def __init__(self, file: str, line: int, column: int, message: str, source_line: str = ""):
        self.file = str(file)
        self.line = int(line)
        self.column = int(column)
        self.message = message
        self.source_line = source_line
        super().__init__(self.render())

    @property
    def n_number(self) -> int | None:
        """The line's own block number (``N120 G1 …`` → 120), or ``None``: machinists find a
        line by it, editors by the line number, so messages give both."""
        m = _N_WORD.match(self.source_line or "")
        return int(m.group(1)) if m else None

    def render(self) -> str:
        n = self.n_number
        block = "" if n is None else f" (block N{n})"
        where = printable(self.file) + (f":{self.line}:{self.column}" if self.line > 0 else "")
        head = f"{where}: error: {printable(self.message)}{block}"
        if not self.source_line:
            return head
        shown, at = echo_line(self.source_line, self.column)
        return f"{head}\n    {shown}\n    {' ' * at}^"


class UnreadableProgram(ProgramError):
    """The program file cannot be read at all (exit 2: unreadable input); line 0."""

    exit_code = 2


class ProgramErrors(ProgramError):
    """Several :class:`ProgramError` found in one file; behaves like the first one."""

    def __init__(self, errors: list[ProgramError]):
        if not errors:
            raise ValueError("ProgramErrors needs at least one error")
        self.errors = list(errors)
        self.exit_code = max(e.exit_code for e in self.errors)
        first = self.errors[0]
        super().__init__(first.file, first.line, first.column, first.message, first.source_line)

    def render(self) -> str:  # all of them, one after another
        if not hasattr(self, "errors"):
            return super().render()
        lines = [ProgramError.render(e) for e in self.errors]
        lines.append(f"{len(self.errors)} error(s)")
        return "\n".join(lines)


class InfeasibleError(TiaraError):
    """A pose or program cannot be executed on the machine (exit 1).

    ``report`` holds the structured reason (e.g. a feasibility report) when there is one.
    """

    exit_code = 1

    def __init__(self, message: str, report: object | None = None):
        self.report = report
        super().__init__(message)


class StreamError(TiaraError):
    """An MCAP setpoint stream is unreadable, incomplete or inconsistent (exit 1)."""

    exit_code = 1


class RuntimeFault(TiaraError):
    """The playback runtime refused to start or was stopped by a safety watchdog (exit 1)."""

    exit_code = 1


class NumericalError(TiaraError):
    """A numerical method did not converge where it must (exit 1)."""

    exit_code = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM, SIGHUP or SIGQUIT turned into an exception by the CLI, so that every
    ``finally`` runs: temp files are removed, the machine is brought to the safe state, the
    run log and the JSON document are written. Exit code 128 + ``signum``."""

    def __init__(self, signum: int):
        import signal

        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)
