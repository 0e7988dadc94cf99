"""One parsed NGC line that is more than plain numeric words: its words with value trees
(:mod:`tiarapost.gcode.expr`), parameter assignments, messages, or an O-word.

Built from the LALR tree of ``grammars/rs274.lark`` by :func:`statement_of`; executed by
:mod:`tiarapost.gcode.ngc`.
"""
from __future__ import annotations

import re

from lark import Token, Tree

from .expr import TOLERANCE_INTEGER

MESSAGE_RE = re.compile(r"\((debug|print|msg),", re.IGNORECASE)
"""A comment that is a message: ``(DEBUG,…)``, ``(PRINT,…)``, ``(MSG,…)`` (LinuxCNC: the
keyword right after the parenthesis, any case)."""


class BadNumber(Exception):
    """A written number that is not a finite float (hundreds of digits): ``column``, ``message``."""

    def __init__(self, column: int, message: str):
        super().__init__(message)
        self.column, self.message = column, message


class OWord:
    """An O-word line: ``name`` (``"100"`` or ``"<name>"``: lower case, blanks removed),
    ``keyword`` (lower case: sub endsub call return if elseif else endif while endwhile do
    repeat endrepeat break continue, or ``""`` for a bare program number), ``args`` (value
    trees: a call's arguments, a condition, a count or a returned value), ``column``."""

    __slots__ = ("name", "keyword", "args", "column")

    def __init__(self, name, keyword, args, column):
        self.name, self.keyword, self.args, self.column = name, keyword, args, column

    @property
    def label(self) -> str:
        """``o100`` / ``o<name>`` as written in messages."""
        return f"o{self.name}"

    def __repr__(self):
        return f"OWord({self.label} {self.keyword} {self.args!r})"

    def __eq__(self, other):
        return isinstance(other, OWord) and all(getattr(self, k) == getattr(other, k)
                                                for k in self.__slots__)


class Stmt:
    """A line of words, assignments and messages (``oword`` None), or an O-word line.

    ``words``: ``(LETTER, value, column)``; ``assigns``: ``(target, value, column)`` with
    target ``("#", tree, col)`` or ``("<", name, col)``; ``messages``: ``(KIND, text,
    column)`` with KIND ``DEBUG`` / ``PRINT`` / ``MSG`` and the text after the comma."""

    __slots__ = ("words", "assigns", "messages", "oword")

    def __init__(self, words=(), assigns=(), messages=(), oword=None):
        self.words, self.assigns, self.messages, self.oword = words, assigns, messages, oword

    def __repr__(self):
        return f"Stmt({self.words!r}, {self.assigns!r}, {self.messages!r}, {self.oword!r})"

    def __eq__(self, other):
        return isinstance(other, Stmt) and all(getattr(self, k) == getattr(other, k)
                                               for k in self.__slots__)


def normal_name(text: str) -> str:
    """``<My Var>`` → ``myvar``: LinuxCNC ignores blanks and case in names."""
    return "".join(text[1:-1].split()).lower()


def _o_name(tok: Token) -> str:
    s = "".join(str(tok)[1:].split())
    if s.startswith("<"):
        return "<" + normal_name(s) + ">"
    return str(int(s))


def message_of(tok: Token):
    """``(KIND, text, column)`` if the comment token is a message, else ``None``."""
    s = str(tok)
    m = MESSAGE_RE.match(s)
    if m is None:
        return None
    return m.group(1).upper(), s[m.end():-1], tok.column


def value_of(node):
    """The expression tree (:mod:`tiarapost.gcode.expr`) of a grammar ``value``/``expr``."""
    if isinstance(node, Token):  # pragma: no cover - every value is a tree
        raise AssertionError(node)
    kind = node.data
    ch = node.children
    if kind == "number":
        v = float(ch[0])
        if v - v != 0.0:
            raise BadNumber(ch[0].column, f"number out of range: {len(str(ch[0]))} characters "
                                          f"overflow a double")
        return v
    if kind == "binop":
        op = ch[1]
        return ("op", str(op).upper(), value_of(ch[0]), value_of(ch[2]), op.column)
    if kind == "numbered":
        return ("#", value_of(ch[0]), _col(node))
    if kind == "named":
        return ("<", normal_name(str(ch[0])), ch[0].column - 1)
    if kind == "neg":
        inner = value_of(ch[1])
        return -inner if inner.__class__ is float else ("neg", inner)
    if kind == "pos":
        return value_of(ch[1])
    if kind == "func":
        return ("f", str(ch[0]).upper(), value_of(ch[1]), ch[0].column)
    if kind == "atan":
        return ("atan", value_of(ch[1]), value_of(ch[2]), ch[0].column)
    if kind == "exists":
        return ("exists", normal_name(str(ch[1])))
    raise AssertionError(kind)  # pragma: no cover - the grammar has no other value


def _col(node) -> int:
    """Column of the ``#`` of a numbered parameter (one before its first token)."""
    tok = next(node.scan_values(lambda t: isinstance(t, Token)))
    return max(tok.column - 1, 1)


def statement_of(line: Tree):
    """The :class:`Stmt` of a ``block`` or ``control`` line tree, or the plain word list
    ``[(LETTER, value)]`` when every word is a number and there is nothing else to do;
    ``None`` for a block-deleted line."""
    if line.children and isinstance(line.children[0], Token) and line.children[0].type == "BLOCK_DELETE":
        return None
    if line.data == "control":
        o = line.children[0]
        if o.data == "program_number":
            return Stmt(oword=OWord(_o_name(o.children[0]), "", [], o.children[0].column))
        name, kw = o.children[0], o.children[1]
        args = [value_of(c) for c in o.children[2:]]
        kw = "".join(str(kw).split()).lower()       # "else if" = "elseif", as LinuxCNC reads it
        return Stmt(oword=OWord(_o_name(name), kw, args, name.column))
    words, assigns, messages = [], [], []
    for child in line.children:
        if isinstance(child, Token):
            if child.type == "COMMENT":
                m = message_of(child)
                if m is not None:
                    messages.append(m)
            continue
        if child.data == "word":
            letter, value = child.children
            words.append((str(letter).upper(), value_of(value), letter.column))
        else:  # assignment
            target, value = child.children
            assigns.append((value_of(target), value_of(value), _col(target)))
    if not assigns and not messages and all(w[1].__class__ is float for w in words):
        return [(w[0], w[1]) for w in words]
    return Stmt(words, assigns, messages)


def integer_of(value: float) -> int | None:
    """``value`` as an integer when within :data:`TOLERANCE_INTEGER` of one, else ``None``."""
    n = round(value)
    return int(n) if abs(value - n) <= TOLERANCE_INTEGER else None
