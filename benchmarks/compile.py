"""End-to-end compile throughput and peak memory (issue 4), ratios against baselines measured in
the same run.

Run: python benchmarks/compile.py [--hours H] [--mode joint|cartesian] [--skip-long]

* 150 s program (examples/straightness.ngc, the thesis' straightness path, ≈155 s): parse →
  check → interpolate → compressed, indexed MCAP; program-seconds per wall-second (target ≥ 200×
  in joint mode), samples/s, and peak memory (child process RSS).
* The same samples written one ``mcap.Writer.add_message`` call at a time (CDR rows built with
  numpy, benchmarks/stream.py's baseline): ratio of that to the whole compile (target ≥ 4×).
* ``tiarapost verify`` of the 150 s file (target ≤ 1 s).
* A generated 2-hour program (a blended raster at 100 mm/s): time and peak memory (< 1 GiB).
* Per-sample generation against Ruckig: see benchmarks/interp_joint.py.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
EXAMPLE_150S = HERE.parent / "examples" / "straightness.ngc"

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
from tiarapost.cli import main
import tiarapost.check, tiarapost.compiler, tiarapost.gcode, tiarapost.interp, tiarapost.stream
t1 = time.perf_counter()
code = main(["compile", sys.argv[1], "-o", sys.argv[2], "--interpolation", sys.argv[3], "--json"])
t2 = time.perf_counter()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
sys.stderr.write(json.dumps({"code": code, "wall_s": t2 - t0, "work_s": t2 - t1,
                             "peak_rss_bytes": rss}) + "\n")
"""


def compile_child(program: Path, out: Path, mode: str) -> dict:
    """Compile in a fresh interpreter (start-up included) and return its summary and RSS."""
    p = subprocess.run([sys.executable, "-c", CHILD, str(program), str(out), mode],
                       capture_output=True, text=True, check=False)
    stats = json.loads(p.stderr.strip().splitlines()[-1])
    if stats["code"] != 0:
        raise SystemExit(f"compile failed: {p.stderr}")
    return {**json.loads(p.stdout), **stats}


def raster_program(path: Path, hours: float) -> None:
    """A blended zig-zag raster in the workspace at 100 mm/s lasting about ``hours``."""
    feed_mm_min = 6000.0
    rows = int(hours * 3600 * 100.0 / 210.0) + 1       # 200 mm passes + 10 mm steps
    with open(path, "w") as f:
        f.write("G21 G90 G94 G64 P0.01\nG0 X-100 Y-150 Z2100\n")
        f.write(f"G1 F{feed_mm_min:g}\n")
        y = -150.0
        for r in range(rows):
            x = 100.0 if r % 2 == 0 else -100.0
            f.write(f"X{x:g}\n")
            y = -150.0 + ((r + 1) % 30) * 10.0
            f.write(f"Y{y:g}\n")
        f.write("M2\n")


def add_message_baseline(mcap_path: Path) -> float:
    """Seconds to write the file's samples one add_message call at a time."""
    sys.path.insert(0, str(HERE))
    from stream import cdr_per_message  # benchmarks/stream.py

    from tiarapost.stream import open_stream

    with open_stream(str(mcap_path)) as s:
        chunks = list(s.chunks())
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        cdr_per_message(os.path.join(d, "baseline.mcap"), chunks)
        return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0, help="length of the long program")
    ap.add_argument("--mode", default="joint", choices=("joint", "cartesian"))
    ap.add_argument("--skip-long", action="store_true", help="skip the 2-hour program")
    args = ap.parse_args()
    from tiarapost.stream import verify_stream

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "straightness.mcap"
        r = compile_child(EXAMPLE_150S, out, args.mode)
        print(f"150 s program ({EXAMPLE_150S.name}, {args.mode}): {r['samples']:,} samples, "
              f"{r['duration_s']:.1f} s of motion, {r['bytes'] / 1e6:.1f} MB")
        print(f"  parse to finished file: {r['work_s']:.2f} s = "
              f"{r['duration_s'] / r['work_s']:.0f}x real time, "
              f"{r['samples'] / r['work_s']:,.0f} samples/s   [target >= 200x]")
        print(f"  whole process incl. interpreter start-up and imports: {r['wall_s']:.2f} s = "
              f"{r['duration_s'] / r['wall_s']:.0f}x real time; peak RSS "
              f"{r['peak_rss_bytes'] / 2**20:.0f} MiB")
        t = time.perf_counter()
        v = verify_stream(str(out))
        tv = time.perf_counter() - t
        print(f"  verify: {'ok' if v.ok else v.problem} in {tv:.2f} s   [target <= 1 s]")
        tb = add_message_baseline(out)
        print(f"  same samples via mcap.Writer.add_message one at a time: {tb:.2f} s; "
              f"the whole compile (parse to file) is {tb / r['work_s']:.1f}x faster   "
              f"[target >= 4x]")
        if not args.skip_long:
            prog = Path(d) / "raster.ngc"
            raster_program(prog, args.hours)
            out2 = Path(d) / "raster.mcap"
            r2 = compile_child(prog, out2, args.mode)
            print(f"{args.hours:g} h program (generated raster, {args.mode}): {r2['samples']:,} "
                  f"samples, {r2['duration_s'] / 3600:.2f} h of motion, {r2['bytes'] / 1e9:.2f} GB;"
                  f" {r2['work_s']:.1f} s = {r2['duration_s'] / r2['work_s']:.0f}x real "
                  f"time, peak RSS {r2['peak_rss_bytes'] / 2**20:.0f} MiB   [target < 1024 MiB]")


if __name__ == "__main__":
    main()
