"""Benchmark: parse + interpret a generated 1,000,000-line 5-axis program.

Prints lines/second of ``tiarapost.gcode.iter_blocks`` (streaming from the file), the same for
``pygcode`` on the same file in the same run (pygcode is slow: it is timed on a prefix of
``--pygcode-lines`` lines, and the rate is per line of that prefix), their ratio, and the peak
Python heap (tracemalloc, measured in a separate streaming pass, which slows it down) for the
streaming front end and for ``parse_program`` (which keeps the block list).

    python benchmarks/parse.py [--lines 1000000] [--pygcode-lines 50000]

Targets (issue 3): >= 100,000 lines/s and >= 5x pygcode; streaming memory flat in file length.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import tracemalloc

import numpy as np


def generate(path: str, n_lines: int, seed: int = 1) -> None:
    """A 5-axis CAM-like program: a preamble, then X Y Z A B lines, F changes now and then."""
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
                rows.append(f"(pass {i}) X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.4f} A{a[i]:.4f} B{b[i]:.4f}\n")
            else:
                rows.append(f"X{x[i]:.4f} Y{y[i]:.4f} Z{z[i]:.4f} A{a[i]:.4f} B{b[i]:.4f}\n")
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


def peak_memory(path: str, settings, keep: bool) -> float:
    from tiarapost.gcode import iter_blocks, parse_program

    tracemalloc.start()
    if keep:
        parse_program(path, settings)
    else:
        with open(path, encoding="utf-8") as fh:
            for _ in iter_blocks(fh, settings, path):
                pass
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--pygcode-lines", type=int, default=50_000)
    ap.add_argument("--memory", action="store_true", help="also measure peak memory (slow)")
    args = ap.parse_args()
    from tiarapost.gcode import GcodeSettings
    from tiarapost.machine import load_machine_config

    settings = GcodeSettings.from_machine(load_machine_config())
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench5axis.ngc")
        generate(path, args.lines)
        n_lines = count_lines(path)
        dt, cpu, n_blocks = run_tiarapost(path, settings)
        ours = n_lines / cpu
        print(f"file: {n_lines} lines, {os.path.getsize(path) / 1e6:.1f} MB")
        print(f"tiarapost.gcode: {n_blocks} blocks; {n_lines / dt:,.0f} lines/s wall "
              f"({dt:.2f} s), {ours:,.0f} lines/s CPU ({cpu:.2f} s) (target >= 100,000)")
        pdt, pcpu, pn = run_pygcode(path, args.pygcode_lines)
        theirs = pn / pcpu
        print(f"pygcode {pygcode_version()}: {pn} lines (prefix); {pn / pdt:,.0f} lines/s wall, "
              f"{theirs:,.0f} lines/s CPU")
        print(f"ratio: {ours / theirs:.1f}x pygcode by CPU time, {(n_lines / dt) / (pn / pdt):.1f}x "
              f"by wall time (target >= 5x)")
        if args.memory:
            small = os.path.join(tmp, "small.ngc")
            generate(small, max(args.lines // 10, 1000))
            for label, p in (("1/10 file", small), ("full file", path)):
                print(f"peak heap, streaming ({label}): {peak_memory(p, settings, False):.0f} kB")
            print(f"peak heap, parse_program with block list (full file): "
                  f"{peak_memory(path, settings, True) / 1e3:.0f} MB")
        if not math.isfinite(ours):  # pragma: no cover
            raise SystemExit(1)


def pygcode_version() -> str:
    import pygcode

    return getattr(pygcode, "__version__", "?")


if __name__ == "__main__":
    main()
