"""The one error hierarchy of tiarapost.

Every error a user can cause derives from :class:`TiaraError`. The CLI maps each class to an
exit code (:attr:`TiaraError.exit_code`) and prints ``str(error)``; it never shows a traceback.
Exit codes follow the command-line contract: 1 = the program/file is infeasible or invalid,
2 = bad usage or unreadable input.
"""
from __future__ import annotations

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
        where = f"{self.path}: {field}" if field else self.path
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class SourceLocation:
    """A place in a source file: 1-based line and column."""

    file: str
    line: int
    column: int


class ProgramError(TiaraError):
    """A part program is malformed (exit 2). Carries file, 1-based line and column.

    ``source_line`` is the offending line's text, used to draw a caret under ``column``.
    A program may have several errors; :class:`ProgramErrors` groups them.
    """

    exit_code = 2

    def __init__(self, file: str, line: int, column: int, message: str, source_line: str = ""):
        self.file = str(file)
        self.line = int(line)
        self.column = int(column)
        self.message = message
        self.source_line = source_line
        super().__init__(self.render())

    def render(self) -> str:
        head = f"{self.file}:{self.line}:{self.column}: error: {self.message}"
        if not self.source_line:
            return head
        caret = " " * max(self.column - 1, 0) + "^"
        return f"{head}\n    {self.source_line.rstrip()}\n    {caret}"


class ProgramErrors(ProgramError):
    """Several :class:`ProgramError` found in one file; behaves like the first one."""

    def __init__(self, errors: list[ProgramError]):
        if not errors:
            raise ValueError("ProgramErrors needs at least one error")
        self.errors = list(errors)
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
