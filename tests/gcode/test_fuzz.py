"""No input makes the front end raise anything but its own error, with a line and a column."""
import tempfile
from pathlib import Path

from hypothesis import given, settings as hsettings, strategies as st

from tiarapost.errors import ProgramError, ProgramErrors
from tiarapost.gcode import GcodeSettings, load_program, parse_program

EX = Path(__file__).resolve().parents[2] / "examples"
SETTINGS = GcodeSettings()
EXAMPLES = sorted(p.read_text() for p in EX.glob("*.ngc"))


def _parse_ok_or_program_error(text: str):
    try:
        parse_program(text, SETTINGS, name="fuzz.ngc")
    except ProgramErrors as exc:
        for e in exc.errors:
            assert isinstance(e, ProgramError)
            assert e.line >= 1 and e.column >= 1
            assert e.file == "fuzz.ngc" and e.message
        str(exc)


@hsettings(max_examples=150, deadline=None)
@given(blob=st.binary(max_size=300))
def test_random_bytes(blob):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.ngc"
        path.write_bytes(blob)
        try:
            load_program(path, SETTINGS)
        except ProgramErrors as exc:
            assert all(e.line >= 1 and e.column >= 1 for e in exc.errors)


_word = st.builds(lambda l, sp, v: f"{l}{sp}{v}",
                  st.sampled_from(list("ABCDFGIJKLMNPQRSTUXYZgxyzm")),
                  st.sampled_from(["", " "]),
                  st.one_of(st.sampled_from(["0", "1", "2", "3", "4", "6", "17", "18", "19", "20",
                                             "21", "30", "54", "55", "61", "61.1", "64", "80",
                                             "90", "91", "90.1", "91.1", "94", "-1", ".5", "1e5",
                                             "1.2.3", "", "--1", "+"]),
                            st.floats(-500, 2500, allow_nan=False).map(lambda f: f"{f:.3f}")))
_line = st.lists(st.one_of(_word, st.sampled_from(["(c)", "; x", "(", ")", "/", "%", "#1", "[",
                                                     "\t", "  "])), max_size=8).map(" ".join)


@hsettings(max_examples=300, deadline=None)
@given(st.lists(_line, max_size=12))
def test_word_soup(lines):
    _parse_ok_or_program_error("\n".join(lines))


@hsettings(max_examples=100, deadline=None)
@given(st.sampled_from(range(len(EXAMPLES))), st.lists(
    st.tuples(st.integers(0, 10**6), st.sampled_from(["del", "ins", "dup"]),
              st.sampled_from(list("GXYZABCFIJKRPM0123456789.-+ ()/;%#\n\x00é"))), max_size=6))
def test_mutated_examples(which, edits):
    text = list(EXAMPLES[which])
    for pos, op, ch in edits:
        i = pos % (len(text) + 1)
        if op == "del" and i < len(text):
            del text[i]
        elif op == "ins":
            text.insert(i, ch)
        elif i < len(text):
            text.insert(i, text[i])
    _parse_ok_or_program_error("".join(text))


def _reference_blocks(text: str):
    """Blocks from the per-line reader (read_line, which the grammar test checks against the
    LALR parser) run line by line by the NGC executor: what iter_blocks' batched routes (row
    regex, fast rows) must reproduce."""
    from tiarapost.gcode.interpreter import Interpreter
    from tiarapost.gcode.ngc import Executor, ProgramEnd
    from tiarapost.gcode.syntax import WRAPPER

    interp, out, errors, wrappers = Interpreter(SETTINGS), [], [], 0
    ngc = Executor(interp, SETTINGS, "<program>", errors, sink=lambda *a: None)
    try:
        for lineno, line in enumerate(text.split("\n"), 1):
            line = line.rstrip("\r\n")
            if not line:
                continue
            if ngc.top_line(line, lineno, out) is WRAPPER:
                wrappers += 1
                if wrappers == 2:
                    break
    except ProgramEnd:
        pass
    return out, sorted({e.line for e in errors}), errors


@hsettings(max_examples=200, deadline=None)
@given(st.lists(_line, max_size=12))
def test_streaming_routes_match_the_reference(lines):
    text = "\n".join(["G1 F600"] + lines)
    ref, bad, _ = _reference_blocks(text)
    try:
        got = parse_program(text, SETTINGS).blocks
        lines_bad = []
    except ProgramErrors as exc:
        lines_bad = sorted({e.line for e in exc.errors})
        got = None
    assert lines_bad == bad
    if got is not None:
        key = lambda b: (b.kind, b.start, b.end, b.feed_mm_s, b.line, b.column)  # noqa: E731
        assert [key(b) for b in got] == [key(b) for b in ref]


_coord = st.one_of(st.none(), st.floats(-300, 300, allow_nan=False).map(lambda f: f"{f:.4f}"))


@hsettings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(_coord, _coord, _coord, _coord, _coord, st.sampled_from(["G0", "G1"])),
                min_size=1, max_size=6), st.sampled_from(["G21", "G20"]), st.sampled_from(["G54", "G55"]))
def test_inlined_fast_move_equals_the_general_move(moves, units, offset):
    """Interpreter.fast (inlined hot path) builds the same blocks as Interpreter._line."""
    from tiarapost.gcode.interpreter import Interpreter

    s = GcodeSettings(work_offsets={"G55": (1.0, -2.0, 2000.0)})
    fast_i, slow_i = Interpreter(s), Interpreter(s)
    for it in (fast_i, slow_i):
        it.execute([("G", units[1:]), ("G", offset[1:]), ("F", "600")], 1, 1)
    for k, (*axes, motion) in enumerate(moves):
        vals = {L: v for L, v in zip("XYZAB", axes) if v is not None}
        if not vals:
            continue
        for it in (fast_i, slow_i):
            it.motion = motion
        b1 = fast_i.fast(dict(vals), k + 2, 1)
        b2 = slow_i._line(motion, dict(vals), k + 2, 1, None)
        assert b1 == b2


_fast_line = st.one_of(
    st.lists(st.tuples(st.sampled_from(list("XYZABF")), _coord.filter(bool)), max_size=6).map(
        lambda ws: " ".join(f"{L}{v}" for L, v in ws)),
    _line)


def _outcome(make):
    try:
        blocks = list(make())
    except ProgramErrors as exc:
        return [(e.line, e.column, e.message) for e in exc.errors]
    return [(b.kind, b.start, b.end, b.feed_mm_s, b.line, b.column, b.stop) for b in blocks]


@hsettings(max_examples=150, deadline=None)
@given(st.lists(_fast_line, max_size=40), st.sampled_from(["\n", "\r\n"]),
       st.integers(1, 7), st.integers(1, 60))
def test_pieces_and_lines_give_the_same_program(lines, eol, per_piece, piece_chars):
    """iter_blocks over file lines (any batch size), parse_program on the text (any piece
    size) and on a file (any read size) give the same blocks and errors as the reference."""
    import tiarapost.gcode.program as P

    text = eol.join(["G1 F600"] + lines) + eol
    want = _outcome(lambda: P._blocks_of_texts(P._pieces(text, 1 << 20), SETTINGS, "x"))
    got_lines = _outcome(lambda: P._blocks_of_texts(
        P._joined(text.splitlines(keepends=True), per_piece), SETTINGS, "x"))
    got_pieces = _outcome(lambda: P._blocks_of_texts(P._pieces(text, piece_chars), SETTINGS, "x"))
    assert got_lines == want and got_pieces == want
    ref, bad, _ = _reference_blocks(text.replace("\r\n", "\n"))
    if bad:
        assert [e[0] for e in want] == bad
    else:
        key = lambda b: (b.kind, b.start, b.end, b.feed_mm_s, b.line, b.column)  # noqa: E731
        assert [w[:6] for w in want] == [key(b) for b in ref]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.ngc"
        path.write_bytes(text.encode())
        old = P.READ_CHUNK_BYTES
        P.READ_CHUNK_BYTES = piece_chars
        try:
            got_file = _outcome(lambda: parse_program(path, SETTINGS, name="x").blocks)
        finally:
            P.READ_CHUNK_BYTES = old
    assert got_file == want


# -- the NGC language: parameters, expressions, O-words ---------------------------------------
_value = st.recursive(
    st.one_of(st.sampled_from(["1", "-2.5", "0", ".5", "#1", "#2", "#<a>", "#<_g>", "#<nope>",
                               "##1", "#0", "#5602", "#<>", "1e3", "400"]),
              st.integers(-10**12, 10**12).map(str)),
    lambda inner: st.one_of(
        st.tuples(inner, st.sampled_from(["+", "-", "*", "/", "**", "MOD", "EQ", "NE", "GT", "GE",
                                          "LT", "LE", "AND", "OR", "XOR", "FOO", ""]), inner)
        .map(lambda t: f"[{t[0]} {t[1]} {t[2]}]"),
        st.tuples(st.sampled_from(["SIN", "COS", "TAN", "ASIN", "ACOS", "SQRT", "LN", "EXP", "ABS",
                                   "FIX", "FUP", "ROUND", "-", "+", "NOPE"]), inner)
        .map(lambda t: f"{t[0]}[{t[1]}]" if t[0].isalpha() else f"{t[0]}{t[1]}"),
        st.tuples(inner, inner).map(lambda t: f"ATAN[{t[0]}]/[{t[1]}]"),
        st.just("EXISTS[#<a>]")),
    max_leaves=6)
_ngc_line = st.one_of(
    st.tuples(st.sampled_from(["#1", "#2", "#<a>", "#<_g>", "#[1+1]", "#5420", "#0"]), _value)
    .map(lambda t: f"{t[0]} = {t[1]}"),
    st.tuples(st.sampled_from(list("XYZABFGMIJ")), _value).map(lambda t: f"G1 {t[0]}{t[1]}"),
    st.tuples(st.sampled_from(["o1", "o2", "o<s>", "o<t>"]),
              st.sampled_from(["sub", "endsub", "call", "return", "if", "elseif", "else", "endif",
                               "while", "endwhile", "do", "repeat", "endrepeat", "break",
                               "continue", "bogus", ""]),
              st.one_of(st.just(""), _value.map(lambda v: f"[{v}]")))
    .map(lambda t: f"{t[0]} {t[1]} {t[2]}"),
    st.sampled_from(["(DEBUG,#1 #<a> #<_g> #9999)", "(PRINT,x)", "(MSG,#1)", "M2", "%", "G1 F100",
                     "o<s> call [1] [2]", "o1 while [#1 LT 3]", "#1 = [#1 + 1]", "o1 endwhile"]))


@hsettings(max_examples=300, deadline=None)
@given(st.lists(_ngc_line, max_size=14))
def test_ngc_soup(lines):
    """Random programs of parameters, expressions and O-words: blocks or program errors with a
    line and column, never another exception, never a hang (the loop limit, lowered here)."""
    import pytest

    from tiarapost.gcode import flow, ngc

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(flow, "MAX_LOOP_ITERATIONS", 200)
        mp.setattr(ngc, "stderr_sink", lambda *a: None)
        text = "\n".join(lines)
        try:
            parse_program(text, SETTINGS, name="fuzz.ngc", sink=lambda *a: None)
        except ProgramErrors as exc:
            for e in exc.errors:
                assert isinstance(e, ProgramError) and e.message
                assert e.line >= 1 and e.column >= 1 and e.file == "fuzz.ngc"
            str(exc)


@hsettings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.sampled_from(list("#[]<>=oO0123456789.+-*/ ()xgGSINatmodeqAND,\t")),
               max_size=40))
def test_ngc_characters(text):
    """Any line made of the language's characters: parsed or a syntax error, never a traceback;
    the fast routes agree with the LALR parser on it."""
    from tiarapost.gcode.syntax import LineSyntaxError, parse_line_full, read_line

    def outcome(f):
        try:
            return f(text)
        except LineSyntaxError as e:
            assert 1 <= e.column <= len(text) + 1 and e.message
            return "error"

    assert outcome(read_line).__repr__() == outcome(parse_line_full).__repr__()
    _parse_ok_or_program_error(text)


_g_row = st.builds(lambda g, x, y, f: f"{g}X{x} Y{y}{f}",
                   st.sampled_from(["", "G1 ", "G01 ", "g1", "G0 ", "G2 ", "N5 G1 "]),
                   st.integers(-50, 50), st.integers(-50, 50),
                   st.sampled_from(["", " F600", " F0"]))


@hsettings(max_examples=150, deadline=None)
@given(st.lists(st.one_of(_g_row, st.sampled_from(["G0", "G1", "G91", "G90", "G2 X0 Y0 I1",
                                                    "G1 X1 F0", "F0"])), max_size=40))
def test_g1_rows_match_the_reference(lines):
    """Lines with an explicit G1 (fast rows while the motion mode is G1) give the blocks and
    the erroneous lines of the per-line reference, whatever the modal changes between them."""
    from tiarapost.gcode import iter_blocks

    text = "\n".join(["G1 F600"] + lines)
    ref, _, ref_errors = _reference_blocks(text)
    try:
        got = list(iter_blocks(text.split("\n"), SETTINGS, sink=lambda *a: None))
        errors = []
    except ProgramErrors as exc:
        errors = exc.errors
        got = None
    where = lambda errs: sorted((e.line, e.column, e.message) for e in errs)  # noqa: E731
    assert where(errors) == where(ref_errors)
    if got is not None:
        key = lambda b: (b.kind, b.start, b.end, b.feed_mm_s, b.line, b.column)  # noqa: E731
        assert [key(b) for b in got] == [key(b) for b in ref]
