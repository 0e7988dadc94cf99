"""LinuxCNC conformance (issue 11 acceptance): tiarapost vs LinuxCNC's ``rs274`` on every shipped
program (Debian ``linuxcnc-uspace``: /usr/share/linuxcnc/ncfiles, /usr/share/doc/linuxcnc/examples)
and on tiarapost's own programs (examples/, tests/gcode/ngc).

Prints: files; mill programs rs274 runs to the end (the rest excluded, with the reason, grouped);
of those, how many tiarapost accepts, of all and of those that use no feature the issue itself
requires refused (the >= 90 % target, ``ISSUE_REFUSED``), how many of the accepted match rs274
move for move (end points at rs274's print precision, tool axis, feed; see
tests/gcode/rs274_oracle.py) and how many differ, and the rejected ones grouped by message.

    python benchmarks/ngc_corpus.py [--list] [--markdown]
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import io
import os
import re
import subprocess
import sys
import time
import traceback

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests",
                                "gcode"))
import rs274_oracle as oracle  # noqa: E402

ACCEPT_TARGET = 0.90
ISSUE_REFUSED = re.compile(r"non-zero C word refused|\bG33(?:\.1)? refused|\bG76 refused|"
                           r"\bG[78] refused|\bG38\.[2-5] refused")
"""The refusals issue 11 itself requires (a C word ≠ 0, lathe mode G7/G8, G33/G33.1/G76
threading, probing G38.x). The >= 90 % target counts the mill programs that use none of them
(docs/gcode.md, "Figures"); a file rejected with one of them uses such a feature."""


def _short(path: str) -> str:
    for root in oracle.SHIPPED_ROOTS:
        if path.startswith(root):
            return os.path.relpath(path, os.path.dirname(root))
    return os.path.relpath(path, os.path.dirname(oracle.EXAMPLES))


def _reason_key(error: str) -> str:
    """The message without file:line:col, source echo, numbers and quoted names."""
    msg = error.split(": ", 1)[1] if ": " in error else error
    msg = re.sub(r"\s+\[.*\]$", "", msg)
    msg = re.sub(r"'[^']*'|\"[^\"]*\"", "'…'", msg)
    msg = re.sub(r"(?<![A-Za-z\d.])[-+]?\d+(\.\d+)?", "N", msg)   # keep G41, M70, L20
    return msg[:110]


def evaluate(path: str) -> dict:
    """One file: rs274's run, the exclusion reason, tiarapost's result and the comparison."""
    run = oracle.run_file(path)
    row = {"path": path, "moves": len(run.moves), "excluded": None, "status": None,
           "detail": ""}
    shipped = path.startswith(oracle.SHIPPED_ROOTS)
    if shipped:
        row["excluded"] = oracle.excluded(path, run)
    elif not run.ran_to_end:
        row["excluded"] = f"rs274 stops: {run.error}"
    if row["excluded"]:
        return row
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # (DEBUG,…) (MSG,…) notes
            ours = oracle.run_ours(path)
    except Exception as exc:  # noqa: BLE001 - a traceback is a finding, not the end of the run
        row["status"], row["detail"] = "crash", (f"{type(exc).__name__}: {exc} at "
                                                 f"{traceback.extract_tb(exc.__traceback__)[-1].filename.split('/')[-1]}:"
                                                 f"{traceback.extract_tb(exc.__traceback__)[-1].lineno}")
        return row
    if ours.blocks is None:
        row["status"] = "rejected (unsupported)" if ours.unsupported else "rejected (other)"
        row["detail"] = ours.error
        return row
    res = oracle.compare(run, ours.blocks, ours.chordal_tolerance_mm, controlled=True)
    row["matched_moves"] = res.matched
    row["max_err_mm"] = res.max_err_mm
    if res.ok:
        row["status"] = "matched"
        if run.stopped_at:
            row["detail"] = f"compared up to rs274's first {run.stopped_at}"
    elif oracle.by_design(path):
        row["status"] = "differs by design"
        row["detail"] = (f"{oracle.by_design(path)}; {res.n_mismatched} moves differ, first: "
                         f"{res.mismatches[0]}")
    else:
        row["status"] = "mismatched"
        row["detail"] = f"{res.n_mismatched} moves differ; first: {res.mismatches[0]}"
    return row


def commit_of_checkout() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, text=True,
                             capture_output=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no",
                                "tiarapost", "grammars"], cwd=os.path.join(here, ".."),
                               text=True, capture_output=True).stdout.strip()
        return sha + (" + uncommitted changes in tiarapost/" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "?"


def report(rows: list[dict], title: str, listing: bool) -> float | None:
    n = len(rows)
    corpus = [r for r in rows if not r["excluded"]]
    by = collections.Counter(r["status"] for r in corpus)
    accepted = by["matched"] + by["mismatched"] + by["differs by design"]
    refused = [r for r in corpus if r["status"] == "rejected (unsupported)"
               and ISSUE_REFUSED.search(r["detail"])]
    eligible = len(corpus) - len(refused)
    share = accepted / eligible if eligible else None
    print(f"\n## {title}\n")
    print("| | files |\n|---|---|")
    print(f"| files | {n} |")
    print(f"| rs274 runs to the end (mill programs) | {len(corpus)} |")
    print(f"| … using a feature the issue requires refused (C ≠ 0, G7/G8, G33/G33.1/G76, "
          f"G38.x), rejected naming it | {len(refused)} |")
    pct_all = f" ({100 * accepted / len(corpus):.0f} % of all)" if corpus else ""
    print(f"| tiarapost accepts | {accepted}{pct_all} |")
    if share is not None:
        print(f"| … of the {eligible} that use no refused feature (the target) | {accepted} "
              f"({100 * share:.0f} %) |")
    print(f"| … and matches rs274 on every move | {by['matched']} "
          f"({sum(r.get('matched_moves', 0) for r in corpus if r['status'] == 'matched')} moves) |")
    print(f"| … and differs | {by['mismatched']} |")
    print(f"| … and differs by design | {by['differs by design']} |")
    print(f"| rejected, naming an unsupported feature | {by['rejected (unsupported)']} |")
    print(f"| rejected, other message | {by['rejected (other)']} |")
    print(f"| traceback (a bug) | {by['crash']} |")
    groups = collections.defaultdict(list)
    for r in corpus:
        if r["status"] not in ("matched",):
            key = r["detail"] if r["status"] == "crash" else _reason_key(r["detail"])
            if r["status"] in ("mismatched", "differs by design"):
                key = "differs from rs274"
            groups[(r["status"], key)].append(r)
    if groups:
        print("\n| not accepted / not matching | files | example |\n|---|---|---|")
        for (status, key), rs in sorted(groups.items(), key=lambda kv: -len(kv[1])):
            ex = rs[0]
            print(f"| {status}: {key} | {len(rs)} | {_short(ex['path'])}: "
                  f"{ex['detail'][:160]} |")
    if listing:
        print("\n| file | moves | result |\n|---|---|---|")
        for r in rows:
            res = r["excluded"] and f"excluded: {r['excluded'][:90]}" or \
                f"{r['status']}{': ' + r['detail'][:200] if r['detail'] else ''}"
            print(f"| {_short(r['path'])} | {r['moves']} | {res} |")
    excl = collections.Counter(_reason_key(r["excluded"]) if r["excluded"].startswith("rs274")
                               else r["excluded"] for r in rows if r["excluded"])
    if excl:
        print("\n| excluded (not a mill program rs274 runs to the end) | files |\n|---|---|")
        for k, v in excl.most_common():
            print(f"| {k} | {v} |")
    return share


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--list", action="store_true", help="one row per file")
    args = ap.parse_args()
    if oracle.RS274 is None:
        raise SystemExit("rs274 not found: apt-get install linuxcnc-uspace")
    t0 = time.perf_counter()
    shipped, own = oracle.shipped_files(), oracle.own_files()
    oracle.prefetch(shipped + own)
    rows_s = [evaluate(p) for p in shipped]
    rows_o = [evaluate(p) for p in own]
    print(f"# LinuxCNC conformance: tiarapost at {commit_of_checkout()}, rs274 = {oracle.RS274}")
    share = report(rows_s, "LinuxCNC's shipped programs", args.list)
    report(rows_o, "tiarapost's examples and tests/gcode/ngc", True)
    met = share is not None and share >= ACCEPT_TARGET and not any(
        r["status"] in ("mismatched", "crash") for r in rows_s + rows_o)
    print(f"\ntarget (>= {ACCEPT_TARGET:.0%} of the shipped mill programs that use no refused "
          f"feature accepted, every accepted one matching, no traceback): "
          f"{'met' if met else 'NOT met'}  [{time.perf_counter() - t0:.0f} s]")


if __name__ == "__main__":
    main()
