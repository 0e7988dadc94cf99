"""Running O-word blocks and subroutine calls: the part of the NGC executor
(:class:`tiarapost.gcode.ngc.Executor`, which mixes this in) that loops, branches and calls,
and that finds subroutines (the program file further on, ``name.ngc`` on the subroutine
path). Semantics: docs/gcode.md, "O-words" and "Subroutine path"."""
from __future__ import annotations

import os

from ..errors import ProgramError
from .control import Body, Collector, StructureError, oword_of, top_level_error
from .expr import EvalError, evaluate
from .modal import autorestore
from .numbers import screen_piece
from .statement import Stmt
from .syntax import WRAPPER, LineSyntaxError, read_line

MAX_LOOP_ITERATIONS = 1_000_000
"""A while/do/repeat loop that runs this many times in one entry is an error (LinuxCNC has
no bound; a loop without motion would otherwise hang the compile)."""
MAX_CALL_LEVEL = 9
"""Deepest subroutine call level (LinuxCNC 2.9: "too many subroutine levels" beyond 9)."""
_OPENERS = ("sub", "if", "while", "do", "repeat")


class ProgramEnd(Exception):
    """M2/M30 was executed (or the error limit reached): nothing more is read."""


class _Break(Exception):
    def __init__(self, name, kw, where):
        self.name, self.kw, self.where = name, kw, where


class _Return(Exception):
    def __init__(self, value, where):
        self.value, self.where = value, where


class BlockRunner:
    """Block execution for the executor (uses its ``report``, ``run_line``, ``params``,
    ``subs``, ``errors``, ``dirs``, ``path``, ``name``, ``failures``, ``_escaped``,
    ``lines_ahead``, ``_found``, ``_file_defs``)."""

    # -- blocks ------------------------------------------------------------------------------
    def _stmt(self, body: Body, k: int):
        e = body.entries[k]
        if e[2] is None:
            try:
                e[2] = read_line(e[1])
            except LineSyntaxError as exc:
                self.report(body.file, e[0], e[1], exc)
                e[2] = False
        return e[2]

    def _cond(self, body: Body, k: int):
        """The value of the condition/count of O-word line ``k`` (``None``: reported)."""
        e = body.entries[k]
        ow = e[2].oword
        try:
            return evaluate(ow.args[0], self) if ow.args else None
        except EvalError as exc:
            self.report(body.file, e[0], e[1], exc)
            return None

    def run_range(self, body: Body, start: int, stop: int) -> None:
        """Execute ``body.entries[start:stop]``."""
        k = start
        while k < stop:
            stmt = self._stmt(body, k)
            if stmt.__class__ is Stmt and stmt.oword is not None and stmt.oword.keyword in \
                    _OPENERS:
                k = self.run_block(body, k)
                continue
            if stmt:
                if stmt is WRAPPER:
                    raise ProgramEnd
                e = body.entries[k]
                self.run_line(body.file, e[0], e[1], stmt)
            k += 1

    def run_block(self, body: Body, k: int) -> int:
        """Run the block opened at entry ``k``; returns the index after its closer."""
        ow = body.entries[k][2].oword
        end = body.ends[k]
        kw = ow.keyword
        if kw == "sub":
            self._define(body, k, end)
        elif kw == "if":
            heads = [k] + body.branches.get(k, [])
            for j, h in enumerate(heads):
                if body.entries[h][2].oword.keyword != "else":
                    c = self._cond(body, h)
                    if c is None:
                        break
                    if c == 0.0:
                        continue
                nxt = heads[j + 1] if j + 1 < len(heads) else end
                self.run_range(body, h + 1, nxt)
                break
        else:
            self._loop(body, k, end, ow)
        return end + 1

    def _loop(self, body: Body, k: int, end: int, ow) -> None:
        kw = ow.keyword
        count = self._cond(body, k) if kw == "repeat" else None
        if kw == "repeat":
            if count is None:
                return
            count = round(count)      # rs274: the nearest integer, halves to even (2.5 -> 2)
        n = 0
        while True:
            if kw == "while":
                c = self._cond(body, k)
                if not c:
                    return
            elif kw == "repeat":
                if not count > 0:
                    return
                count -= 1
            n += 1
            if n > MAX_LOOP_ITERATIONS:
                e = body.entries[k]
                self.report(body.file, e[0], e[1], StructureError(
                    ow.column, f"{ow.label} {kw} ran {MAX_LOOP_ITERATIONS} iterations without "
                    f"ending (the iteration limit of a loop)"))
                return
            failures = self.failures
            try:
                self.run_range(body, k + 1, end)
            except _Break as b:
                if b.name != ow.name:
                    raise
                if b.kw == "break":
                    return
            if self.failures != failures:
                return            # an error in the body: the loop is left (reported once)
            if kw == "do":
                c = self._cond(body, end)
                if not c:
                    return

    # -- O-word lines ------------------------------------------------------------------------
    def _oword_line(self, file, lineno, text, ow) -> None:
        kw = ow.keyword
        if kw == "call":
            self.call(file, lineno, text, ow)
        elif kw in ("break", "continue"):
            raise _Break(ow.name, kw, (file, lineno, text, ow.column))
        elif kw == "return":
            v = evaluate(ow.args[0], self) if ow.args else None
            raise _Return(v, (file, lineno, text, ow.column))
        elif kw == "endsub":
            raise StructureError(ow.column, f"{ow.label} endsub outside its definition")
        elif kw:
            why = top_level_error(ow) or f"{ow.label} {kw} out of place"
            raise StructureError(ow.column, why)

    def call(self, file, lineno, text, ow) -> None:
        args = [evaluate(a, self) for a in ow.args]
        if len(args) > 30:
            raise StructureError(ow.column, f"too many subroutine parameters: {len(args)} "
                                            f"(at most 30, #1-#30)")
        sub = self.subs.get(ow.name) or self._find(ow)
        if sub is None:
            where = ", ".join(self.dirs) or "no directory (the program is not a file)"
            raise StructureError(ow.column, f"unknown subroutine {ow.label}: not defined in the "
                                            f"program and no file {ow.name.strip('<>')}.ngc "
                                            f"in {where}")
        if self.params.level >= MAX_CALL_LEVEL:
            raise StructureError(ow.column, f"too many subroutine levels: {ow.label} call at "
                                            f"level {self.params.level} (at most "
                                            f"{MAX_CALL_LEVEL} nested calls)")
        body, start, end = sub
        self.params.enter(args)
        value = None
        try:
            try:
                self.run_range(body, start + 1, end)
                closer = body.entries[end][2].oword
                if closer.args:
                    value = self._cond(body, end)
            except _Return as r:
                value = r.value
            except _Break as b:
                self._escaped(b.where, f"o{b.name} {b.kw} outside a loop o{b.name} "
                                       f"while/do/repeat (in subroutine {ow.label})")
        finally:
            autorestore(self.interp, self.params.level)      # M73
            self.params.leave(value)

    def _find(self, ow):
        """A subroutine not yet defined, searched as rs274 does: further on in the program
        (its file; for a program without one, the lines after the one running, read ahead
        and then run in their turn), then ``name.ngc`` on the path. Only the subroutine
        called is kept (rs274 skips to it; a file's definitions are read once)."""
        name = ow.name
        if self.path:
            found = self._defs(self.path, self.name).get(name)
        elif self.lines_ahead is not None:
            found = self._scan(self.lines_ahead(), self.name, name, None)
        else:
            found = None
        base = name.strip("<>")
        for d in self.dirs:
            for fname in dict.fromkeys((base + ".ngc", base.lower() + ".ngc")):
                path = os.path.join(d, fname)
                if found is None and os.path.isfile(path):
                    found = self._defs(path, path).get(name)
        if found is not None:
            self.subs[name] = found
            self._found.add(name)
        return found

    def _define(self, body: Body, k: int, end: int) -> None:
        """A ``sub`` block reached by the program: kept for its calls. A second definition of
        a name is LinuxCNC's error, and so is reaching a definition that an earlier call found
        further on ("found in illegal location": such a subroutine must lie where the
        program does not run, after M2)."""
        ow = body.entries[k][2].oword
        old = self.subs.get(ow.name)
        if old is None:
            self.subs[ow.name] = (body, k, end)
            return
        obody, ok, _ = old
        if ow.name in self._found and obody.file == body.file and \
                obody.entries[ok][0] == body.entries[k][0]:
            why = (f"{ow.label} sub found in illegal location: an earlier call found it "
                   f"further on, so the program must not reach it (put it after M2)")
        else:
            why = (f"redefining sub: {ow.label} already defined in {obody.file}:"
                   f"{obody.entries[ok][0]}")
        e = body.entries[k]
        self.report(body.file, e[0], e[1], StructureError(ow.column, why))

    def _defs(self, path, shown) -> dict:
        """The subroutine definitions of a file (read once; its errors reported)."""
        defs = self._file_defs.get(path)
        if defs is not None:
            return defs

        def lines(fh):
            for lineno, raw in enumerate(fh, 1):
                text, bad = screen_piece(raw.rstrip("\r\n"), lineno - 1, shown)
                for err in bad:        # a word of 10+ integer digits (numbers.py)
                    self.report(shown, lineno, text, EvalError(err.column, err.message))
                yield lineno, text

        defs = self._file_defs[path] = {}
        try:
            with open(path, encoding="utf-8-sig", errors="replace") as fh:
                self._scan(lines(fh), shown, None, defs)
        except OSError as exc:
            self.errors.append(ProgramError(shown, 0, 0, f"cannot read subroutine file: "
                                                         f"{exc.strerror or exc}", ""))
        return defs

    def _scan(self, lines, file: str, name: str | None, defs: dict | None):
        """Read ``(number, text)`` lines for subroutine definitions: the first of ``name``
        (returned; their errors are left to the run that reads those lines in their turn),
        or with ``name`` None every one into ``defs`` (the first of each name; errors
        reported)."""
        col = None
        for lineno, text in lines:
            try:
                if col is None:
                    ow = oword_of(text)
                    if ow is None or ow.keyword not in _OPENERS:
                        continue
                    col = Collector(file)
                    body = col.feed(lineno, text, ow)
                else:
                    body = col.feed(lineno, text)
            except (LineSyntaxError, StructureError) as exc:
                if defs is not None:
                    self.report(file, lineno, text, exc)
                continue
            if body is not None:
                col = None
                head = body.entries[0][2].oword
                if head.keyword != "sub":
                    continue
                if head.name == name:
                    return body, 0, body.ends[0]
                if defs is not None:
                    defs.setdefault(head.name, (body, 0, body.ends[0]))
        return None
