"""Benchmark: a long program with a loop-heavy subroutine (issue 11: flat memory).

A generated program defines ``o<pocket>`` (nested while/repeat loops of G1 moves with
expressions) and calls it every ``--every`` lines among plain CAM lines. For a file of
``--lines`` lines and one of a tenth of that: lines/second (CPU) of streaming it through
``tiarapost.gcode.iter_blocks`` in a fresh process, and its peak RSS — equal for both files
when memory does not grow with the file (only the subroutine's lines are kept).

    python benchmarks/ngc.py [--lines 1000000] [--every 1000]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

SUB = """o<pocket> sub
  #<k> = 0
  o10 while [#<k> LT 3]
    o11 repeat [4]
      G1 X[#1 + #<k> * COS[30]] Y[#2 - #<k> * SIN[30]] Z[2100 - #<k>]
    o11 endrepeat
    #<k> = [#<k> + 1]
  o10 endwhile
o<pocket> endsub
G0 X0 Y0 Z2100
G1 F3000
"""


def generate(path: str, n_lines: int, every: int) -> None:
    with open(path, "w") as fh:
        fh.write(SUB)
        rows = []
        for i in range(n_lines - SUB.count("\n") - 1):
            if i % every == 0:
                rows.append(f"o<pocket> call [{i % 97}] [{i % 89}]\n")
            else:
                rows.append(f"X{(i % 500) * 0.5:.4f} Y{(i % 300) * 0.5:.4f} Z{2100 + i % 7}\n")
            if len(rows) >= 100000:
                fh.writelines(rows)
                rows = []
        fh.writelines(rows)
        fh.write("M30\n")


_CHILD = """
import json, resource, sys, time
from tiarapost.gcode import GcodeSettings, iter_blocks
t = time.process_time()
with open(sys.argv[1]) as fh:
    n = sum(1 for _ in iter_blocks(fh, GcodeSettings(), sys.argv[1], path=sys.argv[1]))
cpu = time.process_time() - t
print(json.dumps({"blocks": n, "cpu_s": cpu,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def measure(path: str) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, path], capture_output=True, text=True,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--every", type=int, default=1000)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        res = {}
        for n in (args.lines // 10, args.lines):
            path = os.path.join(tmp, f"pocket_{n}.ngc")
            generate(path, n, args.every)
            r = measure(path)
            res[n] = r
            print(f"{n} lines ({n // args.every} calls): {r['blocks']} blocks, "
                  f"{n / r['cpu_s']:,.0f} lines/s CPU, peak RSS {r['rss_mb']:.0f} MB")
        small, big = res[args.lines // 10], res[args.lines]
        ratio = big["rss_mb"] / small["rss_mb"]
        print(f"peak RSS {args.lines} / {args.lines // 10} lines: {ratio:.2f} "
              f"({'flat' if ratio < 1.2 else 'GROWS'})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
