"""Benchmark: parse + interpret generated 1,000,000-line 5-axis CAM programs.

Two files, as CAM systems write them: modal lines (``X… Y… Z… A… B…``, G1 once) and the same
with an explicit ``G1`` on every line. For each: lines/second of ``tiarapost.gcode.iter_blocks``
(streaming from the file) and of ``parse_program`` (keeps the block list), the same for
``pygcode`` (``Line`` + ``Machine.process_block``) on the same file in the same run (pygcode is
slow: it is timed on a prefix of ``--pygcode-lines`` lines, the rate is per line of that prefix),
their ratio, and with ``--memory`` the peak RSS of fresh processes that stream a 1/10 file and
the full file (equal: memory does not grow with the file) and that keep the block list. Rates
are given in wall and CPU time (the CPU rate is the meaningful one on a shared machine).

    python benchmarks/parse.py [--lines 1000000] [--pygcode-lines 50000] [--memory]

Targets (issue 11): >= 200,000 lines/s (CPU) on both files and >= 10x pygcode on the same
file; streaming memory flat in file length.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time

import numpy as np


TARGET_LINES_S = 200_000
TARGET_RATIO = 10.0


def generate(path: str, n_lines: int, seed: int = 1, explicit_g1: bool = False) -> None:
    """A 5-axis CAM-like program: a preamble, then X Y Z A B lines, F changes now and then;
    ``explicit_g1``: every motion line starts with ``G1``."""
    g1 = "G1 " if explicit_g1 else ""
    rng = np.random.default_rng(seed)
    t = np.arange(n_lines)
    x = 250 * np.sin(t * 2e-3) + rng.normal(0, 0.01, n_lines)
    y = 250 * np.cos(t * 1.3e-3) + rng.normal(0, 0.01, n_lines)
    z = 2150 + 100 * np.sin(t * 7e-4)
    a = 8 * np.sin(t * 3e-4)
    b = 8 * np.cos(t * 5e-4)
    with open(path, "w") as fh:
        fh.write("%\n(generated 5-axis benchmark program)\nG21 G90 G94 G17 G64 P0.01\n"
                 "T1 M6\nS12000 M3\nG0 X0 Y0 Z2100\nG1 F3000\n")
        rows = []
        for i in range(n_lines - 9):
            if i % 1000 == 0:
                rows.append(f"G1 X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.4f} A{a[i]:.4f} B{b[i]:.4f} "
                            f"F{2000 + (i // 1000) % 7 * 300}\n")
            elif i % 997 == 0:
                rows.append(f"(pass {i}) {g1}X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.4f} A{a[i]:.4f} "
                            f"B{b[i]:.4f}\n")
            else:
                rows.append(f"{g1}X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.4f} A{a[i]:.4f} B{b[i]:.4f}\n")
            if len(rows) >= 100000:
                fh.writelines(rows)
                rows = []
        fh.writelines(rows)
        fh.write("M5\nM30\n%\n")


def count_lines(path: str) -> int:
    with open(path, "rb") as fh:
        return sum(chunk.count(b"\n") for chunk in iter(lambda: fh.read(1 << 20), b""))


def run_tiarapost(path: str, settings) -> tuple[float, int]:
    from tiarapost.gcode import iter_blocks

    t0, c0 = time.perf_counter(), time.process_time()
    with open(path, encoding="utf-8") as fh:
        n = sum(1 for _ in iter_blocks(fh, settings, path))
    return time.perf_counter() - t0, time.process_time() - c0, n


def run_pygcode(path: str, max_lines: int) -> tuple[float, int]:
    from pygcode import Line, Machine

    machine = Machine()
    t0, c0 = time.perf_counter(), time.process_time()
    n = 0
    with open(path) as fh:
        for raw in fh:
            line = Line(raw)
            machine.process_block(line.block)
            n += 1
            if n >= max_lines:
                break
    return time.perf_counter() - t0, time.process_time() - c0, n


def peak_rss_mb(path: str, mode: str) -> float:
    """Peak resident set size (MB) of a fresh Python process that parses ``path`` with
    ``mode`` = ``"stream"`` (iter_blocks, blocks dropped) or ``"keep"`` (parse_program)."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, __file__, "--child", mode, path], check=True,
                         capture_output=True, text=True).stdout
    return float(out.strip().splitlines()[-1])


def _child(mode: str, path: str) -> None:
    from tiarapost.gcode import GcodeSettings, iter_blocks, parse_program

    if mode == "stream":
        with open(path, encoding="utf-8") as fh:
            for _ in iter_blocks(fh, GcodeSettings(), path):
                pass
    else:
        parse_program(path, GcodeSettings())
    # VmHWM, not getrusage's ru_maxrss: the latter survives exec and would report the parent's
    with open("/proc/self/status") as fh:
        hwm_kb = next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:"))
    print(hwm_kb / 1024.0)


def run_parse_program(path: str, settings) -> tuple[float, float, int]:
    from tiarapost.gcode import parse_program

    t0, c0 = time.perf_counter(), time.process_time()
    n = len(parse_program(path, settings).blocks)
    return time.perf_counter() - t0, time.process_time() - c0, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--pygcode-lines", type=int, default=50_000)
    ap.add_argument("--memory", action="store_true", help="also measure peak memory")
    ap.add_argument("--child", nargs=2, metavar=("MODE", "PATH"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(*args.child)
        return
    from tiarapost.gcode import GcodeSettings
    from tiarapost.machine import load_machine_config

    settings = GcodeSettings.from_machine(load_machine_config())
    met = True
    with tempfile.TemporaryDirectory() as tmp:
        for explicit in (False, True):
            label = "G1 on every line" if explicit else "modal lines (G1 once)"
            path = os.path.join(tmp, f"bench5axis_{int(explicit)}.ngc")
            generate(path, args.lines, explicit_g1=explicit)
            n_lines = count_lines(path)
            print(f"\n== {label}: {n_lines} lines, {os.path.getsize(path) / 1e6:.1f} MB")
            dt, cpu, n_blocks = run_tiarapost(path, settings)
            ours = n_lines / cpu
            print(f"tiarapost.gcode iter_blocks (streaming): {n_blocks} blocks; {n_lines / dt:,.0f} "
                  f"lines/s wall ({dt:.2f} s), {ours:,.0f} lines/s CPU ({cpu:.2f} s)")
            kdt, kcpu, _ = run_parse_program(path, settings)
            kept = n_lines / kcpu
            print(f"tiarapost.gcode parse_program (block list kept): {n_lines / kdt:,.0f} lines/s "
                  f"wall ({kdt:.2f} s), {kept:,.0f} lines/s CPU ({kcpu:.2f} s)")
            pdt, pcpu, pn = run_pygcode(path, args.pygcode_lines)
            theirs = pn / pcpu
            ratio = ours / theirs
            print(f"pygcode {pygcode_version()}: {pn} lines (prefix); {pn / pdt:,.0f} lines/s wall, "
                  f"{theirs:,.0f} lines/s CPU")
            ok = min(ours, kept) >= TARGET_LINES_S and ratio >= TARGET_RATIO
            met = met and ok
            print(f"ratio: {ratio:.1f}x pygcode by CPU time, {(n_lines / dt) / (pn / pdt):.1f}x by "
                  f"wall time; targets (>= {TARGET_LINES_S:,} lines/s CPU streaming and kept, "
                  f">= {TARGET_RATIO:.0f}x pygcode): {'met' if ok else 'NOT met'}")
            if args.memory:
                small = os.path.join(tmp, "small.ngc")
                generate(small, max(args.lines // 10, 1000), explicit_g1=explicit)
                for what, p in ((f"{count_lines(small)} lines", small), (f"{n_lines} lines", path)):
                    print(f"peak RSS, streaming, {what}: {peak_rss_mb(p, 'stream'):.0f} MB")
                print(f"peak RSS, parse_program with the block list, {n_lines} lines: "
                      f"{peak_rss_mb(path, 'keep'):.0f} MB")
            if not math.isfinite(ours):  # pragma: no cover
                raise SystemExit(1)
    print(f"\nall targets: {'met' if met else 'NOT met'}")


def pygcode_version() -> str:
    import pygcode

    return getattr(pygcode, "__version__", "?")


if __name__ == "__main__":
    main()
