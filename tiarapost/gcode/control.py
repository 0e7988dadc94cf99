"""O-word structure: collect the lines of a ``sub``/``if``/``while``/``do``/``repeat`` block
and match its O-words (LinuxCNC 2.9: an O-word closes the innermost open block of the same
number or name).

Memory (issue 11): the main program is streamed; only the lines of a block are kept, while it
is collected and run (a loop body is run from them again, each line parsed once), and the
lines of every subroutine definition, for its calls. A :class:`Body` is the kept lines:
``entries[k] = [lineno, text, parsed]`` (``parsed`` filled on first use), with the index of
each opener's closing line (``ends``) and of an ``if``'s ``elseif``/``else`` lines
(``branches``).
"""
from __future__ import annotations

from .statement import OWord, Stmt
from .syntax import LineSyntaxError, read_line

OPENERS = {"sub": "endsub", "if": "endif", "while": "endwhile", "do": "while",
           "repeat": "endrepeat"}
"""Each block opener and the keyword that closes it (``do`` … ``while [cond]``)."""
CLOSERS = {"endsub": "sub", "endif": "if", "endwhile": "while", "endrepeat": "repeat"}
UNPARSED = None


class StructureError(Exception):
    """A misplaced O-word: ``column`` and ``message`` (the line is dropped)."""

    def __init__(self, column: int, message: str):
        super().__init__(message)
        self.column, self.message = column, message


def oword_of(text: str):
    """The :class:`OWord` of a line that is one, else ``None`` (cheap for other lines).
    Raises :class:`LineSyntaxError` for a malformed O-word line."""
    s = text.lstrip()
    if s[:1] == "/":
        return None                     # block-deleted
    if s[:1] not in ("o", "O"):
        return None
    stmt = read_line(text)
    return stmt.oword if isinstance(stmt, Stmt) else None


class Body:
    """The kept lines of one block (or of a subroutine file): see the module docstring."""

    __slots__ = ("file", "entries", "ends", "branches")

    def __init__(self, file: str):
        self.file = file
        self.entries: list[list] = []
        self.ends: dict[int, int] = {}
        self.branches: dict[int, list[int]] = {}


class Collector:
    """Feed lines (:meth:`feed`) from an opener to its closer; the finished :class:`Body`
    is returned by the call that feeds the closer."""

    __slots__ = ("body", "stack")

    def __init__(self, file: str):
        self.body = Body(file)
        self.stack: list[tuple[str, str, int, int]] = []   # (name, keyword, index, lineno)

    @property
    def opened(self) -> tuple[str, str, int] | None:
        """(label, keyword, line) of the outermost open block."""
        if not self.stack:
            return None
        name, kw, _, lineno = self.stack[0]
        return f"o{name}", kw, lineno

    def feed(self, lineno: int, text: str, ow: OWord | None = UNPARSED):
        """Add a line. Returns the :class:`Body` when the outermost block closes, else
        ``None``. Raises :class:`LineSyntaxError` / :class:`StructureError` for a bad O-word
        line (it is not kept)."""
        if ow is UNPARSED:
            ow = oword_of(text)
        body = self.body
        k = len(body.entries)
        if ow is None or not ow.keyword:
            body.entries.append([lineno, text, UNPARSED])
            return None
        entry = [lineno, text, Stmt(oword=ow)]
        kw, name = ow.keyword, ow.name
        top = self.stack[-1] if self.stack else None
        if kw == "while" and top is not None and top[0] == name and top[1] == "do":
            self._close(k, entry)
        elif kw in OPENERS:
            self.stack.append((name, kw, k, lineno))
            body.entries.append(entry)
        elif kw in CLOSERS or kw in ("elseif", "else"):
            want = CLOSERS.get(kw, "if")
            if top is None or top[0] != name or top[1] != want:
                raise StructureError(ow.column, _mismatch(ow, want, top))
            if kw in CLOSERS:
                self._close(k, entry)
            else:
                branches = body.branches.setdefault(top[2], [])
                if branches and body.entries[branches[-1]][2].oword.keyword == "else":
                    raise StructureError(ow.column, f"o{name} {kw} after o{name} else")
                branches.append(k)
                body.entries.append(entry)
        else:
            body.entries.append(entry)
        if not self.stack and body.entries:
            return body
        return None

    def _close(self, k, entry):
        _, _, start, _ = self.stack.pop()
        self.body.ends[start] = k
        self.body.entries.append(entry)


def _mismatch(ow: OWord, want: str, top) -> str:
    what = f"o{ow.name} {ow.keyword}"
    if top is None:
        return f"{what} without a matching o{ow.name} {want} (undefined O-word label)"
    return (f"{what} without a matching o{ow.name} {want}: the innermost open block is "
            f"o{top[0]} {top[1]} (line {top[3]})")


def top_level_error(ow: OWord) -> str | None:
    """Why an O-word that is not inside any block is misplaced (``None``: it is not)."""
    kw = ow.keyword
    if kw in CLOSERS or kw in ("elseif", "else"):
        return _mismatch(ow, CLOSERS.get(kw, "if"), None)
    if kw == "return":
        return f"o{ow.name} return outside a subroutine (not in a subroutine definition)"
    if kw in ("break", "continue"):
        return f"o{ow.name} {kw} outside a loop o{ow.name} while/do/repeat"
    return None


__all__ = ["Body", "CLOSERS", "Collector", "LineSyntaxError", "OPENERS", "StructureError",
           "oword_of", "top_level_error"]
