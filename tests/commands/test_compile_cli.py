"""`tiarapost compile` on the bundled examples: exit codes, JSON summary, verify/info/plot."""
import io
import json
from pathlib import Path

import pytest

from tiarapost.cli import main

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("example", ["rectangle_blended.ngc", "rectangle_blended.csv",
                                     "five_axis.ngc", "repeatability_xb.ngc"])
@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_examples_compile_and_verify(capsys, tmp_path, example, mode):
    out = tmp_path / "o.mcap"
    code, doc, err = run(capsys, "compile", EXAMPLES / example, "-o", out,
                         "--interpolation", mode, "--json")
    assert code == 0, err
    d = json.loads(doc)
    assert d["compiled"] and d["samples"] > 0 and d["interpolation"] == mode
    assert set(d["deviation"]) >= {"max_mm", "block", "line"}
    if mode == "cartesian":   # path tolerance, or the program's G64 P corner rounding
        p = {"five_axis.ngc": 0.02}.get(example, 0.0)
        assert d["deviation"]["max_mm"] <= max(1e-3, p)
    assert "blocks" not in d and d["blocks_total"] > 0 and "per_block_max_mm" not in d["deviation"]
    assert d["feasibility"]["feasible"] and d["bytes_per_sample"] > 0
    assert run(capsys, "verify", out)[0] == 0
    code, info, _ = run(capsys, "info", out, "--json")
    assert code == 0 and json.loads(info)["samples"] == d["samples"]


def test_path_tolerance_is_what_g64_without_p_blends_to(capsys, tmp_path):
    """``--path-tolerance`` overrides the machine file's ``[program] path_tolerance``, which is
    G64's tolerance when G64 has no P (it was given to the interpolator only, where only G64 P0
    blocks read it: a program's plain G64 kept its 1 µm corners)."""
    prog = tmp_path / "zigzag.ngc"
    prog.write_text("G21 G90 G64\nG0 X0 Y0 Z2064\nG1 X20 Y0 F3000\nG1 X40 Y20\nG1 X60 Y20\n"
                    "G1 X80 Y0\nM2\n")
    dev = {}
    for tol in (None, 0.2):
        extra = () if tol is None else ("--path-tolerance", tol)
        code, doc, err = run(capsys, "compile", prog, "-o", tmp_path / "o.mcap", *extra, "--json")
        assert code == 0, err
        dev[tol] = json.loads(doc)["deviation"]["max_mm"]
    assert dev[None] <= 1e-3 and 0.05 < dev[0.2] <= 0.2


def test_infeasible_exit_1_nothing_written(capsys, tmp_path):
    prog = tmp_path / "far.ngc"
    prog.write_text("G90 G21\nG1 X0 Y0 Z2800 F3000\nM2\n")
    out = tmp_path / "far.mcap"
    code, doc, _ = run(capsys, "compile", prog, "-o", out, "--json")
    assert code == 1 and not out.exists()
    assert json.loads(doc)["report"]["feasible"] is False
    code, _, err = run(capsys, "compile", prog, "-o", out, "--force", "--interpolation", "joint")
    assert code == 0 and out.exists() and "--force" in err


def test_program_error_exit_1(capsys, tmp_path):
    prog = tmp_path / "bad.ngc"
    prog.write_text("G1 X10 Q5\n")
    code, _, err = run(capsys, "compile", prog, "-o", tmp_path / "x.mcap")
    assert code == 1 and "bad.ngc:1:" in err and "Traceback" not in err


def test_time_bound_reported_and_respected(capsys, tmp_path):
    """The cartesian program is never faster than the toppra (jerk-free) bound on its own path."""
    out = tmp_path / "r.mcap"
    code, doc, _ = run(capsys, "compile", EXAMPLES / "repeatability_xb.ngc", "-o", out,
                       "--time-bound", "--json")
    tb = json.loads(doc)["time_bound"]
    assert code == 0 and tb["lower_bound_s"] > 0
    assert tb["program_time_s"] >= 0.99 * tb["lower_bound_s"]     # toppra grid: ≈1 % slack


def test_json_summary_and_per_block_detail(capsys, tmp_path):
    out, rows = tmp_path / "o.mcap", tmp_path / "blocks.json"
    code, doc, err = run(capsys, "compile", EXAMPLES / "rectangle_blended.ngc", "-o", out,
                         "--json", "--blocks-json", rows)
    assert code == 0, err
    d = json.loads(doc)
    assert "blocks" not in d and isinstance(d["warnings"], list)
    assert set(d["feasibility"]) >= {"feasible", "worst", "blocks_total", "flagged_total"}
    per = json.loads(rows.read_text())
    assert len(per) > 0
    assert {"feed_achieved_mm_s", "deviation_max_mm", "line"} <= set(per[0])
    code, doc, _ = run(capsys, "compile", EXAMPLES / "rectangle_blended.ngc", "-o", out,
                       "--json", "--blocks")
    assert code == 0 and json.loads(doc)["blocks"] == per


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_follows_the_blocks_and_ends_at_100():
    from tiarapost.blocks import Block, Pose
    from tiarapost.commands.compile import Progress

    blocks = [Block(index=i, line=i + 1, column=1, kind="linear",
                    start=Pose((0.0, 0.0, 2100.0 + i), (0.0, 0.0, 1.0)),
                    end=Pose((0.0, 0.0, 2101.0 + i), (0.0, 0.0, 1.0)), feed_mm_s=10.0)
              for i in range(10)]
    tty = _Tty()
    p = Progress(blocks, 1000, stream=tty)
    fr = []
    for k, b in [(100, 0), (5000, 3), (20000, 5), (90000, 9), (95000, 9)]:
        p(k, b)          # far past the projected 1000 samples: still below 100 %
        fr.append(p.frac)
        p.last = -1.0    # draw every call
    assert fr == sorted(fr) and fr[-1] < 1.0 and fr[1] == pytest.approx(0.3)
    assert "100.0%" not in tty.getvalue()
    p.close(95000)
    assert "100.0%" in tty.getvalue() and tty.getvalue().endswith("\n")
    quiet = _Tty()
    q = Progress(blocks, 1000, quiet=True, stream=quiet)
    q(10, 1)
    q.close(10)
    assert quiet.getvalue() == ""
    pipe = io.StringIO()         # not a terminal: silent
    r = Progress(blocks, 1000, stream=pipe)
    r(10, 1)
    r.close(10)
    assert pipe.getvalue() == ""


def test_size_warning_before_the_work(capsys, tmp_path, monkeypatch):
    import tiarapost.commands.compile as cc

    monkeypatch.setattr(cc, "SIZE_WARNING_BYTES", 1.0)
    code, _, err = run(capsys, "compile", EXAMPLES / "rectangle_blended.ngc", "-o",
                       tmp_path / "o.mcap", "--quiet")
    assert code == 0 and "warning: the stream will be at least" in err


_CAPPED = r"""
import resource, sys
from tiarapost.cli import main
import tiarapost.check, tiarapost.compiler, tiarapost.stream, tiarapost.interp   # noqa: F401
with open("/proc/self/status") as fh:
    vm = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
cap = vm + int(sys.argv[2]) * 2**20            # address space now + the allowance
resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
prog = sys.argv[1]
for argv in (["check", prog, "--json"],
             ["compile", prog, "-o", "o.mcap", "--interpolation", "cartesian", "--json",
              "--quiet"],
             ["verify", "o.mcap", "--json"]):
    code = main(argv)
    print("EXIT", argv[0], code, file=sys.stderr)
    if code:
        sys.exit(code)
"""


def test_long_program_streams_through_check_compile_verify_under_a_memory_cap(tmp_path):
    """40,000 short G1 blocks (1.3 M samples) through check → compile → verify with the
    address space capped at 350 MB above the interpreter's after its imports: before the
    check kept per-block objects and every pose (≈ 10 KB a block at its peak: 400 MB here)."""
    import subprocess
    import sys

    n = 40_000
    lines = ["G21 G90 G94 G64", "G0 X-100 Y-100 Z2150", "G1 F6000"]
    x = -100.0
    for i in range(n):
        x += 0.5 if (i // 400) % 2 == 0 else -0.5
        lines.append(f"X{x:.1f} Y{-100 + (i // 400) * 0.5:.1f}")
    prog = tmp_path / "long.ngc"
    prog.write_text("\n".join(lines + ["M30", ""]))
    p = subprocess.run([sys.executable, "-c", _CAPPED, str(prog), "350"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "EXIT verify 0" in p.stderr and (tmp_path / "o.mcap").stat().st_size > 0
