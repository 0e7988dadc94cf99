"""Parameters: numbered and named, assignment timing, scoping, read-only, messages."""
import pytest

from tiarapost.gcode.params import MAX_NUMBERED, Parameters, check_number, check_writable

from .ngc_helpers import error_of, messages, needs_rs274, rs274, run

SCOPING = """#1 = 5
#2 = 7
#<loc> = 2
#<_glob> = 1
o100 sub
  (DEBUG,in #1 #2 #3 #<loc> #<_glob>)
  #3 = 9
  #<loc2> = 3
  #<_glob> = 2
  #<x> = 4
  o100 return [#<x> * 2]
o100 endsub
#3 = 5
o100 call [3]
(DEBUG,out #1 #2 #3 #<loc> #<loc2> #<_glob> #<_value> #<_value_returned>)
#1 = 1 #2 = #1
(DEBUG,same line #1 #2)
#<My Var> = 5
(DEBUG,names #<myvar> #<MY VAR> #<_undefined>)
#1 = 2
##1 = 4
#[#1 + 1] = 6
(DEBUG,indirect #2 #3)
M2
"""


def test_scoping_and_timing():
    got = messages(SCOPING)
    assert got == [
        "in 3.000000 0.000000 0.000000 ###### 1.000000",
        "out 5.000000 7.000000 5.000000 2.000000 ###### 2.000000 8.000000 1.000000",
        "same line 1.000000 5.000000",     # #2 = the old #1: reads come before assignments
        "names 5.000000 5.000000 ######",
        "indirect 4.000000 6.000000",
    ]


@needs_rs274
def test_scoping_matches_rs274(tmp_path):
    theirs, _, out = rs274(tmp_path, SCOPING)
    assert theirs == messages(SCOPING), out


def test_message_after_assignments_and_kinds():
    blocks, msgs, errors = run("#1 = 7 (DEBUG, n=#1)\n(PRINT,p #1)\n(MSG,m #1)\n(msg ,not one)\n")
    assert not errors
    assert msgs == [("DEBUG", " n=7.000000"), ("PRINT", "p 7.000000"), ("MSG", "m #1")]


@pytest.mark.parametrize("text, fragment", [
    ("#0 = 1", "parameter number out of range: #0"),
    (f"#{MAX_NUMBERED + 1} = 1", "parameter number out of range"),
    ("#1 = #-1", "parameter number out of range"),
    ("#5420 = 3", "parameter #5420 is read-only"),
    ("#5400 = 3", "read-only"),
    ("#1 = 1.5\n#[#1] = 3", "non-integer value for a parameter number"),
    ("#1 = #<nothing>", "named parameter #<nothing> not defined"),
    ("#1 = #<_nothing>", "named parameter #<_nothing> not defined"),
    ("#<> = 1", "empty parameter name"),
])
def test_parameter_errors(text, fragment):
    err = error_of(text + "\n")
    assert fragment in err.message


def test_a_subroutine_does_not_see_its_callers_locals():
    err = error_of("#<x> = 1\no1 sub\n#1 = #<x>\no1 endsub\no1 call\n")
    assert (err.line, err.column) == (3, 6) and "#<x> not defined" in err.message


def test_table_contract():
    p = Parameters()
    assert p.get(5) == 0.0
    p.set(5, 2)
    assert p.get(5) == 2.0
    p.live = lambda n: 42.0 if n == 5420 else None
    assert p.get(5420) == 42.0 and p.get(5) == 2.0
    p.set(1, 9)
    p.enter([1.0, 2.0])
    assert (p.get(1), p.get(2), p.get(3), p.level) == (1.0, 2.0, 0.0, 1)
    p.set_named("loc", 3)
    p.set_named("_g", 4)
    p.leave(None)
    assert p.get(1) == 9.0 and p.get_named("loc") is None and p.get_named("_g") == 4.0
    assert p.get_named("_value_returned") == 0.0
    assert check_number(1) is None and check_number(MAX_NUMBERED) is None
    assert check_writable(5420) and check_writable(5221) is None


PREDEFINED = """G21 G1 X5 Y2 F600
(DEBUG,#<_x> #<_y> #<_z> #<_metric> #<_imperial> #<_line> #<_absolute> #<_incremental>)
G20 G91
(DEBUG,#<_x> #<_imperial> #<_incremental> #<_call_level>)
M2
"""


def test_predefined_globals_of_the_modal_state():
    assert messages(PREDEFINED) == [
        "5.000000 2.000000 0.000000 1.000000 0.000000 2.000000 1.000000 0.000000",
        "0.196850 1.000000 1.000000 0.000000"]
    err = error_of("#1 = #<_hal[spindle.0.at-speed]>\n")
    assert "not supported" in err.message and "HAL" in err.message


@needs_rs274
def test_predefined_globals_match_rs274(tmp_path):
    theirs, _, out = rs274(tmp_path, PREDEFINED)
    assert theirs == messages(PREDEFINED), out
