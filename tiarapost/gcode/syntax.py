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
takes the three routes above (:func:`read_line`).

The fast routes only have to be sound (what they accept, the parser accepts with the same
words): the property tests in tests/gcode/test_syntax.py and test_fuzz.py check it.
"""
from __future__ import annotations

import re
from functools import lru_cache

from lark import Lark, Token, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken

from .. import grammar_text
from .statement import MESSAGE_RE, BadNumber, statement_of

WRAPPER = "%"
"""Returned by :func:`scan_line` for a ``%`` program-wrapper line."""

_HUMAN = {
    "LETTER": "a word letter", "NUMBER": "a number", "COMMENT": "a ( comment )",
    "EOL_COMMENT": "a ; comment", "PERCENT": "%", "BLOCK_DELETE": "/", "$END": "end of line",
    "HASH": "#", "LSQB": "[", "RSQB": "]", "EQUAL": "=", "MINUS": "-", "PLUS": "+",
    "FUNC": "a function", "ATAN": "ATAN", "EXISTS": "EXISTS", "NAME": "<name>",
    "POW": "**", "MULOP": "* / MOD", "ADDOP": "+ -", "CMP": "a comparison", "LOGIC": "AND OR XOR",
    "ONAME": "an o-word", "OKEYWORD": "a control command", "OCOND": "a control command",
    "OVALUE": "return or endsub", "CALL": "call", "SLASH": "/",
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


_VALUE_START = {"NUMBER", "FUNC", "ATAN", "EXISTS", "HASH", "LSQB", "MINUS", "PLUS"}
_OPERATORS = {"POW", "MULOP", "ADDOP", "CMP", "LOGIC"}


def _accepted(exc: UnexpectedInput, fallback) -> set:
    """The terminals the parser accepts where it stopped (after the reductions an LALR
    table defers, which ``exc.expected`` does not take: it would list '=' after ``X1``)."""
    ip = getattr(exc, "interactive_parser", None)
    if ip is not None:
        try:
            return set(ip.accepts())
        except Exception:  # noqa: BLE001 - the precise set is a courtesy
            pass
    return set(fallback or ())


def _run(text: str, col: int, chars: str) -> str:
    """The run of ``chars`` characters of ``text`` from 1-based column ``col``."""
    end = col - 1
    while end < len(text) and text[end].lower() in chars:
        end += 1
    return text[col - 1:end]


_ALPHA = "abcdefghijklmnopqrstuvwxyz"


def _explain_chars(exc: UnexpectedCharacters, text: str, col: int) -> LineSyntaxError:
    ch = text[col - 1] if 0 < col <= len(text) else ""
    allowed = _accepted(exc, exc.allowed)
    if ch == "(":
        rest = text[col:]
        close = rest.find(")")
        if close < 0:
            return LineSyntaxError(col, "unclosed comment found: '(' without ')' on this line")
        return LineSyntaxError(col, "nested comment found: a ( comment ) may not contain "
                                    "'(' or span lines")
    if ch in "oO" and "LETTER" in allowed:
        return LineSyntaxError(col, "bad character used: 'O' (an O-word must begin its line: "
                                    "o100 sub, o<name> call, ...)")
    if allowed & {"OKEYWORD", "OCOND", "CALL"}:
        what = _run(text, col, _ALPHA) or ch
        return LineSyntaxError(col, f"unknown control command in o-word: {what!r} (expected "
                                    f"sub, endsub, call, return, if, elseif, else, endif, "
                                    f"while, endwhile, do, repeat, endrepeat, break, continue)")
    if ch.isalpha() and allowed & _OPERATORS:
        return LineSyntaxError(col, f"unknown operation: {_run(text, col, _ALPHA)!r} (expected "
                                    f"** * / MOD + - EQ NE GT GE LT LE AND OR XOR or ']')")
    if len(_run(text, col, _ALPHA)) > 1 and allowed & _VALUE_START:
        return LineSyntaxError(col, f"unknown function or word: {_run(text, col, _ALPHA)!r} "
                                    f"(functions: ABS ACOS ASIN ATAN COS EXISTS EXP FIX FUP "
                                    f"LN ROUND SIN SQRT TAN)")
    if not ch.isalnum() and ch not in "#[+-.<(" and allowed & _VALUE_START:
        return LineSyntaxError(col, f"bad character used: {ch!r}; expected {_expected(allowed)}")
    if ch == "<" and "NAME" in allowed:
        return LineSyntaxError(col, "unclosed parameter name: '<' without '>'")
    if allowed & _VALUE_START:
        prev = text[:col - 1].rstrip()[-1:]
        return LineSyntaxError(col, f"bad number format: expected a value (a number, "
                                    f"#parameter, [expression] or function) after {prev.upper()!r}, "
                                    f"found {ch!r}")
    return LineSyntaxError(col, f"bad character used: {ch!r}; expected {_expected(allowed)}")


def _explain_token(exc: UnexpectedToken, text: str, col: int) -> LineSyntaxError:
    tok = exc.token
    expected = _accepted(exc, exc.expected)
    o_line = text.lstrip().lstrip("/").lstrip()[:1] in ("o", "O")
    if tok.type == "$END" or isinstance(exc, UnexpectedEOF):
        col = len(text.rstrip("\r\n")) + 1
        if o_line and "LSQB" in expected and not expected & _OPERATORS:
            return LineSyntaxError(col, "expected '[' and an expression here (o-word "
                                        "if/elseif/while/repeat need a [condition])")
        if "RSQB" in expected:
            return LineSyntaxError(col, "unclosed expression: ']' missing")
        if "EQUAL" in expected and re.search(r"#[^=]*$", text):
            return LineSyntaxError(col, "equal sign missing in parameter setting")
        if expected & _VALUE_START:
            prev = text.rstrip()[-1:]
            return LineSyntaxError(col, f"bad number format: missing value after {prev.upper()!r}")
        return LineSyntaxError(col, f"unexpected end of line; expected {_expected(expected)}")
    found = str(tok)
    if tok.type == "ONAME":
        return LineSyntaxError(col, f"bad character used: {found[:1]!r} (an O-word must begin "
                                    f"its line: o100 sub, o<name> call, ...)")
    if tok.type == "NUMBER" and col > 1 and text[col - 2] in "0123456789.":
        start = col - 2
        while start > 0 and text[start - 1] in "0123456789.+-":
            start -= 1
        return LineSyntaxError(start + 1, f"bad number format: "
                                          f"{text[start:col - 1] + found!r} is not a number")
    if expected & {"OKEYWORD", "OCOND", "CALL"}:
        return LineSyntaxError(col, f"unknown control command in o-word: "
                                    f"{_run(text, col, _ALPHA) or found!r}")
    word = _run(text, col, _ALPHA)
    if word and expected & _OPERATORS:
        return LineSyntaxError(col, f"unknown operation: {word!r} (expected ** * / MOD + - "
                                    f"EQ NE GT GE LT LE AND OR XOR or ']')")
    if len(word) > 1 and expected & _VALUE_START and expected <= _VALUE_START | {"NAME"}:
        return LineSyntaxError(col, f"unknown function or word: {word!r} (functions: ABS ACOS "
                                    f"ASIN ATAN COS EXISTS EXP FIX FUP LN ROUND SIN SQRT TAN)")
    if "EQUAL" in expected and re.search(r"#[^=]*$", text[:col - 1]):
        return LineSyntaxError(col, f"equal sign missing in parameter setting: found {found!r}")
    if o_line and expected <= {"$END", "COMMENT", "EOL_COMMENT", "LSQB"}:
        return LineSyntaxError(col, f"unexpected {found!r} after o-word (only [arguments] and "
                                    f"comments may follow)")
    if expected & _VALUE_START and expected <= _VALUE_START | {"NAME"}:
        prev = text[:col - 1].rstrip()[-1:]
        return LineSyntaxError(col, f"bad number format: expected a value (a number, "
                                    f"#parameter, [expression] or function) after "
                                    f"{prev.upper()!r}, found {found!r}")
    if tok.type == "NUMBER":
        return LineSyntaxError(col, f"number {found!r} without a word letter; expected "
                                    f"{_expected(expected)}")
    if tok.type == "BLOCK_DELETE":
        return LineSyntaxError(col, "'/' (block delete) is only allowed at the start of a line")
    if tok.type == "PERCENT":
        return LineSyntaxError(col, "'%' (program wrapper) must be alone on its line")
    return LineSyntaxError(col, f"unexpected {found!r}; expected {_expected(expected)}")


def _explain(exc: UnexpectedInput, text: str) -> LineSyntaxError:
    col = max(int(getattr(exc, "column", 1) or 1), 1)
    if isinstance(exc, UnexpectedCharacters):
        return _explain_chars(exc, text, col)
    if isinstance(exc, UnexpectedToken):
        return _explain_token(exc, text, col)
    if isinstance(exc, UnexpectedEOF):
        col = len(text.rstrip("\r\n")) + 1
        return LineSyntaxError(col, f"unexpected end of line; expected {_expected(exc.expected)}")
    return LineSyntaxError(col, "syntax error")  # pragma: no cover - lark has no other kind


@lru_cache(maxsize=1)
def _blanks_regex() -> re.Pattern:
    t = {d.name: d.pattern.to_regexp() for d in parser().terminals}
    return re.compile(f"({t['COMMENT']}|{t['EOL_COMMENT']})|{t['WS']}")


def delete_blanks(text: str) -> tuple[str, list[int] | None]:
    """``text`` with every blank (the grammar's ``WS``) outside its comments (``COMMENT``,
    ``EOL_COMMENT``) deleted, as LinuxCNC reads a line, and the 0-based column in ``text``
    of each character kept (one more entry: the end); ``(text, None)`` if nothing is."""
    kept, cols, pos = [], [], 0
    for m in _blanks_regex().finditer(text):
        if m.group(1) is None:
            kept.append(text[pos:m.start()])
            cols.extend(range(pos, m.start()))
            pos = m.end()
    if not kept:
        return text, None
    kept.append(text[pos:])
    cols.extend(range(pos, len(text) + 1))
    return "".join(kept), cols


def line_tree(text: str):
    """The LALR parse tree of one line after LinuxCNC's deletion of its blanks
    (:func:`delete_blanks`), its tokens' columns those of ``text``. Raises
    :class:`LineSyntaxError` (at a column of ``text``)."""
    bare, cols = delete_blanks(text)
    try:
        tree = parser().parse(bare)
    except UnexpectedInput as exc:
        err = _explain(exc, bare)
        if cols is not None:
            err.column = cols[min(err.column, len(cols)) - 1] + 1
        raise err from None
    if cols is not None:
        for tok in tree.scan_values(lambda v: isinstance(v, Token)):
            tok.column = cols[tok.column - 1] + 1
    return tree


def parse_line_full(text: str):
    """Parse one line with the LALR parser (:func:`line_tree`).

    Returns ``WRAPPER`` for a ``%`` line, ``None`` for a block-deleted line, a plain word list
    ``[(LETTER, value)]`` (letters upper-case, values floats) when the line is only numeric
    words (and comments that are not messages), else a :class:`~.statement.Stmt`.
    Raises :class:`LineSyntaxError`.
    """
    line = line_tree(text).children[0]
    if line.data == "wrapper":
        return WRAPPER
    try:
        return statement_of(line)
    except BadNumber as exc:
        raise LineSyntaxError(exc.column, exc.message) from None


def word_columns(text: str) -> list[tuple[str, str, int]]:
    """``(LETTER, number_text, column)`` of every numeric word of a line (error path)."""
    _, wc = fast_regexes()
    return [(m.group(1).upper(), m.group(2), m.start() + 1)
            for m in wc.finditer(text) if m.group(1)]


def other_words(text: str, up: str):
    """Routes 2 and 3 of :func:`read_line` for a line that is not only words and blanks."""
    line_re, wc_re = fast_regexes()
    if line_re.fullmatch(text) is not None and ("(" not in text or MESSAGE_RE.search(text) is None):
        if text.lstrip()[:1] == "/":
            return None
        return [(w[0], float(w[1])) for w in wc_re.findall(up) if w[0]]
    return parse_line_full(text)


def read_line(text: str):
    """One line: a plain word list ``[(LETTER, value)]`` (values floats), a
    :class:`~.statement.Stmt` (parameters, expressions, assignments, messages, O-words),
    ``None`` for a block-deleted line, ``WRAPPER`` for ``%``. Raises :class:`LineSyntaxError`.

    Three routes, as in :func:`tiarapost.gcode.program.iter_blocks`: (1) a line of only words
    and blanks is split by ``WORD_SPLIT_RE``; (2) other lines ``LINE_RE`` accepts (comments,
    block delete; no message) are scanned with comments skipped; (3) the rest go to the LALR
    parser.
    """
    split_re, ws_re = split_regexes()
    up = text.upper()
    parts = split_re.split(up)
    if ws_re.fullmatch("".join(parts[::3])) is not None:
        return list(zip(parts[1::3], map(float, parts[2::3])))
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


@lru_cache(maxsize=2)
def _row_regex(with_g1: bool) -> re.Pattern:
    t = {d.name: possessive(d.pattern.to_regexp()) for d in parser().terminals}
    ws = f"(?:{t['WS']})?+"
    letter = re.compile(t["LETTER"])

    def cls(ch: str) -> str:
        assert letter.fullmatch(ch) and letter.fullmatch(ch.lower())
        return f"[{ch}{ch.lower()}]"

    words = "".join(f"(?:{cls(ch)}{ws}({t['NUMBER']}){ws})?+" for ch in ROW_LETTERS)
    number = f"(?:{cls('N')}{ws}(?:{t['NUMBER']}){ws})?+"
    g1 = f"(?:{cls('G')}{ws}(0*+1){ws})?+" if with_g1 else ""
    return re.compile(f"^({ws}){number}{g1}{words}$|^(.*)$", re.MULTILINE)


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
    return _row_regex(False)


def g1_row_regex() -> re.Pattern:
    """ROW_G1_RE: :func:`row_regex` with an optional ``G1`` word after the N word (``G WS?
    0*1 WS?``, a NUMBER the grammar reads as 1), captured: ``(lead, G, X, Y, Z, A, B, F,
    other)`` with ``G == "1"``-like text when the line has it (CAM files that write ``G1`` on
    every line; :func:`tiarapost.gcode.program` runs such rows as fast rows while the motion
    mode is G1, where the word changes nothing)."""
    return _row_regex(True)

