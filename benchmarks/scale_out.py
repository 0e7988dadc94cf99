"""Atlas throughput in this process, on 1 and on 2 local Dask workers (issue 17).

    python benchmarks/scale_out.py [--step 20] [--orientations 30:10:45] [--repeat R]
                                   [--scheduler ADDR]

Prints poses/s for each, the workers' CPU time (user / system) and the ratios 2 workers /
1 worker (target ≥ 1.6 on a 2-core machine) and 2 workers / serial; cluster start-up is
excluded (timed apart); with ``--repeat R`` each figure is the fastest of R runs (the machine is
shared: the slower runs are other people's load). The results are checked equal to the serial
ones. On a multi-machine cluster (docs/scale-out.md): start ``dask scheduler`` on one machine,
``dask worker tcp://HOST:8786 --nthreads 1 --nworkers N`` on each, and pass ``--scheduler``.
"""
from __future__ import annotations

import argparse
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


def timed(machine, spec, ex, repeat):
    """(atlas, the fastest wall time of ``repeat`` runs, that run's CPU time)."""
    best = None
    for _ in range(repeat):
        c0 = workers_cpu_s(ex)
        t = time.perf_counter()
        atlas = compute_atlas(machine, spec, ex)
        dt = time.perf_counter() - t
        c1 = workers_cpu_s(ex)
        if best is None or dt < best[0]:
            best = (dt, f"user {c1[0] - c0[0]:5.1f} s, sys {c1[1] - c0[1]:4.1f} s")
    return atlas, *best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=20.0)
    ap.add_argument("--orientations", default="30:10:45")
    ap.add_argument("--repeat", type=int, default=1, help="runs per figure; the fastest counts")
    ap.add_argument("--scheduler", default=None)
    a = ap.parse_args()
    tmax, tstep, astep = (list(map(float, a.orientations.split(":"))) + [10.0, 45.0])[:3]
    spec = AtlasSpec(step_mm=a.step, tilt_max_deg=tmax, tilt_step_deg=tstep,
                     azimuth_step_deg=astep)
    m = load_machine()
    print(f"atlas: {len(spec.orientations()[0])} orientations × {np.prod(spec.shape):,} "
          f"positions = {spec.poses:,} poses; {os.cpu_count()} cores")
    ref, dt, cpu = timed(m, spec, SerialExecutor(), a.repeat)
    rates = {"serial": spec.poses / dt}
    print(f"serial (this process): {dt:7.2f} s  {rates['serial']:12,.0f} poses/s ({cpu})")
    configs = [("scheduler", None)] if a.scheduler else [("1 worker", 1), ("2 workers", 2)]
    for label, w in configs:
        t0 = time.perf_counter()
        with DaskExecutor(workers=w, scheduler=a.scheduler) as ex:
            start = time.perf_counter() - t0
            got, dt, cpu = timed(m, spec, ex, a.repeat)
        same = all(np.array_equal(getattr(ref, f), getattr(got, f))
                   for f in ("count", "reachable_points", *(f for f, _ in MARGINS)))
        rates[label] = spec.poses / dt
        print(f"{label:>22}: {dt:7.2f} s  {rates[label]:12,.0f} poses/s ({cpu}; "
              f"cluster start {start:.1f} s; equal to serial: {same})")
    if "2 workers" in rates:
        print(f"ratio 2 workers / 1 worker: {rates['2 workers'] / rates['1 worker']:.2f} "
              f"(target ≥ 1.6); 2 workers / serial: {rates['2 workers'] / rates['serial']:.2f}; "
              f"1 worker / serial: {rates['1 worker'] / rates['serial']:.2f}")


if __name__ == "__main__":
    main()
