"""Batch compile and check: many part programs, one task each, on any executor (issue 17).

Each task runs the ordinary command (``tiarapost compile PROG -o DIR/PROG.mcap --json`` or
``tiarapost check PROG --json``) in the worker, through the same code path as the command
line, and returns its JSON document and exit code; nothing a program does (a syntax error, an
infeasible pose, a crash of one compile) stops the others. Results come back in the order the
programs were given, so the summary table and the files are the same on every executor.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
from dataclasses import dataclass

#: what a program's output stream is called in the output directory
STREAM_SUFFIX = ".mcap"


@dataclass(frozen=True)
class BatchItem:
    """One program of a batch: the command line words after ``tiarapost``."""

    program: str
    argv: tuple


@dataclass(frozen=True)
class BatchResult:
    program: str
    exit_code: int
    document: dict | None
    output: str | None
    stderr: str


def stream_name(program: str, out_dir: str) -> str:
    """``DIR/<program stem>.mcap``."""
    stem = os.path.splitext(os.path.basename(program))[0]
    return os.path.join(out_dir, stem + STREAM_SUFFIX)


def items(command: str, programs, out_dir: str | None, extra: tuple = ()) -> list[BatchItem]:
    """The tasks of ``batch compile`` / ``batch check``. Two programs with the same stem would
    write the same stream: refused by the caller before anything runs (:func:`clashes`)."""
    out = []
    for p in programs:
        argv = [command, os.path.abspath(p), "--json", *extra]
        if command == "compile":
            argv += ["-o", os.path.abspath(stream_name(p, out_dir))]
        out.append(BatchItem(p, tuple(argv)))
    return out


def clashes(programs) -> list[str]:
    """Programs whose streams would have the same name."""
    seen: dict[str, str] = {}
    bad = []
    for p in programs:
        stem = os.path.splitext(os.path.basename(p))[0]
        if stem in seen:
            bad.append(f"{seen[stem]} and {p}")
        seen.setdefault(stem, p)
    return bad


def run_item(item: BatchItem) -> BatchResult:
    """Run one command in this process (a worker) and capture its document."""
    from ..cli import _main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = int(_main(list(item.argv)) or 0)
        except SystemExit as exc:          # argparse: bad usage
            code = int(exc.code or 0)
        except Exception as exc:  # noqa: BLE001 - one program's crash must not end the batch
            code = 1
            print(f"internal error: {type(exc).__name__}: {exc}", file=err)
    text = out.getvalue().strip()
    try:
        doc = json.loads(text) if text else None
    except ValueError:
        doc = None
    output = None
    if item.argv[0] == "compile" and code == 0:
        output = item.argv[item.argv.index("-o") + 1]
    return BatchResult(item.program, code, doc, output, err.getvalue())


def summarize(results: list[BatchResult]) -> dict:
    """The ``batch … --json`` document."""
    rows = []
    for r in results:
        doc = r.document or {}
        row = {"program": r.program, "exit_code": r.exit_code, "ok": r.exit_code == 0,
               "output": r.output}
        if "error" in doc:
            row["error"] = doc["error"].get("message")
        for key in ("duration_s", "samples", "feasible", "blocks"):
            if key in doc and not isinstance(doc[key], (list, dict)):
                row[key] = doc[key]
        if not r.exit_code == 0 and "error" not in row:
            row["error"] = (r.stderr.strip().splitlines() or ["failed"])[-1]
        rows.append(row)
    return {"programs": len(rows), "ok": sum(r["ok"] for r in rows),
            "failed": sum(not r["ok"] for r in rows), "results": rows}


def table(doc: dict) -> str:
    """The summary as a text table."""
    lines = [f"{'program':<40} {'exit':>4}  result"]
    for r in doc["results"]:
        if r["ok"]:
            what = (f"{r['output']}" + (f", {r['duration_s']:.3f} s" if "duration_s" in r else "")
                    if r.get("output") else "ok")
        else:
            what = r.get("error") or "failed"
        lines.append(f"{r['program'][-40:]:<40} {r['exit_code']:>4}  {what}")
    lines.append(f"{doc['ok']} of {doc['programs']} ok, {doc['failed']} failed")
    return "\n".join(lines)
