"""Issue 13 items 7–10 (program and argument side): outputs, resources, no traceback."""
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from tiarapost.cli import main
from tiarapost.errors import ProgramError, echo_line

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
NINES = "9" * 400


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def _temps(d):
    return [p for p in os.listdir(d) if p.endswith(".tmp")]


@pytest.fixture
def no_work(monkeypatch):
    """Any attempt to load the machine (the start of the work) fails the test."""
    import tiarapost.commands.compile as c
    import tiarapost.commands.workspace as w

    def boom(*a, **k):
        raise AssertionError("the work started before the output was checked")
    monkeypatch.setattr(c, "load_machine", boom)
    monkeypatch.setattr(w, "load_machine", boom)


# -- item 8: outputs only to regular files, checked before the work -------------------------
def test_compile_refuses_bad_outputs_before_work(capsys, tmp_path, no_work):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    prog = EXAMPLES / "rectangle_blended.ngc"
    for out in (tmp_path / "nope" / "x.mcap", fifo, tmp_path, "/dev/null"):
        t0 = time.perf_counter()
        code, _, err = run(capsys, "compile", prog, "-o", out)
        assert code == 2 and "cannot write stream" in err
        assert time.perf_counter() - t0 < 1.0
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert not _temps(tmp_path)


def test_workspace_plot_checked_before_computing(capsys, tmp_path, no_work):
    code, _, err = run(capsys, "workspace", "--plot", tmp_path / "nope" / "x.png")
    assert code == 2 and "does not exist" in err


def test_compile_output_honours_umask(capsys, tmp_path):
    old = os.umask(0o077)
    try:
        code, _, err = run(capsys, "compile", EXAMPLES / "repeatability_xb.ngc", "-o",
                           tmp_path / "o.mcap", "--interpolation", "joint")
    finally:
        os.umask(old)
    assert code == 0, err
    assert stat.S_IMODE((tmp_path / "o.mcap").stat().st_mode) == 0o600


def _long_program(tmp_path):
    prog = tmp_path / "long.ngc"
    prog.write_text("G90 G21\nG1 X10 F600\nG4 P100000000\nM2\n")
    return prog


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_compile_leaves_nothing(tmp_path, sig, code):
    """Item 10 (temp file on SIGTERM) and item 7 (Ctrl-C responsive on a dwell of years)."""
    out = tmp_path / "o.mcap"
    p = subprocess.Popen([sys.executable, "-m", "tiarapost.cli", "compile",
                          str(_long_program(tmp_path)), "-o", str(out), "--max-duration", "inf"],
                         stderr=subprocess.PIPE, start_new_session=True,
                         cwd=tmp_path)   # the installed package, not the checkout's source tree
    try:
        deadline = time.monotonic() + 60
        while not _temps(tmp_path) and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert _temps(tmp_path), "the compile never started writing"
        time.sleep(0.5)
        t0 = time.monotonic()
        p.send_signal(sig)
        assert p.wait(timeout=10) == code
        assert time.monotonic() - t0 < 2.0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert not _temps(tmp_path) and not out.exists()
    assert b"Traceback" not in p.stderr.read()


# -- item 7: limits checked before the work -----------------------------------------------------
def test_duration_limit_before_work(capsys, tmp_path):
    t0 = time.perf_counter()
    code, _, err = run(capsys, "compile", _long_program(tmp_path), "-o", tmp_path / "o.mcap")
    assert code == 2 and "line 3" in err and "--max-duration" in err and "GB" in err
    assert time.perf_counter() - t0 < 3.0 and not (tmp_path / "o.mcap").exists()


def test_absurd_feed_is_clamped_not_exploding(capsys, tmp_path):
    prog = tmp_path / "f.ngc"
    prog.write_text("G90 G21\nG1 X10 F999999999\nM2\n")
    t0 = time.perf_counter()
    code, doc, err = run(capsys, "compile", prog, "-o", tmp_path / "o.mcap", "--json")
    assert code == 0, err
    assert json.loads(doc)["samples"] < 10000 and time.perf_counter() - t0 < 10


# -- item 9: numbers out of range, float arguments ------------------------------------------------
@pytest.mark.parametrize("line, col", [(f"G1 A{NINES} F100", 4), (f"G2 X10 R{NINES} F100", 8),
                                       (f"G2 X10 I{NINES} F100", 8), (f"G4 P{NINES}", 4),
                                       ("G1 X10 F1" + "0" * 30, 8)])
def test_huge_numbers_are_program_errors(capsys, tmp_path, line, col):
    prog = tmp_path / "p.ngc"
    prog.write_text(f"G90 G21\n{line}\nM2\n")
    for cmd in (["parse"], ["compile", "-o", tmp_path / "o.mcap"]):
        code, _, err = run(capsys, cmd[0], prog, *cmd[1:])
        assert code == 1 and f"p.ngc:2:{col}: error: number out of range" in err


@pytest.mark.parametrize("args", [["--start", "nan", "0", "1990"], ["--start", "1e200", "0", "0"],
                                  ["--chordal-tolerance", "inf"],
                                  ["--path-tolerance", "nan"], ["--path-tolerance", "inf"],
                                  ["--max-duration", "nan"], ["--max-duration", "-1"]])
def test_float_arguments_checked(capsys, tmp_path, args):
    code, _, err = run(capsys, "compile", EXAMPLES / "circle.ngc", "-o", tmp_path / "o.mcap",
                       *args)
    assert code == 2 and args[0] in err


# -- item 10 (program side) ------------------------------------------------------------------------
@pytest.mark.parametrize("text", ["", "(only a comment)\n; and another\n", "G4 P1\nM2\n"])
def test_program_without_motion_refused(capsys, tmp_path, text):
    prog = tmp_path / "e.ngc"
    prog.write_text(text)
    code, _, err = run(capsys, "compile", prog, "-o", tmp_path / "e.mcap")
    assert code == 1 and "nothing written" in err and not (tmp_path / "e.mcap").exists()


def test_directory_as_program(capsys, tmp_path):
    code, _, err = run(capsys, "parse", tmp_path)
    assert code == 2 and "is a directory" in err and ":0:0" not in err


def test_a_missing_program_is_named_without_a_position(capsys, tmp_path):
    code, _, err = run(capsys, "compile", tmp_path / "none.ngc", "-o", tmp_path / "o.mcap")
    assert code == 2 and f"{tmp_path / 'none.ngc'}: error: cannot read: no such file" in err
    assert ":0:0" not in err


def test_byte_order_mark_accepted(capsys, tmp_path):
    prog = tmp_path / "bom.ngc"
    prog.write_bytes(b"\xef\xbb\xbfG90 G21\nG1 X10 F600\nM2\n")
    assert run(capsys, "parse", prog)[0] == 0
    prog.write_bytes(b"\xef\xbb\xbfG1 X10 Q5\n")
    code, _, err = run(capsys, "parse", prog)
    assert code == 1 and "bom.ngc:1:8:" in err


def test_echoed_line_sanitised_and_cut(capsys, tmp_path):
    prog = tmp_path / "esc.ngc"
    prog.write_bytes(b"G1 X1 (\x1b[31m red) Q5\n" + b"G1 " + b"X1 " * 300_000 + b"Q5\n")
    code, _, err = run(capsys, "parse", prog)
    assert code == 1 and "\x1b" not in err and "\\x1b" in err
    assert max(len(line) for line in err.splitlines()) < 200


def test_echo_window_keeps_caret_on_the_error():
    text = "G1 " + "X1 " * 5000 + "Q5"
    col = text.index("Q5") + 1
    shown, at = echo_line(text, col)
    assert shown[at:at + 2] == "Q5" and len(shown) <= 122 and shown.startswith("…")
    shown, at = echo_line("G1\tX1\x07 Q5", 8)
    assert shown == "G1 X1\\x07 Q5" and shown[at:at + 2] == "Q5"
    assert "\x1b" not in str(ProgramError("f\x1b", 1, 1, "m\x1b", "a\x1bb"))


# -- fuzzing: never a traceback, exit codes 0/1/2 --------------------------------------------------
_TOKENS = st.sampled_from(["G0", "G1", "G2", "G3", "G4", "G90", "G91", "G20", "G21", "G17",
                           "G64", "G61", "M2", "M3", "X", "Y", "Z", "A", "B", "I", "J", "R",
                           "P", "F", "(", ")", ";", "%", "/", " ", "\t", "\n", "\r", "\x00",
                           "\x1b[2J", "\ufeff", "nan", "inf", "-", ".", "1e5", "\xff"])
_NUMBERS = st.one_of(st.integers(-10**12, 10**12).map(str), st.just(NINES),
                     st.floats(allow_nan=False, allow_infinity=False).map(lambda v: f"{v:f}"))


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(parts=st.lists(st.one_of(_TOKENS, _NUMBERS), max_size=40), raw=st.binary(max_size=30))
def test_fuzz_parse_never_traceback(tmp_path_factory, parts, raw):
    prog = tmp_path_factory.mktemp("fz") / "p.ngc"
    prog.write_bytes("".join(parts).encode("utf-8", "surrogatepass") + raw)
    import io
    import contextlib
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["parse", str(prog)])
    assert code in (0, 1, 2) and "Traceback" not in err.getvalue()


_FLOATS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e999", "-0", "0", "x"]),
                    st.floats().map(repr))


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(opt=st.sampled_from(["--chordal-tolerance", "--start"]), vals=st.lists(_FLOATS, min_size=1,
                                                                              max_size=6))
def test_fuzz_float_arguments(opt, vals):
    import io
    import contextlib
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(["parse", str(EXAMPLES / "circle.ngc"), opt, *vals])
        except SystemExit as exc:     # argparse: a value that is not a float at all
            code = exc.code
    assert code in (0, 1, 2) and "Traceback" not in err.getvalue()
