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


def _error_text(err: dict, program: str) -> str:
    """One line for an error document: the first error (line:column: message, the file named
    when it is not the program, e.g. a called subroutine's) and how many more, or the
    message's first line."""
    errors = err.get("errors") or []
    if errors:
        e = errors[0]
        where = f"line {e['line']}" + (f":{e['column']}" if e.get("column") else "") \
            if e.get("line") else ""
        f = os.path.basename(e.get("file") or "")
        if f and f != os.path.basename(program):
            where = f"{f} {where}".strip()
        more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
        return f"{where}: {e.get('message')}{more}"
    return (str(err.get("message") or "failed").splitlines() or ["failed"])[0]


def _infeasible_text(report: dict) -> str:
    """``infeasible: k of B blocks (first at line L)`` from a check report's summary."""
    first = next((b for b in report.get("flagged_blocks") or [] if not b.get("feasible")), None)
    at = f" (first at line {first['line']})" if first else ""
    return f"infeasible: {report.get('infeasible_blocks')} of {report.get('blocks_total')} " \
           f"blocks{at}"


def summarize(results: list[BatchResult]) -> dict:
    """The ``batch … --json`` document: a row a program (``error``: one line; ``placement``:
    the work-offset hint of an infeasible program, ``check.placement``)."""
    rows = []
    for r in results:
        doc = r.document or {}
        row = {"program": r.program, "exit_code": r.exit_code, "ok": r.exit_code == 0,
               "output": r.output}
        report = doc.get("report") if doc.get("compiled") is False else doc
        if isinstance(doc.get("error"), dict):
            row["error"] = _error_text(doc["error"], r.program)
        elif isinstance(report, dict) and report.get("feasible") is False:
            row["error"] = _infeasible_text(report)
        for key in ("duration_s", "samples", "feasible", "blocks"):
            if key in doc and not isinstance(doc[key], (list, dict)):
                row[key] = doc[key]
        if doc.get("placement"):
            row["placement"] = doc["placement"]
        if not r.exit_code == 0 and "error" not in row:
            lines = [ln for ln in r.stderr.strip().splitlines() if "note:" not in ln]
            row["error"] = (lines or ["failed"])[-1]
        rows.append(row)
    return {"programs": len(rows), "ok": sum(r["ok"] for r in rows),
            "failed": sum(not r["ok"] for r in rows), "results": rows}


#: the program column of the table is at most this wide (longer names keep their end)
PROGRAM_COLUMN_MAX = 48


def table(doc: dict) -> str:
    """The summary as a text table, one line a program."""
    names = [r["program"] for r in doc["results"]]
    width = min(max([len("program"), *map(len, names)]), PROGRAM_COLUMN_MAX)
    lines = [f"{'program':<{width}} {'exit':>4}  result"]
    for r in doc["results"]:
        if r["ok"]:
            what = (f"{r['output']}" + (f", {r['duration_s']:.3f} s" if "duration_s" in r else "")
                    if r.get("output") else "ok")
        else:
            what = r.get("error") or "failed"
        pl = r.get("placement")
        if pl:
            off = ", ".join(f"{v:g}" for v in pl["offset_mm"])
            fits = "reaches all its poses" if pl["share_after"] >= 1 else \
                f"reaches {pl['share_after']:.0%} of its poses"
            what += f"; a work offset of ({off}) mm {fits} (G54 in a --setup file)"
        name = r["program"]
        if len(name) > width:
            name = "…" + name[-(width - 1):]
        lines.append(f"{name:<{width}} {r['exit_code']:>4}  {what}")
    lines.append(f"{doc['ok']} of {doc['programs']} ok, {doc['failed']} failed")
    return "\n".join(lines)
