"""One G-code line → its words, with the grammar ``grammars/rs274.lark`` as the only syntax.

Design (docs/gcode.md, "Performance: the fast path"): the LALR parser of the grammar is exact
but costs ~30 µs a line in Python. Every terminal the grammar defines is taken *from the
compiled lark grammar* (``Lark.terminals``) and spliced into regular expressions that follow
the grammar's ``line`` rule; a line goes by one of three routes:

1. ``WORD_SPLIT_RE.split`` (the ``word`` rule, ``LETTER WS? NUMBER``) gives
   ``[sep, letter, number, sep, …]``; when the joined separators are ``WS?`` the line is only
   words and blanks, and the words are read off the split — one C-level pass (the bulk of a
   CAM file);
2. otherwise, ``LINE_RE`` (``WS? (BLOCK_DELETE WS?)? ((word | COMMENT | EOL_COMMENT) WS?)*``)
   accepts lines with comments or a block delete, whose words a ``findall`` collects;
3. every other line goes to the LALR parser, which either accepts it (its tree gives the words)
   or raises the error that is reported.

Before these, whole pieces of a file go through ``ROW_RE`` (:func:`row_regex`): one
``findall`` splits every line of a piece into a *fast row* — ``X Y Z A B F`` words in that
order, each at most once (an ``N`` word first is allowed) — or the whole line, which then
takes the three routes above (:func:`scan_line`).

The fast routes only have to be sound (what they accept, the parser accepts with the same
words): the property tests in tests/gcode/test_syntax.py and test_fuzz.py check it.
"""
from __future__ import annotations

import re
from functools import lru_cache

from lark import Lark, Token, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from .. import grammar_text

WRAPPER = "%"
"""Returned by :func:`scan_line` for a ``%`` program-wrapper line."""

_HUMAN = {
    "LETTER": "a word letter", "NUMBER": "a number", "COMMENT": "a ( comment )",
    "EOL_COMMENT": "a ; comment", "PERCENT": "%", "BLOCK_DELETE": "/", "$END": "end of line",
}


class LineSyntaxError(Exception):
    """A line that the grammar rejects: 1-based ``column`` and a ``message``."""

    def __init__(self, column: int, message: str):
        super().__init__(message)
        self.column = column
        self.message = message


@lru_cache(maxsize=1)
def parser() -> Lark:
    """The LALR parser of ``rs274.lark`` (built once)."""
    return Lark(grammar_text("rs274.lark"), parser="lalr", lexer="contextual")


@lru_cache(maxsize=1)
def split_regexes() -> tuple[re.Pattern, re.Pattern]:
    """(WORD_SPLIT_RE, WS_RE) from the grammar's terminals, for comment-free lines.

    ``WORD_SPLIT_RE.split(line)`` → ``[sep, LETTER, NUMBER, sep, …, sep]``; the line is a
    sequence of words exactly when the joined separators fullmatch ``WS_RE`` (``WS?``).
    """
    t = {d.name: d.pattern.to_regexp() for d in parser().terminals}
    ws = f"(?:{t['WS']})?"
    return re.compile(f"({t['LETTER']}){ws}({t['NUMBER']})"), re.compile(ws)


@lru_cache(maxsize=1)
def fast_regexes() -> tuple[re.Pattern, re.Pattern]:
    """(LINE_RE, WORD_OR_COMMENT_RE) built from the grammar's own terminals."""
    t = {d.name: d.pattern.to_regexp() for d in parser().terminals}
    ws = f"(?:{t['WS']})?"
    word = f"(?:{t['LETTER']}){ws}(?:{t['NUMBER']})"
    segment = f"(?:{word}|{t['COMMENT']}|{t['EOL_COMMENT']})"
    line_re = re.compile(f"{ws}(?:{t['BLOCK_DELETE']}{ws})?(?:{segment}{ws})*")
    word_or_comment_re = re.compile(f"({t['LETTER']}){ws}({t['NUMBER']})|{t['COMMENT']}|{t['EOL_COMMENT']}")
    return line_re, word_or_comment_re


def _expected(names) -> str:
    human = sorted({_HUMAN.get(n, n) for n in names})
    return ", ".join(human) if human else "nothing"


def _explain(exc: UnexpectedInput, text: str) -> LineSyntaxError:
    col = max(int(getattr(exc, "column", 1) or 1), 1)
    if isinstance(exc, UnexpectedCharacters):
        ch = text[col - 1] if 0 < col <= len(text) else ""
        allowed = set(exc.allowed or ())
        if ch == "#":
            return LineSyntaxError(col, "bad character used: '#' (parameters are not supported)")
        if ch == "[":
            return LineSyntaxError(col, "bad character used: '[' (expressions are not supported)")
        if allowed == {"NUMBER"}:
            prev = text[:col - 1].rstrip()[-1:]
            return LineSyntaxError(col, f"bad number format: expected a number after "
                                        f"'{prev.upper()}', found {ch!r}")
        if ch == "(":
            rest = text[col:]
            close = rest.find(")")
            if close < 0:
                return LineSyntaxError(col, "unclosed comment found: '(' without ')' on this line")
            return LineSyntaxError(col, "nested comment found: a ( comment ) may not contain "
                                        "'(' or span lines")
        return LineSyntaxError(col, f"bad character used: {ch!r}; expected {_expected(allowed)}")
    if isinstance(exc, UnexpectedToken):
        tok = exc.token
        expected = set(exc.expected or ())
        if tok.type == "$END" or isinstance(exc, UnexpectedEOF):
            col = len(text.rstrip("\r\n")) + 1
            if expected == {"NUMBER"}:
                prev = text.rstrip()[-1:]
                return LineSyntaxError(col, f"bad number format: missing value after '{prev.upper()}'")
            return LineSyntaxError(col, f"unexpected end of line; expected {_expected(expected)}")
        if expected == {"NUMBER"}:
            return LineSyntaxError(col, f"bad number format: expected a number, found {str(tok)!r}")
        if tok.type == "NUMBER" and col > 1 and text[col - 2] in "0123456789.":
            start = col - 2
            while start > 0 and text[start - 1] in "0123456789.+-":
                start -= 1
            return LineSyntaxError(start + 1, f"bad number format: "
                                              f"{text[start:col - 1] + str(tok)!r} is not a number")
        if tok.type == "NUMBER":
            return LineSyntaxError(col, f"number {str(tok)!r} without a word letter; expected "
                                        f"{_expected(expected)}")
        if tok.type == "BLOCK_DELETE":
            return LineSyntaxError(col, "'/' (block delete) is only allowed at the start of a line")
        if tok.type == "PERCENT":
            return LineSyntaxError(col, "'%' (program wrapper) must be alone on its line")
        return LineSyntaxError(col, f"unexpected {str(tok)!r}; expected {_expected(expected)}")
    if isinstance(exc, UnexpectedEOF):
        col = len(text.rstrip("\r\n")) + 1
        return LineSyntaxError(col, f"unexpected end of line; expected {_expected(exc.expected)}")
    return LineSyntaxError(col, "syntax error")  # pragma: no cover - lark has no other kind


def parse_line_full(text: str):
    """Parse one line with the LALR parser.

    Returns ``WRAPPER`` for a ``%`` line, ``None`` for a block-deleted line, else the list of
    ``(LETTER, number_text, column)`` words (letters upper-case, columns 1-based).
    Raises :class:`LineSyntaxError`.
    """
    try:
        tree = parser().parse(text)
    except UnexpectedInput as exc:
        raise _explain(exc, text) from None
    line = tree.children[0]
    if line.data == "wrapper":
        return WRAPPER
    words = []
    for child in line.children:
        if isinstance(child, Token):
            if child.type == "BLOCK_DELETE":
                return None
            continue  # a comment
        letter, number = child.children
        words.append((str(letter).upper(), str(number), letter.column))
    return words


def word_columns(text: str) -> list[tuple[str, str, int]]:
    """``(LETTER, number_text, column)`` of every word of a well-formed line (error path)."""
    _, wc = fast_regexes()
    return [(m.group(1).upper(), m.group(2), m.start() + 1)
            for m in wc.finditer(text) if m.group(1)]


def other_words(text: str, up: str):
    """Routes 2 and 3 of :func:`scan_line` for a line that is not only words and blanks."""
    line_re, wc_re = fast_regexes()
    if line_re.fullmatch(text) is not None:
        if text.lstrip()[:1] == "/":
            return None
        return [w for w in wc_re.findall(up) if w[0]]
    words = parse_line_full(text)
    if words is None or words is WRAPPER:
        return words
    return [(w[0], w[1]) for w in words]


def scan_line(text: str):
    """Words of one line: ``[(LETTER, number_text), ...]``, ``None`` for a block-deleted
    line, ``WRAPPER`` for ``%``. Raises :class:`LineSyntaxError`.

    Three routes, as in :func:`tiarapost.gcode.program.iter_blocks`: (1) a line of only words
    and blanks is split by ``WORD_SPLIT_RE``; (2) other lines ``LINE_RE`` accepts are scanned
    with comments skipped; (3) the rest go to the LALR parser.
    """
    split_re, ws_re = split_regexes()
    up = text.upper()
    parts = split_re.split(up)
    if ws_re.fullmatch("".join(parts[::3])) is not None:
        return list(zip(parts[1::3], parts[2::3]))
    return other_words(text, up)


ROW_LETTERS = "XYZABF"
"""The word letters of a fast row, in the order of its groups (``FAST_LETTERS`` of the
interpreter: the only words of the bulk of a 5-axis CAM program)."""


def possessive(rx: str) -> str:
    """``rx`` with every ``?``, ``*`` and ``+`` quantifier made possessive (``?+ *+ ++``).

    A possessive quantifier never gives back what it matched, so the result matches a subset
    of what ``rx`` matches (sound for a fast path) and needs no backtracking (≈ 2× faster
    in ``re``). For a token regex followed by something it cannot match, as in the row
    regex, it is the same token: a lexer's match does not backtrack either."""
    out, i, in_class = [], 0, False
    while i < len(rx):
        c = rx[i]
        out.append(c)
        if c == "\\":
            out.append(rx[i + 1:i + 2])
            i += 2
            continue
        if in_class:
            in_class = c != "]" or out[-2:-1] == ["["]
        elif c == "[":
            in_class = True
            if rx[i + 1:i + 2] == "]" or rx[i + 1:i + 3] == "^]":
                out.append(rx[i + 1:i + 3] if rx[i + 1] == "^" else "]")
                i += len(out[-1])
        elif c in "?*+" and out[-2:-1] != ["("] and rx[i + 1:i + 2] not in ("+", "?"):
            out.append("+")
        i += 1
    return "".join(out)


@lru_cache(maxsize=1)
def row_regex() -> re.Pattern:
    """ROW_RE: one match per line of a chunk of text (``findall``, ``re.MULTILINE``).

    ``ROW_RE.findall(chunk)`` gives one tuple ``(lead, X, Y, Z, A, B, F, other)`` per line:
    a *fast row* — ``WS? (N WS? NUMBER WS?)? (X WS? NUMBER WS?)? … (F WS? NUMBER WS?)?``, at
    most one word of each letter in this order, the grammar's ``word`` rule with letters that
    its ``LETTER`` accepts — has ``other == ""``, its leading blanks in ``lead`` and each
    word's number text ("" when absent); any other line is returned whole in ``other``.
    Every part comes from the compiled grammar's terminals, made :func:`possessive` (a fast
    row is a line the LALR parser accepts with exactly these words: tests/gcode/test_syntax.py).
    """
    t = {d.name: possessive(d.pattern.to_regexp()) for d in parser().terminals}
    ws = f"(?:{t['WS']})?+"
    letter = re.compile(t["LETTER"])

    def cls(ch: str) -> str:
        assert letter.fullmatch(ch) and letter.fullmatch(ch.lower())
        return f"[{ch}{ch.lower()}]"

    words = "".join(f"(?:{cls(ch)}{ws}({t['NUMBER']}){ws})?+" for ch in ROW_LETTERS)
    number = f"(?:{cls('N')}{ws}(?:{t['NUMBER']}){ws})?+"
    return re.compile(f"^({ws}){number}{words}$|^(.*)$", re.MULTILINE)
