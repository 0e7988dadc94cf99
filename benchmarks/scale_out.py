"""Atlas throughput in this process, on 1 and on 2 local Dask workers (issue 17).

    python benchmarks/scale_out.py [--step 20] [--orientations 30:10:45] [--scheduler ADDR]

Prints poses/s for each and the ratio 2 workers / 1 worker (target ≥ 1.6 on a 2-core machine;
cluster start-up is excluded: it is timed apart). The results are checked equal to the serial
ones. On a multi-machine cluster (docs/scale-out.md): start ``dask scheduler`` on one machine,
``dask worker tcp://HOST:8786 --nthreads 1 --nworkers N`` on each, and pass ``--scheduler``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from tiarapost.machine import load_machine  # noqa: E402
from tiarapost.scale.atlas import AtlasSpec, compute_atlas  # noqa: E402
from tiarapost.scale.executor import DaskExecutor, SerialExecutor  # noqa: E402


def timed(machine, spec, ex):
    t = time.perf_counter()
    atlas = compute_atlas(machine, spec, ex)
    return atlas, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=float, default=20.0)
    ap.add_argument("--orientations", default="30:10:45")
    ap.add_argument("--scheduler", default=None)
    a = ap.parse_args()
    tmax, tstep, astep = (list(map(float, a.orientations.split(":"))) + [10.0, 45.0])[:3]
    spec = AtlasSpec(step_mm=a.step, tilt_max_deg=tmax, tilt_step_deg=tstep,
                     azimuth_step_deg=astep)
    m = load_machine()
    print(f"atlas: {len(spec.orientations()[0])} orientations × {np.prod(spec.shape):,} "
          f"positions = {spec.poses:,} poses; {os.cpu_count()} cores")
    ref, dt = timed(m, spec, SerialExecutor())
    print(f"serial (this process): {dt:7.2f} s  {spec.poses / dt:12,.0f} poses/s")
    rates = {}
    configs = [("scheduler", None)] if a.scheduler else [("1 worker", 1), ("2 workers", 2)]
    for label, w in configs:
        t0 = time.perf_counter()
        with DaskExecutor(workers=w, scheduler=a.scheduler) as ex:
            start = time.perf_counter() - t0
            got, dt = timed(m, spec, ex)
        same = all(np.array_equal(getattr(ref, f), getattr(got, f))
                   for f in ("count", "min_stroke_margin_mm", "reachable_points"))
        rates[label] = spec.poses / dt
        print(f"{label:>22}: {dt:7.2f} s  {rates[label]:12,.0f} poses/s "
              f"(cluster start {start:.1f} s; equal to serial: {same})")
    if "2 workers" in rates:
        print(f"ratio 2 workers / 1 worker: {rates['2 workers'] / rates['1 worker']:.2f} "
              f"(target ≥ 1.6)")


if __name__ == "__main__":
    main()
