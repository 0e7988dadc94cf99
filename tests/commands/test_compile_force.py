"""Issue 15 item 5: what `compile --force` writes and promises."""
import json


from tiarapost.cli import main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_force_help_does_not_promise_simulator_runs(capsys):
    try:
        main(["compile", "--help"])
    except SystemExit:
        pass
    out = capsys.readouterr().out
    assert "simulator runs" not in out and "inspection" in " ".join(out.split())


def test_forced_stream_is_marked_infeasible_in_its_metadata(capsys, tmp_path):
    prog = tmp_path / "far.ngc"
    prog.write_text("G90 G21\nG1 X0 Y0 Z2800 F3000\nM2\n")
    out = tmp_path / "far.mcap"
    code, doc, err = run(capsys, "compile", prog, "-o", out, "--force", "--interpolation",
                         "joint", "--json")
    doc = json.loads(doc)
    assert code == 0 and doc["forced"] is True and doc["feasible"] is False
    assert doc["infeasible"]["first_line"] == 2 and "np.float64" not in json.dumps(doc)
    code, info, _ = run(capsys, "info", out, "--json")
    summary = json.loads(info)["summary"]
    assert summary["forced"] is True and summary["feasible"] is False
    msg = summary["infeasible"]["message"]
    assert "--force" in msg and "not for the machine" in msg and "line 2" in msg
    code, _, err = run(capsys, "compile", prog, "-o", out, "--force", "--interpolation", "joint")
    assert "for inspection" in err and "verify and play refuse it" in err


def test_verify_and_play_refuse_a_forced_stream_inside_the_strokes(capsys, tmp_path):
    """Issue 15 item 5: the 45° tilt breaks only the Cardan pivot limit, never a stroke."""
    prog = tmp_path / "tilt.ngc"
    prog.write_text("G90 G21\nG0 X0 Y0 Z2150 A0 B0\nG1 B45 F3000\nM2\n")
    out = tmp_path / "tilt.mcap"
    code, _, _ = run(capsys, "compile", prog, "-o", out, "--force", "--interpolation", "joint")
    assert code == 0 and out.exists()
    code, vout, verr = run(capsys, "verify", out)
    assert code == 1 and "--force" in vout + verr and "not for the machine" in vout + verr
    assert "first at line" in vout + verr      # the compiler's message: which violation
    code, pout, perr = run(capsys, "play", out)
    assert code == 1 and "not for the machine" in pout + perr
