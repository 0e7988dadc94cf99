"""O-word control flow: sub/call/return, if/elseif/else, while, do-while, repeat, break,
continue, subroutine files, structure errors, the loop limit (checked with rs274)."""
import pytest

from tiarapost.gcode import GcodeSettings, flow, iter_blocks

from .ngc_helpers import ORIGIN, error_of, messages, needs_rs274, rs274, run

FLOW = """o1 if [1]
(DEBUG,if)
o1 elseif [1]
(DEBUG,elseif)
o1 else
(DEBUG,else)
o1 endif
o2 if [0]
(DEBUG,no)
o2 elseif [2 GT 1]
(DEBUG,elseif2)
o2 endif
o3 if [0]
o3 else
(DEBUG,else3)
o3 endif
o4 repeat [2.5]
(DEBUG,r)
o4 endrepeat
#1 = 0
o5 do
#1 = [#1 + 1]
(DEBUG,do #1)
o5 while [#1 LT 3]
#1 = 0
o6 while [#1 LT 6]
  #1 = [#1 + 1]
  o7 if [#1 EQ 2]
    o6 continue
  o7 endif
  o8 if [#1 EQ 5]
    o6 break
  o8 endif
  (DEBUG,w #1)
o6 endwhile
#2 = 0
o9 while [#2 LT 2]
  #2 = [#2 + 1]
  #3 = 0
  o10 while [#3 LT 2]
    #3 = [#3 + 1]
    (DEBUG,nest #2 #3)
  o10 endwhile
o9 endwhile
M2
"""


def test_flow():
    assert messages(FLOW) == [
        "if", "elseif2", "else3", "r", "r",
        "do 1.000000", "do 2.000000", "do 3.000000",
        "w 1.000000", "w 3.000000", "w 4.000000",
        "nest 1.000000 1.000000", "nest 1.000000 2.000000", "nest 2.000000 1.000000",
        "nest 2.000000 2.000000"]


@needs_rs274
def test_flow_matches_rs274(tmp_path):
    theirs, _, out = rs274(tmp_path, FLOW)
    assert theirs == messages(FLOW), out


SPIRAL = """#<r> = 10
o<ring> sub
  #<n> = 0
  o1 while [#<n> LT #1]
    G1 X[#<_r> * COS[#<n> * 30]] Y[#<_r> * SIN[#<n> * 30]] Z-[#<n> / 10]
    #<n> = [#<n> + 1]
  o1 endwhile
  o<ring> return [#<n>]
o<ring> endsub
#<_r> = 5
G1 F100
o<ring> call [12]
o2 repeat [3]
  #<_r> = [#<_r> + 1]
  o<ring> call [6]
o2 endrepeat
o3 if [#<_value> GT 3]
  G0 Z10
o3 endif
o<later> call [2]
M2
o<later> sub
  G1 X#1 Y-#1
o<later> endsub
"""


def test_motion_from_subroutines_and_loops(tmp_path):
    p = tmp_path / "spiral.ngc"
    p.write_text(SPIRAL)
    blocks, _, errors = run("", path=p)
    assert not errors, errors
    ends = [b.end.G for b in blocks]
    assert len(ends) == 12 + 3 * 6 + 2
    assert ends[0] == pytest.approx((5.0, 0.0, 0.0))
    assert ends[-1] == pytest.approx((2.0, -2.0, 10.0))


@needs_rs274
def test_motion_matches_rs274(tmp_path):
    """End points of every move (rs274 also emits the zero-length ones: dropped)."""
    p = tmp_path / "spiral.ngc"
    p.write_text(SPIRAL)
    blocks, _, errors = run("", path=p)
    _, theirs, out = rs274(tmp_path, SPIRAL, "spiral.ngc")
    uniq = [m for k, m in enumerate(theirs) if k == 0 or m != theirs[k - 1]]
    uniq = [m for m in uniq if m != (0.0, 0.0, 0.0)]
    ours = [b.end.G for b in blocks]
    assert len(ours) == len(uniq), out
    for a, b in zip(ours, uniq):
        assert a == pytest.approx(b, abs=1e-4)


def test_subroutine_files_on_the_path(tmp_path):
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "square.ngc").write_text("o<square> sub\nG1 X#1\nG1 Y#1\no<square> endsub\nM2\n")
    (tmp_path / "beside.ngc").write_text("%\no<beside> sub\n(DEBUG,beside #1)\n"
                                         "o<beside> endsub\n%\n")
    prog = tmp_path / "main.ngc"
    prog.write_text("G1 F60\no<square> call [3]\no<beside> call [1]\n")
    s = GcodeSettings(start_G=(0, 0, 0), work_offsets={}, subroutine_path=(str(lib),))
    blocks, msgs, errors = run("", path=prog, settings=s)
    assert not errors
    assert [b.end.G for b in blocks] == [(3.0, 0.0, 0.0), (3.0, 3.0, 0.0)]
    assert msgs == [("DEBUG", "beside 1.000000")]
    err = run("", path=prog)[2][0]            # without the path
    assert "unknown subroutine o<square>" in err.message and "square.ngc" in err.message


def test_error_inside_a_subroutine_file_names_that_file(tmp_path):
    (tmp_path / "bad.ngc").write_text("o<bad> sub\n#1 = [1/0]\no<bad> endsub\n")
    prog = tmp_path / "main.ngc"
    prog.write_text("o<bad> call\n")
    err = run("", path=prog)[2][0]
    assert err.file.endswith("bad.ngc") and (err.line, err.column) == (2, 8)


@pytest.mark.parametrize("text, line, fragment", [
    ("o100 sub\nG1 X1\n", 1, "o100 sub without o100 endsub"),
    ("o1 endif\n", 1, "o1 endif without a matching o1 if"),
    ("o1 while [0]\no2 endwhile\no1 endwhile\n", 2, "innermost open block is o1 while"),
    ("o1 else\n", 1, "without a matching o1 if"),
    ("o1 return\n", 1, "outside a subroutine"),
    ("o1 break\n", 1, "outside a loop"),
    ("o1 if [1]\no2 break\no1 endif\n", 2, "o2 break outside a loop"),
    ("o<nosuch> call\n", 1, "unknown subroutine o<nosuch>"),
    ("o1 sub\no1 call\no1 endsub\no1 call\n", 2, "too many subroutine levels"),
    ("o1 sub\no1 endsub\no1 call " + "[1] " * 31 + "\n", 3, "too many subroutine parameters"),
    ("o1 if [1]\no1 else\no1 else\no1 endif\n", 3, "o1 else after o1 else"),
    ("o1 foo\n", 1, "unknown control command in o-word: 'foo'"),
    ("G1 X1 o1 sub\n", 1, "O-word must begin its line"),
])
def test_structure_errors(text, line, fragment):
    err = error_of(text)
    assert err.line == line and fragment in err.message, err


def test_o100_sub_is_no_longer_a_number_format_error():
    blocks, msgs, errors = run("o100 sub\nG1 X1 F10\no100 endsub\no100 call\n")
    assert not errors and len(blocks) == 1


def test_loop_limit(monkeypatch):
    monkeypatch.setattr(flow, "MAX_LOOP_ITERATIONS", 50)
    err = error_of("o1 while [1]\n#1 = [#1 + 1]\no1 endwhile\n")
    assert err.line == 1 and "iteration limit" in err.message


def test_streamed_file_with_a_loop_heavy_subroutine_keeps_only_the_subroutine():
    """Flat memory: the main program is streamed; the executor keeps the subroutine's lines
    (and the blocks of the current piece), not the file."""
    def lines():
        yield "o<zig> sub\n"
        yield "o1 repeat [3]\nG1 X#1 Y[#1 * 2] F600\nG1 X0\no1 endrepeat\n"
        yield "o<zig> endsub\n"
        for k in range(20000):
            yield f"o<zig> call [{k % 7 + 1}]\n" if k % 50 == 0 else f"G1 X{k % 11} Y{k % 13}\n"

    n = sum(1 for _ in iter_blocks(lines(), ORIGIN, "zig.ngc"))
    assert n > 20000


def test_cli_subroutine_path(tmp_path):
    """``tiarapost parse --subroutine-path A:B --subroutine-path C``; messages on stderr."""
    import os
    import subprocess
    import sys

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (b / "probe.ngc").write_text("o<probe> sub\n(DEBUG,probe #1)\nG1 X#1 F60\no<probe> endsub\n")
    prog = tmp_path / "p.ngc"
    prog.write_text("o<probe> call [4]\nM2\n")
    cmd = [sys.executable, "-m", "tiarapost", "parse", str(prog), "--summary"]
    r = subprocess.run(cmd + ["--subroutine-path", f"{a}{os.pathsep}{b}"], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "p.ngc" not in r.stderr and "probe.ngc:2: DEBUG: probe 4.000000" in r.stderr
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 1 and "unknown subroutine o<probe>" in r.stderr
    r = subprocess.run(cmd + ["--subroutine-path", str(tmp_path / "none")], capture_output=True,
                       text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 2 and "not a directory" in r.stderr


def test_else_if_with_a_blank_is_elseif():
    """LinuxCNC drops the blanks of a line: ``o1 else if`` is ``o1 elseif`` (shipped macros)."""
    assert messages("o1 if [0]\no1 else if [1]\n(DEBUG,e)\no1 endif\n") == ["e"]


def test_a_loop_is_left_after_an_iteration_with_an_error():
    """A refused line in a loop that waits for it (probing) must not spin to the limit."""
    blocks, msgs, errors = run("#1 = 1\no1 while [#1 NE 0]\nG38.2 Z-1 F10\no1 endwhile\n"
                               "(DEBUG,after)\n")
    assert len(errors) == 1 and errors[0].line == 3 and msgs == [("DEBUG", "after")]


# -- forward calls, redefinitions (rs274's rules) ------------------------------------------------

def _forward_program(gap: int = 150) -> str:
    """A call before the definition, ``gap`` lines of moves between them (more than a piece
    of iter_blocks), the subroutine after M2 (where rs274 wants it), and a call inside an
    ``if`` of a second subroutine defined further still."""
    moves = "".join(f"G1 X{k % 7} Y{k % 5}\n" for k in range(gap))
    return ("G21 F100\no<later> call [3]\nG1 Y#<_value>\no1 if [1]\n  o200 call [2]\no1 endif\n"
            + moves + "M2\no<later> sub\n  G1 X#1\n  o<later> return [7]\no<later> endsub\n"
            + moves.replace("G1", "(pad)") + "o200 sub\nG1 Z#1\no200 endsub\n")


def _ends(blocks):
    return [tuple(round(v, 6) for v in b.end.G) for b in blocks]


def test_forward_call_with_and_without_a_file(tmp_path):
    """rs274 searches further on in the program for a subroutine called before its
    definition; so does tiarapost, for a file, a text and a stream (the lines read ahead are
    then run in their turn)."""
    text = _forward_program()
    path = tmp_path / "fwd.ngc"
    path.write_text(text)
    from_file, _, errors = run(text, path=path)
    assert not errors, errors
    from_text, _, errors = run(text)
    assert not errors, errors
    streamed = list(iter_blocks(text.splitlines(), ORIGIN))
    assert _ends(from_file) == _ends(from_text) == _ends(streamed)
    assert _ends(from_text)[:3] == [(3, 0, 0), (3, 7, 0), (3, 7, 2)]
    assert len(streamed) == 3 + 150


@needs_rs274
def test_forward_call_matches_rs274(tmp_path):
    text = _forward_program(20)
    _, moves, err = rs274(tmp_path, text)
    assert "rror" not in err and "illegal" not in err
    blocks, _, errors = run(text)
    assert not errors, errors
    assert [tuple(round(v, 4) for v in b.end.G) for b in blocks] == moves


RS274_SUB_ERRORS = [
    # the definition of a subroutine found ahead by an earlier call is reached
    ("G21 F100\no<s> call [3]\no<s> sub\nG1 X#1\no<s> endsub\nM2\n", 3,
     "found in illegal location"),
    # a second definition
    ("G21 F100\no<s> sub\nG1 X#1\no<s> endsub\no<s> sub\nG1 Y#1\no<s> endsub\nM2\n", 5,
     "redefining sub: o<s> already defined"),
]


@pytest.mark.parametrize("text,line,fragment", RS274_SUB_ERRORS)
def test_subroutine_definition_errors(text, line, fragment, tmp_path):
    path = tmp_path / "p.ngc"
    path.write_text(text)
    for errors in (run(text)[2], run(text, path=path)[2]):
        assert errors and errors[0].line == line and fragment in errors[0].message, errors


@needs_rs274
@pytest.mark.parametrize("text,line,fragment", RS274_SUB_ERRORS)
def test_rs274_rejects_the_same_definitions(text, line, fragment, tmp_path):
    _, _, err = rs274(tmp_path, text)
    assert f"line:{line} " in err and fragment.split(":")[0] in err, err
