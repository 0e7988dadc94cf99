"""Atlas throughput in this process, on 1 and on 2 local Dask workers (issue 17).

    python benchmarks/scale_out.py [--step 20] [--orientations 30:10:45] [--repeat R]
                                   [--scheduler ADDR]

Prints poses/s for each, the workers' CPU time (user / system) and the ratios 2 workers /
1 worker (target ≥ 1.6 on a 2-core machine) and 2 workers / serial; cluster start-up is
excluded (timed apart). With ``--repeat R`` the configurations run in turn R times, both
clusters up throughout, and each figure is its fastest run (on a shared machine the slower runs
are other people's load). The results are checked equal to the serial ones.

On a multi-machine cluster (docs/scale-out.md): start ``dask scheduler`` on one machine,
``dask worker tcp://HOST:8786 --nthreads 1 --nworkers N`` on each (with the Dask configuration
the doc gives), and pass ``--scheduler``.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tiarapost.machine import load_machine  # noqa: E402
from tiarapost.scale.atlas import MARGINS, AtlasSpec, compute_atlas  # noqa: E402
from tiarapost.scale.executor import DaskExecutor, SerialExecutor  # noqa: E402


def cpu_s() -> tuple[float, float]:
    """(user, system) CPU seconds of this process so far."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime, r.ru_stime


def workers_cpu_s(ex) -> tuple[float, float]:
    """(user, system) CPU seconds of all workers so far."""
    if getattr(ex, "client", None) is None:
        return cpu_s()
    per = ex.client.run(cpu_s).values()
    return sum(u for u, _ in per), sum(s for _, s in per)


def timed(machine, spec, ex):
    """(atlas, wall time, CPU time of the run)."""
    c0 = workers_cpu_s(ex)
    t = time.perf_counter()
    atlas = compute_atlas(machine, spec, ex)
    dt = time.perf_counter() - t
    c1 = workers_cpu_s(ex)
    return atlas, dt, f"user {c1[0] - c0[0]:5.1f} s, sys {c1[1] - c0[1]:4.1f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=20.0)
    ap.add_argument("--orientations", default="30:10:45")
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds (serial, 1 worker, 2 workers in turn); the fastest run counts")
    ap.add_argument("--scheduler", default=None)
    a = ap.parse_args()
    tmax, tstep, astep = (list(map(float, a.orientations.split(":"))) + [10.0, 45.0])[:3]
    spec = AtlasSpec(step_mm=a.step, tilt_max_deg=tmax, tilt_step_deg=tstep,
                     azimuth_step_deg=astep)
    m = load_machine()
    print(f"atlas: {len(spec.orientations()[0])} orientations × {np.prod(spec.shape):,} "
          f"positions = {spec.poses:,} poses; {os.cpu_count()} cores")
    configs = [("scheduler", None)] if a.scheduler else [("1 worker", 1), ("2 workers", 2)]
    with contextlib.ExitStack() as stack:
        execs, start = {"serial": SerialExecutor()}, {}
        for label, w in configs:           # both clusters up first, then the runs in turn
            t0 = time.perf_counter()
            execs[label] = stack.enter_context(DaskExecutor(workers=w, scheduler=a.scheduler))
            start[label] = time.perf_counter() - t0
        best, ref, same = {}, None, {}
        for _ in range(max(1, a.repeat)):
            for label, ex in execs.items():
                got, dt, cpu = timed(m, spec, ex)
                if ref is None:
                    ref = got
                same[label] = same.get(label, True) and all(
                    np.array_equal(getattr(ref, f), getattr(got, f))
                    for f in ("count", "reachable_points", *(f for f, _ in MARGINS)))
                if label not in best or dt < best[label][0]:
                    best[label] = (dt, cpu)
    rates = {}
    for label, (dt, cpu) in best.items():
        rates[label] = spec.poses / dt
        extra = (f"; cluster start {start[label]:.1f} s; equal to serial: {same[label]}"
                 if label in start else "")
        print(f"{label:>22}: {dt:7.2f} s  {rates[label]:12,.0f} poses/s ({cpu}{extra})")
    if "2 workers" in rates:
        print(f"ratio 2 workers / 1 worker: {rates['2 workers'] / rates['1 worker']:.2f} "
              f"(target ≥ 1.6); 2 workers / serial: {rates['2 workers'] / rates['serial']:.2f}; "
              f"1 worker / serial: {rates['1 worker'] / rates['serial']:.2f}")


if __name__ == "__main__":
    main()
