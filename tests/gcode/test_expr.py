"""Expressions: LinuxCNC's precedence, functions, unary signs, errors (checked with rs274)."""
import math

import pytest
from hypothesis import given, settings as hsettings, strategies as st

from tiarapost.gcode.expr import OPERATORS, TOLERANCE_EQUAL

from .ngc_helpers import error_of, messages, needs_rs274, rs274, run

# (expression, value): each checked against rs274 in test_values_match_rs274
CASES = [
    ("2**3**2", 64.0),          # left-associative, like every level
    ("-2**2", 4.0),             # the sign belongs to the number
    ("0-2**2", -4.0),
    ("-#<three>**2", 9.0),      # unary minus binds tighter than **
    ("1 + 2 * 3 EQ 7", 1.0),
    ("1 EQ 1.00001", 1.0),      # TOLERANCE_EQUAL
    ("1 NE 1.00001", 0.0),
    ("2 GE 2.00001", 0.0),      # GE, LE: exact
    ("2 LE 1.99999", 0.0), ("2 GE 2", 1.0),
    ("3 GT 2", 1.0), ("3 LT 2", 0.0),
    ("-7 MOD 3", 2.0), ("7 MOD -3", 1.0), ("7.5 MOD 2", 1.5),
    ("1 OR 0 AND 0", 0.0),      # AND OR XOR: one level, left to right
    ("1 XOR 1", 0.0), ("0 XOR 2", 1.0),
    ("2 GT 1 + 1", 0.0),        # + before comparisons
    ("10 - 2 - 3", 5.0), ("12 / 3 / 2", 2.0), ("2 * 3 MOD 4", 2.0),
    ("ROUND[-2.5]", -3.0), ("ROUND[2.5]", 3.0), ("ROUND[2.4]", 2.0),
    ("FIX[-2.5]", -3.0), ("FUP[-2.5]", -2.0), ("FIX[2.7]", 2.0), ("FUP[2.1]", 3.0),
    ("ATAN[1]/[-1]", 135.0), ("ATAN[-1]/[0]", -90.0),
    ("SIN[30]", 0.5), ("COS[60]", 0.5), ("TAN[45]", 1.0),
    ("ASIN[1]", 90.0), ("ACOS[0]", 90.0),
    ("SQRT[16]", 4.0), ("ABS[-3]", 3.0), ("EXP[0]", 1.0), ("LN[1]", 0.0),
    ("sin[30] + cos[60]", 1.0), ("-[1 + 2]", -3.0), ("+[2]", 2.0), ("-SIN[30]", -0.5),
    ("[1 + 2] * [3 - 1]", 6.0), ("#<three> * -2", -6.0), ("2 ** -1", 0.5),
    ("[-8] ** 3", -512.0),
    ("EXISTS[#<three>]", 1.0), ("EXISTS[#<nothing>]", 0.0), ("EXISTS[#<_nothing>]", 0.0),
]


def _program(cases):
    lines = ["#<three> = 3"]
    for k, (e, _) in enumerate(cases):
        lines.append(f"#100 = [{e}]")
        lines.append(f"(DEBUG,{k} #100)")
    lines.append("M2")
    return "\n".join(lines) + "\n"


def test_values():
    got = messages(_program(CASES))
    assert len(got) == len(CASES)
    for (expr, want), text in zip(CASES, got):
        k, v = text.split()
        assert float(v) == pytest.approx(want, abs=1e-9), expr


@needs_rs274
def test_values_match_rs274(tmp_path):
    text = _program(CASES)
    theirs, _, out = rs274(tmp_path, text)
    assert theirs == messages(text), out


@pytest.mark.parametrize("expr, at, fragment", [
    ("1/0", "/0", "attempt to divide by zero"),
    ("5 MOD 0", "MOD", "divide by zero"),
    ("SQRT[-1]", "SQRT", "negative argument to sqrt"),
    ("LN[0]", "LN", "zero or negative argument to ln"),
    ("ACOS[2]", "ACOS", "argument to acos out of range"),
    ("ASIN[-2]", "ASIN", "argument to asin out of range"),
    ("[-2]**0.5", "**", "attempt to raise negative to non-integer power"),
    ("0 ** -1", "**", "divide by zero"),
    ("EXP[1000]", "EXP", "infinity"),
    ("10 ** 400", "**", "infinity"),
    ("#<undefined>", "#<", "named parameter #<undefined> not defined"),
])
def test_evaluation_errors(expr, at, fragment):
    """Each error names the rule (LinuxCNC's wording) with the caret on the operator,
    function or parameter."""
    text = f"#1 = [{expr}]"
    err = error_of(text + "\n")
    assert err.line == 1 and text[err.column - 1:].startswith(at), err
    assert fragment in err.message


def test_word_value_out_of_range_is_an_error_at_its_column():
    err = error_of("G1 F100\nG1 X[10 ** 9] Y1\n")
    assert (err.line, err.column) == (2, 4) and "number out of range" in err.message
    err = error_of("G1 F100\nG1 X[1 ** 400 * 99999999 * 99999] Y1\n")
    assert "number out of range" in err.message


def test_unary_minus_before_brackets_and_parameters_moves():
    blocks, _, errors = run("#<v> = 2\n#1 = 3\nG1 F100 Z-[#<v>] X-#1 Y-SIN[30]\n")
    assert not errors
    assert blocks[-1].end.G == pytest.approx((-3.0, -0.5, -2.0))


_atom = st.sampled_from(["1", "2.5", "-3", "0", "#1", "#<a>", "[1+1]", "SIN[30]", "ABS[-4]",
                         "FIX[2.5]", "ATAN[1]/[1]", "0.5"])
_op = st.sampled_from(["+", "-", "*", "/", "**", "MOD", "EQ", "NE", "GT", "GE", "LT", "LE",
                       "AND", "OR", "XOR"])


@st.composite
def _exprs(draw, depth=0):
    n = draw(st.integers(1, 4))
    parts = [draw(_atom) if depth > 1 or draw(st.booleans()) else f"[{draw(_exprs(depth + 1))}]"
             for _ in range(n)]
    out = parts[0]
    for p in parts[1:]:
        out += f" {draw(_op)} {p}"
    return out


@hsettings(max_examples=150, deadline=None)
@given(_exprs())
def test_random_expressions_evaluate_or_fail_cleanly(text):
    """No traceback: every random expression is a value or a program error."""
    blocks, msgs, errors = run(f"#1 = 2\n#<a> = 3\n#2 = [{text}]\n(DEBUG,#2)\n")
    assert errors or len(msgs) == 1


def test_operator_table_is_complete():
    assert set(OPERATORS) == {"**", "*", "/", "MOD", "+", "-", "EQ", "NE", "GT", "GE", "LT",
                              "LE", "AND", "OR", "XOR"}
    assert OPERATORS["EQ"](1.0, 1.0 + TOLERANCE_EQUAL / 2, 1) == 1.0
    assert math.isclose(OPERATORS["MOD"](-1.0, 3.0, 1), 2.0)


@needs_rs274
def test_random_expressions_match_rs274(tmp_path):
    """A fixed sample of random expressions, one rs274 run: the same values (or both fail)."""
    import random

    rnd = random.Random(11)
    atoms = ["1", "2.5", "-3", "#1", "#<a>", "[1+1]", "SIN[30]", "ABS[-4]", "FIX[2.5]",
             "ATAN[1]/[2]", "0.5", "7"]
    ops = ["+", "-", "*", "/", "**", "MOD", "EQ", "NE", "GT", "GE", "LT", "LE", "AND", "OR",
           "XOR"]
    cases = []
    while len(cases) < 60:
        n = rnd.randint(2, 5)
        e = rnd.choice(atoms)
        for _ in range(n - 1):
            e += f" {rnd.choice(ops)} {rnd.choice(atoms)}"
        if rnd.random() < 0.3:
            e = f"[{e}] {rnd.choice(ops)} {rnd.choice(atoms)}"
        prog = f"#1 = 2\n#<a> = 3\n#2 = [{e}]\n(DEBUG,#2)\nM2\n"
        blocks, msgs, errors = run(prog)
        if not errors:
            cases.append((e, float(msgs[0][1])))
    lines = ["#1 = 2", "#<a> = 3"]
    for k, (e, _) in enumerate(cases):
        lines += [f"#2 = [{e}]", "(DEBUG,#2)"]
    theirs, _, out = rs274(tmp_path, "\n".join(lines + ["M2"]) + "\n")
    assert len(theirs) == len(cases), out
    for (e, ours), t in zip(cases, theirs):
        assert float(t) == pytest.approx(ours, rel=1e-6, abs=1e-6), e


@pytest.mark.parametrize("text, column", [
    ("#1 = " + "9" * 400, 6),
    ("#1 = [2 * " + "9" * 400 + "]", 11),
    ("G1 X[" + "9" * 400 + "]", 6),
    ("G1 X" + "9" * 400, 4),
])
def test_overflowing_numbers_are_errors_at_their_column(text, column):
    err = error_of(text + "\n")
    assert (err.line, err.column) == (1, column) and "number out of range" in err.message


def test_overflowing_number_in_a_subroutine_file(tmp_path):
    (tmp_path / "s.ngc").write_text("o<s> sub\nG1 X" + "9" * 400 + " F1\no<s> endsub\n")
    (tmp_path / "m.ngc").write_text("o<s> call\n")
    err = run("", path=tmp_path / "m.ngc")[2][0]
    assert err.file.endswith("s.ngc") and (err.line, err.column) == (2, 4)
