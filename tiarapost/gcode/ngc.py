"""The NGC executor: parameters, expressions, O-word control flow and messages around the
modal interpreter (LinuxCNC 2.9 semantics, checked against ``rs274``; docs/gcode.md).

Per line: word values and assignment values are evaluated first, then the assignments take
effect (in order), then the messages are emitted, then the words are executed by
``Interpreter.execute(words, line, column)`` with ``words = [(LETTER, float)]``. O-word blocks
are collected (:mod:`tiarapost.gcode.control`) and run from their kept lines; subroutines are
kept for their calls, found in the program, in the program file further on, or in a file
``name.ngc`` of the program's directory or of ``GcodeSettings.subroutine_path``.
"""
from __future__ import annotations

import os
import sys
from dataclasses import replace

from ..errors import ProgramError
from .codes import LineError
from .control import Body, Collector, StructureError, top_level_error
from .expr import EvalError, evaluate, parameter_number
from .flow import BlockRunner, ProgramEnd, _Break, _Return
from .params import check_number, check_writable
from .statement import Stmt
from .syntax import WRAPPER, LineSyntaxError, read_line, word_columns

MAX_ERRORS = 100
"""Stop reading a file after this many errors (they are all reported)."""
MAX_WORD_VALUE = 1e9
"""A word's value must be below this in magnitude (as a written number: numbers.py)."""
PROGRAM_END = ("M2", "M30")


def stderr_sink(file: str, line: int, kind: str, text: str) -> None:
    """The default message sink: ``file:line: KIND: text`` on stderr."""
    print(f"{file}:{line}: {kind}: {text}", file=sys.stderr)


def line_error(name: str, lineno: int, text: str, exc: Exception, cols=None) -> ProgramError:
    """The :class:`ProgramError` of an exception raised for one line; ``cols`` are the
    ``(LETTER, column)`` of its words (for a :class:`LineError`'s caret)."""
    if isinstance(exc, (LineSyntaxError, EvalError, StructureError)):
        return ProgramError(name, lineno, exc.column, exc.message, text)
    col = len(text) - len(text.lstrip()) + 1
    letter = getattr(exc, "letter", None)
    if letter is not None:
        if cols is None:
            try:
                cols = [(w[0], w[2]) for w in word_columns(text)]
            except Exception:  # noqa: BLE001 - the caret is a courtesy; never fail on it
                cols = []
        hits = [c for (w, c) in cols if w == letter]
        if hits:
            col = hits[min(getattr(exc, "nth", 0), len(hits) - 1)]
    return ProgramError(name, lineno, col, exc.message, text)


class Executor(BlockRunner):
    """Runs the lines of one program (and its subroutines) on an interpreter."""

    def __init__(self, interp, settings, name: str, errors: list, path=None, sink=None):
        self.interp = interp
        self.params = interp.params
        self.name = name
        self.errors = errors
        self._seen = set()
        self.path = os.fspath(path) if path is not None else None
        self.sink = sink if sink is not None else stderr_sink
        self.subs: dict[str, tuple[Body, int, int]] = {}
        self.collector: Collector | None = None
        self.out: list = []
        dirs = [os.path.dirname(os.path.abspath(self.path))] if self.path else []
        self.dirs = dirs + list(settings.subroutine_path)
        self._file_defs: dict[str, dict] = {}
        """Path → the subroutine definitions of that file (flow.py, read once)."""
        self._found: set[str] = set()
        """Subroutines found ahead of the program or in files (not defined where they stand)."""
        self.lines_ahead = None
        """For a program without a file: () → iterator of the (number, text) lines after the
        one running, which the caller keeps and runs in their turn (flow.py, forward calls)."""
        self.failures = 0
        """Errors met so far (repeats included): a loop is left after an iteration with one."""
        self.lineno = 0
        self.top_lineno = 0
        """The main program's line being run (by :meth:`top_line`)."""
        if self.params.live_named is None:
            self.params.live_named = self._live_named

    # -- errors and messages ----------------------------------------------------------------
    def report(self, file, lineno, text, exc, cols=None) -> None:
        """Record the error of a line (once: a loop may meet it again); at MAX_ERRORS, stop."""
        self.failures += 1
        err = line_error(file, lineno, text, exc, cols)
        key = (err.file, err.line, err.column, err.message)
        if key in self._seen:
            return
        self._seen.add(key)
        self.errors.append(err)
        if len(self.errors) >= MAX_ERRORS:
            raise ProgramEnd

    def _drain(self, file) -> None:
        msgs = self.interp.messages
        if msgs:
            for line, text in msgs:
                self.sink(file, line, "note", text)
            msgs.clear()

    # -- the main program, streamed ----------------------------------------------------------
    @property
    def collecting(self) -> bool:
        """True while the lines of a top-level O-word block are being collected."""
        return self.collector is not None

    def top_line(self, text: str, lineno: int, out: list):
        """One line of the main program (not a fast row run by ``fast_rows``): its blocks go
        to ``out``. Returns ``WRAPPER`` for ``%``, else ``None``; raises :class:`ProgramEnd`."""
        self.out = out
        self.top_lineno = lineno
        name = self.name
        if self.collector is not None:
            try:
                body = self.collector.feed(lineno, text)
            except (LineSyntaxError, StructureError) as exc:
                self.report(name, lineno, text, exc)
                return None
            if body is not None:
                self.collector = None
                self._run_top(body)
            return None
        try:
            stmt = read_line(text)
        except LineSyntaxError as exc:
            self.report(name, lineno, text, exc)
            return None
        if stmt.__class__ is list:        # plain words: the bulk of the slow lines, inlined
            if not stmt:
                return None
            interp = self.interp
            try:
                blocks, stop = interp.execute(stmt, lineno, len(text) - len(text.lstrip()) + 1)
            except LineError as exc:
                self.report(name, lineno, text, exc)
                self._drain(name)
                return None
            if interp.messages:
                self._drain(name)
            if blocks:
                out.extend(blocks)
            if stop is not None:
                self._stop(stop)
            return None
        if stmt is WRAPPER:
            return WRAPPER
        if stmt is None:
            return None
        if stmt.__class__ is Stmt and stmt.oword is not None:
            ow = stmt.oword
            if ow.keyword in ("sub", "if", "while", "do", "repeat"):
                self.collector = Collector(name)
                self.collector.feed(lineno, text, ow)
                return None
            why = top_level_error(ow)
            if why is not None:
                self.report(name, lineno, text, StructureError(ow.column, why))
                return None
        self.run_line(name, lineno, text, stmt)
        return None

    def _run_top(self, body: Body) -> None:
        """Run a block of the main program; a break/continue/return that escapes it is an
        error at its line."""
        try:
            self.run_block(body, 0)
        except _Break as b:
            self._escaped(b.where, f"o{b.name} {b.kw} outside a loop o{b.name} while/do/repeat")
        except _Return as r:
            self._escaped(r.where, "return outside a subroutine (not in a subroutine definition)")

    def _escaped(self, where, why: str) -> None:
        file, lineno, text, col = where
        self.report(file, lineno, text, StructureError(col, why))

    def finish(self) -> None:
        """End of the main program: a block still open is an error."""
        if self.collector is not None:
            label, kw, lineno = self.collector.opened
            close = {"sub": "endsub", "if": "endif", "while": "endwhile", "do": "while",
                     "repeat": "endrepeat"}[kw]
            self.errors.append(ProgramError(
                self.name, lineno, 1, f"{label} {kw} without {label} {close} (the file ended "
                f"inside it)", ""))
            self.collector = None

    # -- one line -----------------------------------------------------------------------------
    def run_line(self, file, lineno, text, stmt) -> None:
        """Execute one parsed line (plain words, a :class:`Stmt`, or an O-word call)."""
        cols = None
        try:
            if stmt.__class__ is list:
                words = stmt
            elif stmt.oword is not None:
                self._oword_line(file, lineno, text, stmt.oword)
                return
            else:
                words, cols = self._evaluate(stmt, file, lineno)
                if not words:
                    return
            interp = self.interp
            blocks, stop = interp.execute(words, lineno, len(text) - len(text.lstrip()) + 1)
        except (LineError, EvalError, StructureError) as exc:
            self.report(file, lineno, text, exc, cols)
            self._drain(file)
            return
        if self.interp.messages:
            self._drain(file)
        if blocks:
            self.out.extend(blocks)
        if stop is not None:
            self._stop(stop)

    def _stop(self, stop: str) -> None:
        """A stop code: it marks the last block emitted before it; M2/M30 end the program."""
        out = self.out
        if out:
            out[-1] = replace(out[-1], stop=stop)
        if stop in PROGRAM_END:
            raise ProgramEnd

    def _evaluate(self, stmt: Stmt, file: str, lineno: int):
        """Words ``[(LETTER, float)]`` and their ``(LETTER, column)``; assignments and messages
        done (LinuxCNC: every value is read before any assignment takes effect)."""
        words, cols = [], []
        self.lineno = lineno
        for letter, node, col in stmt.words:
            v = node if node.__class__ is float else evaluate(node, self)
            if not abs(v) < MAX_WORD_VALUE:
                raise EvalError(col, f"number out of range: {letter} word = {v:g} "
                                     f"(|value| must be below 1e9)")
            words.append((letter, v))
            cols.append((letter, col))
        if stmt.assigns:
            done = []
            for target, node, col in stmt.assigns:
                v = node if node.__class__ is float else evaluate(node, self)
                if target[0] == "#":
                    n = parameter_number(evaluate(target[1], self), col)
                    why = check_writable(n)
                    if why is not None:
                        raise EvalError(col, why)
                    done.append((n, v))
                else:
                    if not target[1]:
                        raise EvalError(col, "empty parameter name: #<>")
                    done.append((target[1], v))
            for key, v in done:
                if key.__class__ is int:
                    self.params.set(key, v)
                else:
                    self.params.set_named(key, v)
        for kind, text, col in stmt.messages:
            self.sink(file, lineno, kind, text if kind == "MSG" else self.substitute(text))
        return words, cols

    def substitute(self, text: str) -> str:
        """A DEBUG/PRINT text with ``#n`` and ``#<name>`` replaced by their values (``%f``;
        ``######`` for a parameter that has none), as LinuxCNC does."""
        out, i, n = [], 0, len(text)
        while i < n:
            c = text[i]
            if c == "#" and i + 1 < n and text[i + 1] == "<":
                j = text.find(">", i)
                if j > 0:
                    name = "".join(text[i + 2:j].split()).lower()
                    v = self.params.get_named(name)
                    out.append("######" if v is None else f"{v:f}")
                    i = j + 1
                    continue
            if c == "#" and i + 1 < n and text[i + 1].isdigit():
                j = i + 1
                while j < n and text[j].isdigit():
                    j += 1
                k = int(text[i + 1:j])
                out.append(f"{self.params.get(k):f}" if check_number(k) is None else "######")
                i = j
                continue
            out.append(c)
            i += 1
        return "".join(out)

    # -- predefined globals of the modal state (LinuxCNC's #<_x>, #<_metric>, ...) ------------
    def _live_named(self, name: str):
        """The modal state's predefined globals (``Interpreter.named_state``, modal.py) and
        ``#<_line>``, unless the interpreter provides its own ``live_named``."""
        if name == "_line":
            return float(self.lineno)
        named = getattr(self.interp, "named_state", None)
        return named(name) if named is not None else None

    # -- the Scope of expressions -----------------------------------------------------------
    def numbered(self, n: int, col: int) -> float:
        why = check_number(n)
        if why is not None:
            raise EvalError(col, why)
        return self.params.get(n)

    def named(self, name: str, col: int) -> float:
        v = self.params.get_named(name)
        if v is None:
            if name.startswith(("_hal[", "_ini[")):
                raise EvalError(col, f"named parameter #<{name}> not supported: LinuxCNC's "
                                     f"{name[1:4].upper()} values do not exist offline")
            raise EvalError(col, f"named parameter #<{name}> not defined")
        return v

    def exists(self, name: str) -> bool:
        return self.params.get_named(name) is not None


__all__ = ["Executor", "ProgramEnd", "line_error", "stderr_sink"]
