"""Every bundled example through LinuxCNC's HAL (issue 16's acceptance), in both modes.

    python benchmarks/hal_examples.py [--dir D] [--modes joint cartesian] [--jobs 2]
                                      [--examples NAME ...] [--no-sim]

For each example of ``examples/`` and each interpolation mode: compile it (into ``--dir``,
reused when present), ``play --backend linuxcnc --json --hal-samples`` it (the generated
simulation variant, POSIX mode), and check the sampled rows against the stream: every sample
index exactly once, in order, each sampled command equal to the stream's setpoint to
halsampler's print precision (``PRINT_TOL_MM``). Also plays it on the built-in simulator
(``--backend sim``, virtual time, one at a time alongside) for the following-error comparison.
``--jobs`` HAL plays run at once (each in its own HAL instance); the load average at the start
and the end is printed.

Prints one markdown table: example, mode, samples, completed (or ``stopped_by``),
sample-exact, max following error (counts, worst axis) in HAL and in the simulator, late
periods, the longest period, sampler overruns, the rows file (MB) and its preparation (s),
the wall time of the HAL play.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")
#: halsampler prints 6 decimals
PRINT_TOL_MM = 5e-7 + 1e-9
LINES_PER_READ = 200_000
#: the stream reader's zstd decompressor is shared by the module: one check at a time
_CHECK = threading.Lock()


def tiarapost(*args, **kw):
    return subprocess.run([sys.executable, "-m", "tiarapost", *args], capture_output=True,
                          **kw)


def compile_example(path, mode, d):
    out = os.path.join(d, f"{mode}-{os.path.basename(path)}.mcap")
    if not os.path.exists(out):
        r = tiarapost("compile", path, "-o", out, "--interpolation", mode, "-q", "--force")
        if r.returncode not in (0, 1) or not os.path.exists(out):
            raise SystemExit(f"compile {path} ({mode}) failed:\n{r.stderr.decode()[-800:]}")
    return out


def check_rows(mcap, rows_path):
    """(samples, sample_exact, detail): every stream sample sampled once, in order, equal."""
    from tiarapost import stream
    from tiarapost.runtime.hal.config import BIT

    with stream.open_stream(mcap) as reader:
        sp = np.concatenate([c.position for c in reader.chunks()])
    live_bits = BIT["tiara-enable"] | BIT["tiara-run"]
    seen = 0
    worst = 0.0
    with open(rows_path, "rb") as f:
        f.readline()   # the column names
        while True:
            lines = f.readlines(LINES_PER_READ * 200)
            if not lines:
                break
            a = np.array(b" ".join(lines).split(), float).reshape(-1, 20)
            st = a[:, 19].astype(np.int64)
            k = a[:, 18].astype(np.int64)
            live = ((st & live_bits) == live_bits) & (k >= 0)
            k, cmd = k[live], a[live, 0:6]
            if len(k) and not np.array_equal(k, np.arange(seen, seen + len(k))):
                bad = int(np.flatnonzero(k != np.arange(seen, seen + len(k)))[0])
                return len(sp), False, f"sample {seen + bad} sampled as {k[bad]}"
            if len(k):
                worst = max(worst, float(np.abs(cmd - sp[seen:seen + len(k)]).max()))
            seen += len(k)
    if seen != len(sp):
        return len(sp), False, f"{seen} of {len(sp)} samples sampled"
    return len(sp), worst <= PRINT_TOL_MM, f"max |cmd − setpoint| {worst:.1e} mm"


def play_hal(mcap, d):
    rows = mcap + ".rows.txt"
    t0 = time.monotonic()
    r = tiarapost("play", mcap, "--backend", "linuxcnc", "--json", "--hal-samples", rows,
                  cwd=d)
    wall = time.monotonic() - t0
    try:
        doc = json.loads(r.stdout)
    except ValueError:
        return {"error": r.stderr.decode()[-400:], "wall_s": wall}
    out = {"doc": doc, "wall_s": wall}
    if os.path.exists(rows):
        try:
            with _CHECK:
                out["check"] = check_rows(mcap, rows)
        except Exception as exc:   # noqa: BLE001 - one failed check must not lose the table
            out["check"] = (0, False, f"check failed: {type(exc).__name__}: {exc}"[:200])
        os.unlink(rows)
    return out


def play_sim(mcap, d):
    r = tiarapost("play", mcap, "--backend", "sim", "--json", "-q", cwd=d)
    try:
        return json.loads(r.stdout)
    except ValueError:
        return {"error": r.stderr.decode()[-400:]}


def row(name, mode, hal, sim):
    if "error" in hal:
        return f"| `{name}` | {mode} | | error: {hal['error'][-120:]!r} | | | | | | | | |"
    doc = hal["doc"]
    if doc.get("refused"):
        return f"| `{name}` | {mode} | | refused: {doc['refused'][:120]} | | | | | | | | |"
    h = (doc.get("realtime") or {}).get("hal", {})
    samples, exact, detail = hal.get("check", (0, False, "no rows"))
    done = "✓" if doc.get("completed") else f"✗ {doc.get('stopped_by') or doc.get('refused')}"
    fe = max(doc.get("max_following_error_counts") or [float("nan")])
    sfe = max(sim.get("max_following_error_counts") or [float("nan")]) if sim else float("nan")
    late, longest = h.get("late_periods"), h.get("period_max_ns")
    return (f"| `{name}` | {mode} | {samples:,} | {done} | {'✓' if exact else '✗ ' + detail} | "
            f"{fe:.1f} | {sfe:.1f} | {'' if late is None else f'{late:,}'} | "
            f"{'' if longest is None else f'{longest / 1e6:.0f} ms'} | "
            f"{h.get('sampler_overruns', '')} | {h.get('rows_file_bytes', 0) / 1e6:.0f} | "
            f"{h.get('prepare_s', float('nan')):.1f} | {hal['wall_s']:.0f} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", help="where the streams go (default: a temporary directory)")
    ap.add_argument("--modes", nargs="+", default=["joint", "cartesian"])
    ap.add_argument("--examples", nargs="+", help="names in examples/ (default: all)")
    ap.add_argument("--jobs", type=int, default=2, help="HAL plays at once (default 2)")
    ap.add_argument("--no-sim", action="store_true", help="skip the built-in simulator runs")
    ap.add_argument("--json", metavar="F", help="also write every result (JSON) here")
    a = ap.parse_args()
    from tiarapost.runtime.hal.session import available

    if available():
        raise SystemExit(available())
    names = a.examples or sorted(os.listdir(EXAMPLES))
    tmp = None if a.dir else tempfile.TemporaryDirectory(prefix="tiarapost-hal-examples-")
    d = a.dir or tmp.name
    os.makedirs(d, exist_ok=True)
    print(f"load average at start: {os.getloadavg()}", flush=True)
    jobs = [(n, m, compile_example(os.path.join(EXAMPLES, n), m, d)) for m in a.modes
            for n in names]
    # longest first, so the pool ends together
    jobs.sort(key=lambda j: -os.path.getsize(j[2]))
    with cf.ThreadPoolExecutor(max(1, a.jobs)) as pool, cf.ThreadPoolExecutor(1) as sim_pool:
        hal = {j: pool.submit(play_hal, j[2], d) for j in jobs}
        sim = {} if a.no_sim else {j: sim_pool.submit(play_sim, j[2], d) for j in jobs}
        results = {j: (hal[j].result(), sim[j].result() if sim else None) for j in jobs}
    print(f"load average at end: {os.getloadavg()}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump([{"example": j[0], "mode": j[1], "hal": r[0], "sim": r[1]}
                       for j, r in results.items()], f, indent=1)
    print("| example | mode | samples | completed | sample-exact | max FE HAL (counts) | "
          "max FE simulator | late periods | longest period | sampler overruns | rows file "
          "MB | prepare s | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for m in a.modes:
        for n in names:
            j = next(j for j in jobs if j[0] == n and j[1] == m)
            print(row(n, m, *results[j]))
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
