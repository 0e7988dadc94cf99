"""The grammar, the fast path built from its terminals, and syntax errors."""
import pytest
from hypothesis import given, settings as hsettings, strategies as st

from tiarapost import grammar_text
from tiarapost.errors import ProgramErrors
from tiarapost.gcode import parse_program
from tiarapost.gcode.syntax import (WRAPPER, LineSyntaxError, delete_blanks, fast_regexes,
                                    line_tree, parse_line_full, parser, read_line,
                                    split_regexes)


def test_grammar_is_lalr_and_shipped():
    assert "LETTER" in grammar_text("rs274.lark")
    assert parser().options.parser == "lalr"


def test_fast_path_regexes_come_from_the_grammar():
    terms = {t.name: t.pattern.to_regexp() for t in parser().terminals}
    line_re, _ = fast_regexes()
    split_re, ws_re = split_regexes()
    for name in ("LETTER", "NUMBER", "COMMENT", "EOL_COMMENT", "WS"):
        assert terms[name] in line_re.pattern
    assert terms["NUMBER"] in split_re.pattern and terms["LETTER"] in split_re.pattern
    assert terms["WS"] in ws_re.pattern


@pytest.mark.parametrize("text, words", [
    ("G1 X-1.5 Y.5 Z+2 F1200", [("G", 1.0), ("X", -1.5), ("Y", .5), ("Z", 2.0), ("F", 1200.0)]),
    ("g1x 2.y3", [("G", 1.0), ("X", 2.0), ("Y", 3.0)]),
    ("N10 G0 (move X9) X1 ; X5 rest", [("N", 10.0), ("G", 0.0), ("X", 1.0)]),
    ("G1 X1 (msg is only a message after the parenthesis)", [("G", 1.0), ("X", 1.0)]),
    ("   ", []),
    ("(only a comment)", []),
    ("; semicolon comment", []),
])
def test_read_line(text, words):
    got = read_line(text)
    assert got == words


def test_block_delete_and_wrapper():
    assert read_line("/G0 X1") is None
    assert read_line("  / G0 X1") is None
    assert read_line("%") == WRAPPER


@pytest.mark.parametrize("text, column, fragment", [
    ("G1 X", 5, "bad number format"),
    ("G1 X1.2.3", 5, "bad number format"),
    ("G1 X Y2", 6, "bad number format"),
    ("G1 (open", 4, "unclosed comment"),
    ("G1 (a (b) c)", 4, "nested comment"),
    ("G1 #1", 6, "equal sign missing in parameter setting"),
    ("G1 X[1+2", 9, "unclosed expression"),
    ("G1 X[1 FOO 2]", 8, "unknown operation: 'FOO'"),
    ("G1 X[FOO[2]]", 6, "unknown function or word: 'FOO'"),
    ("G1 X#<a", 6, "unclosed parameter name"),
    ("G1 X1 O2", 7, "an O-word must begin its line"),
    ("o1 foo", 4, "unknown control command in o-word: 'foo'"),
    ("o1 if", 6, "need a [condition]"),
    ("o1 call [1]+[2]", 12, "after o-word"),
    ("12 X1", 1, "without a word letter"),
    ("G1 X1 &", 7, "bad character used"),
    ("G1 X1 @", 8, "missing value after"),
    ("G1 X1 %", 7, "alone on its line"),
])
def test_syntax_errors(text, column, fragment):
    with pytest.raises(LineSyntaxError) as e:
        read_line(text)
    assert e.value.column == column
    assert fragment in e.value.message


def test_all_syntax_errors_of_a_file_are_reported():
    text = "G1 X1 F100\nG1 X\nG1 Y2\nG1 Z#\nG1 X1.2.3\n"
    with pytest.raises(ProgramErrors) as e:
        parse_program(text, name="p.ngc")
    errs = e.value.errors
    assert [(x.line, x.column) for x in errs] == [(2, 5), (4, 6), (5, 5)]
    out = str(e.value)
    assert "p.ngc:2:5: error: bad number format" in out
    assert "    G1 X\n        ^" in out
    assert "3 error(s)" in out


_alphabet = st.sampled_from(list("GXYZAB01234.56789-+ ()/;%#\tfxN"))


@hsettings(max_examples=300, deadline=None)
@given(st.text(alphabet=_alphabet, max_size=30))
def test_fast_path_agrees_with_the_lalr_parser(text):
    """A line the fast path accepts is one the parser accepts, with the same words."""
    line_re, _ = fast_regexes()
    try:
        full = parse_line_full(text)
    except LineSyntaxError:
        full = "error"
    if line_re.fullmatch(text) is not None:
        assert full != "error"
        fast = read_line(text)
        assert fast == full
    else:
        # scan_line falls back to the parser: same outcome
        try:
            fast = read_line(text)
        except LineSyntaxError:
            fast = "error"
        assert fast == full


_row_alphabet = st.sampled_from(list("XYZABFNxyzabfnG01234.56789-+ \t\r()/;%#Q"))


@hsettings(max_examples=400, deadline=None)
@given(st.text(alphabet=_row_alphabet, max_size=40))
def test_fast_rows_agree_with_the_lalr_parser(text):
    """A line the row regex takes as a fast row is one the parser accepts (after the deletion
    of blanks) with the same words (the N word aside, which the interpreter ignores)."""
    from tiarapost.gcode.syntax import ROW_LETTERS, row_regex

    (row,) = row_regex().findall(text)
    lead, *nums, other = row
    if other:
        assert other == text
        return
    tree = line_tree(text).children[0]
    assert tree.data == "block"
    full = [(str(w.children[0]).upper(), str(w.children[1].children[0]), w.children[0].column)
            for w in tree.children]
    words = [(w[0], w[1]) for w in full if w[0] != "N"]
    assert words == [(L, v) for L, v in zip(ROW_LETTERS, nums) if v]
    if words:
        assert len(lead) + 1 == full[0][2] or full[0][0] == "N"


@hsettings(max_examples=200, deadline=None)
@given(st.lists(st.text(alphabet=_row_alphabet, max_size=12), max_size=8))
def test_row_regex_gives_one_row_per_line(lines):
    from tiarapost.gcode.syntax import row_regex

    text = "\n".join(lines)
    assert len(row_regex().findall(text)) == text.count("\n") + 1


@pytest.mark.parametrize("rx, strings", [
    (r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)", ["1", "-1.5", ".5", "+2.", "1.2.3", "", "-", "12a"]),
    (r"[ \t]+", [" ", "\t  ", "", "x"]),
    (r"\([^()\r\n]*\)", ["()", "(a b)", "(a(b)", "(x"]),
    (r"[]a+]+x?", ["]", "a+]x", "x", "]]xx"]),
])
def test_possessive_matches_what_the_original_matches(rx, strings):
    """possessive(rx) accepts a subset of what rx accepts; for the grammar's terminals (and
    these token strings) the same set."""
    import re

    from tiarapost.gcode.syntax import possessive

    p, q = re.compile(rx), re.compile(possessive(rx))
    assert possessive(rx) != rx
    for s in strings:
        assert (q.fullmatch(s) is not None) == (p.fullmatch(s) is not None), s


@hsettings(max_examples=400, deadline=None)
@given(st.text(alphabet=_row_alphabet, max_size=40))
def test_g1_rows_agree_with_the_lalr_parser(text):
    """A fast row of ROW_G1_RE is a line the parser accepts with the same words, a G word
    of value 1 first when the row has one."""
    from tiarapost.gcode.syntax import ROW_LETTERS, g1_row_regex

    (row,) = g1_row_regex().findall(text)
    lead, g, *nums, other = row
    if other:
        assert other == text
        return
    tree = line_tree(text).children[0]
    full = [(str(w.children[0]).upper(), str(w.children[1].children[0]), w.children[0].column)
            for w in tree.children]
    words = [(w[0], w[1]) for w in full if w[0] != "N"]
    want = ([("G", g)] if g else []) + [(L, v) for L, v in zip(ROW_LETTERS, nums) if v]
    assert words == want and (not g or float(g) == 1.0)
    if words:
        assert len(lead) + 1 == full[0][2] or full[0][0] == "N"


# -- LinuxCNC's deletion of blanks -----------------------------------------------------------

@pytest.mark.parametrize("text, words", [
    ("G1 X1 .5", [("G", 1.0), ("X", 1.5)]),
    ("G 0 1 X 1 2 . 5", [("G", 1.0), ("X", 12.5)]),
    ("g1 x -\t3", [("G", 1.0), ("X", -3.0)]),
    ("N 1 0 G1 X1", [("N", 10.0), ("G", 1.0), ("X", 1.0)]),
    ("G1 X1 (a  b) Y 2 ; c  d", [("G", 1.0), ("X", 1.0), ("Y", 2.0)]),
])
def test_blanks_outside_comments_are_deleted(text, words):
    """rs274 reads a line with its blanks deleted (tests/gcode/ngc/blanks.ngc compares the
    motion with it): every route gives the words of the blank-free line."""
    assert read_line(text) == words


def test_a_comment_still_separates_and_keeps_its_blanks():
    with pytest.raises(LineSyntaxError) as e:
        read_line("G1 X1 (c) .25")            # rs274: "Bad character '.' used"
    assert e.value.column == 11 and "'.25' without a word letter" in e.value.message
    stmt = read_line("G1 X 1 (DEBUG, a  b = #1)")
    assert stmt.messages == [("DEBUG", " a  b = #1", 8)] and stmt.words[1][2] == 4


def test_delete_blanks_keeps_columns():
    bare, cols = delete_blanks(" G 1\tX1 (a b) ; x y")
    assert bare == "G1X1(a b); x y"
    assert [cols[k] for k in range(4)] == [1, 3, 5, 6] and cols[-1] == 19
    assert delete_blanks("G1X1") == ("G1X1", None)


_blank_alphabet = st.sampled_from(list("GXYZFNo0123456789.-+#[]=<>abs()"))


@hsettings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_blank_alphabet, st.sampled_from(["", "", " ", "\t", "  "])),
                max_size=16))
def test_blanks_anywhere_outside_comments_change_nothing(chars):
    """A line with blanks put anywhere (no comment) reads as the line without them: the fast
    routes and the parser (the fast path stays sound under the deletion)."""
    from tiarapost.gcode.statement import Stmt

    text = "".join(c + b for c, b in chars)
    bare = "".join(c for c, _ in chars)

    def tree(v):               # a value tree without its columns (they are the line's own)
        if v.__class__ is not tuple:
            return v
        kind = v[0]
        keep = {"op": 4, "#": 2, "<": 2, "f": 3, "atan": 3}.get(kind, len(v))
        return tuple(tree(x) for x in v[:keep])

    def outcome(line):
        try:
            got = read_line(line)
        except LineSyntaxError as exc:
            return ("error", exc.message)
        if isinstance(got, Stmt):
            return ([(w[0], tree(w[1])) for w in got.words],
                    [(tree(a[0]), tree(a[1])) for a in got.assigns],
                    got.oword and (got.oword.name, got.oword.keyword,
                                   [tree(a) for a in got.oword.args]))
        return got

    got, want = outcome(text), outcome(bare)
    if isinstance(want, tuple) and want[0] == "error":
        assert isinstance(got, tuple) and got[0] == "error"
    else:
        assert got == want
