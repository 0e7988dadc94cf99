"""Scale of every stage on programs of many short G1 blocks (issue 14).

Generates zig-zag raster programs of N short G1 blocks (plain XYZ, and with slow A/B tilts with
``--tilt``), then runs each stage as its own CLI process and measures, per stage: wall time,
CPU time (user + system, ``os.wait4``: with the compile's worker process) and peak RSS of the
process and its worker together (sampled from /proc every 50 ms; on a shared machine the
CPU time is the comparable one), output bytes, bytes per sample and real-time factor,
and the ratio of each to the previous size (linear: ≈10 per 10×).

    .venv/bin/python benchmarks/scale.py [--blocks 1000 10000 100000] [--tilt]
        [--stages parse check compile-joint compile-cartesian verify-joint verify-cartesian]
        [--dir DIR] [--keep]

1M blocks: ``--blocks 1000000`` (minutes per stage, several GB on disk; not run by the tests).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _treerss import TreeRSS  # noqa: E402

STAGES = ("parse", "check", "compile-joint", "compile-cartesian", "verify-joint",
          "verify-cartesian")
SEG_MM = 2.0            # block length
FEED_MM_MIN = 3000      # 50 mm/s: 40 ms a block
Z_MM = 2150.0


def write_program(path: str, n_blocks: int, tilt: bool) -> None:
    """A raster of ``n_blocks`` G1 chords of SEG_MM over ±150 mm in X, rows 5 mm apart in Y (a
    60-row band repeated), at Z_MM; with ``tilt``, A and B follow slow ±5° sines."""
    k = np.arange(1, n_blocks + 1)
    per_row = int(300 / SEG_MM)
    row, col = divmod(k, per_row)
    x = np.where(row % 2 == 0, col, per_row - col) * SEG_MM - 150.0
    y = (row % 60) * 5.0 - 150.0
    with open(path, "w") as fh:
        fh.write(f"G21 G90 G94 G17 G64\nG0 X-150 Y-150 Z{Z_MM:g}\nG1 F{FEED_MM_MIN}\n")
        if tilt:
            a = 5.0 * np.sin(k / 700.0)
            b = 5.0 * np.cos(k / 900.0) - 5.0
            lines = (f"X{xi:.3f} Y{yi:.3f} A{ai:.4f} B{bi:.4f}\n"
                     for xi, yi, ai, bi in zip(x, y, a, b))
        else:
            lines = (f"X{xi:.3f} Y{yi:.3f}\n" for xi, yi in zip(x, y))
        fh.writelines(lines)
        fh.write("M30\n")


def run_stage(argv: list[str], cwd: str) -> dict:
    """Run one CLI process; wall time, CPU (its own and its waited-for children's: the
    compile's worker), peak RSS (MB) of the process and its children together (sampled, see
    ``_treerss``; at least the process's own ``ru_maxrss``), exit code, its stdout."""
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    tree = TreeRSS(p.pid)
    # read before wait4 so a large output cannot block the child
    out, err = p.stdout.read(), p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    tree_mb = tree.stop()
    p.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime,
            "rss_mb": max(ru.ru_maxrss / 1024.0, tree_mb), "rss_own_mb": ru.ru_maxrss / 1024.0,
            "rc": p.returncode, "stdout": out, "stderr": err[-2000:].decode(errors="replace")}


def _cli() -> list[str]:
    return [sys.executable, "-m", "tiarapost"]


def measure(n: int, tilt: bool, stages, work: str) -> dict:
    prog = os.path.join(work, f"raster_{n}{'_tilt' if tilt else ''}.ngc")
    write_program(prog, n, tilt)
    rows = {}
    dur = {}
    for st in stages:
        if st == "parse":
            argv = _cli() + ["parse", prog]
        elif st == "check":
            argv = _cli() + ["check", prog, "--json"]
        elif st.startswith("compile-"):
            mode = st.split("-", 1)[1]
            argv = _cli() + ["compile", prog, "-o", os.path.join(work, f"{mode}_{n}.mcap"),
                             "--interpolation", mode, "--max-duration", "inf", "--json",
                             "--quiet"]
        else:
            mode = st.split("-", 1)[1]
            path = os.path.join(work, f"{mode}_{n}.mcap")
            if not os.path.exists(path):
                continue
            argv = _cli() + ["verify", path, "--json"]
        r = run_stage(argv, work)
        row = {"wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "rss_mb": r["rss_mb"],
               "rss_own_mb": r["rss_own_mb"], "rc": r["rc"], "stdout_bytes": len(r["stdout"])}
        if r["rc"] != 0:
            row["error"] = r["stderr"]
        if st.startswith("compile-") and r["rc"] == 0:
            try:
                doc = json.loads(r["stdout"])
                row.update(bytes=doc["bytes"], samples=doc["samples"],
                           b_per_sample=doc["bytes"] / max(doc["samples"], 1),
                           duration_s=doc["duration_s"],
                           realtime=doc["duration_s"] / r["wall_s"],
                           realtime_cpu=doc["duration_s"] / max(r["cpu_s"], 1e-9))
                dur[st.split("-", 1)[1]] = doc["duration_s"]
            except (ValueError, KeyError) as exc:
                row["error"] = f"JSON: {exc!r}"
        if st.startswith("verify-"):
            mode = st.split("-", 1)[1]
            row["bytes"] = os.path.getsize(os.path.join(work, f"{mode}_{n}.mcap"))
            if mode in dur:
                row["realtime"] = dur[mode] / r["wall_s"]
                row["realtime_cpu"] = dur[mode] / max(r["cpu_s"], 1e-9)
        rows[st] = row
        print(f"  {n:>8} {st:<18} {row['wall_s']:8.2f} s {row['cpu_s']:8.2f} s CPU "
              f"{row['rss_mb']:8.1f} MB"
              + (f" {row['bytes'] / 1e6:9.1f} MB" if "bytes" in row else "")
              + (f" {row['b_per_sample']:6.1f} B/sample" if "b_per_sample" in row else "")
              + (f" {row['realtime']:7.1f}x rt" if "realtime" in row else "")
              + f"  rc {row['rc']}" + (f"  {row['error'][-300:]}" if "error" in row else ""),
              flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    ap.add_argument("--tilt", action="store_true", help="slow A/B tilts on every block")
    ap.add_argument("--dir", default=None, help="work directory (default: a temp dir)")
    ap.add_argument("--keep", action="store_true", help="keep the programs and streams")
    ap.add_argument("--json", metavar="F", help="also write the results to F")
    args = ap.parse_args()
    work = args.dir or tempfile.mkdtemp(prefix="tiarapost_scale_")
    os.makedirs(work, exist_ok=True)
    results = {}
    try:
        for n in args.blocks:
            results[n] = measure(n, args.tilt, args.stages, work)
            for f in os.listdir(work):      # streams of this size are done with
                if f.endswith(".mcap") and not args.keep:
                    os.remove(os.path.join(work, f))
    finally:
        if not args.keep and args.dir is None:
            shutil.rmtree(work, ignore_errors=True)
    print("\nratios to the previous size (wall, RSS, bytes):")
    sizes = list(results)
    for a, b in zip(sizes, sizes[1:]):
        for st in args.stages:
            ra, rb = results[a].get(st), results[b].get(st)
            if not ra or not rb:
                continue
            parts = [f"wall {rb['wall_s'] / ra['wall_s']:.1f}",
                     f"CPU {rb['cpu_s'] / max(ra['cpu_s'], 1e-9):.1f}",
                     f"RSS {rb['rss_mb'] / ra['rss_mb']:.1f}"]
            if ra.get("bytes") and rb.get("bytes"):
                parts.append(f"bytes {rb['bytes'] / ra['bytes']:.1f}")
            print(f"  {a:>8} -> {b:<8} {st:<18} " + ", ".join(parts))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({str(k): v for k, v in results.items()}, fh, indent=1)


if __name__ == "__main__":
    main()
