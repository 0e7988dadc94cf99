"""Both interpolation modes on the examples: throughput, program time, lower bound, deviation.

Run: ``python benchmarks/interpolation.py [--examples DIR] [--no-bound] [--cam-only]``

**CAM acceptance table** (issue 12; the programs of ``benchmarks/cam/`` and LinuxCNC's
3D_Chips.ngc translated into the workspace when LinuxCNC is installed): per program, compiled
end to end in the default (cartesian) mode — program time against joint mode (target ≤ 1.10)
and against the toppra bound (≤ 1.30), the FK path deviation of every sample against the
program's tolerance P, peak |j|, |a|, |v| of the stream as fractions of the machine's peaks
(≤ 1), the fraction of the feed-move time at ≥ 95 % of the programmed feed, and the compile's
real-time factor (≥ 100×). ``--cam-only`` prints only this table.

**Examples table**: for every program in ``examples/`` (generated blocks if there are none) it
measures, in one run:

* wall time of ``generate`` for the joint (thesis) and the cartesian mode and the real-time factor
  (program seconds per wall second; cartesian target ≥ 100×);
* program time of both modes and a **lower bound**: toppra (time-optimal path parameterisation,
  reachability analysis) on the same geometric path as cartesian mode — the joint path
  ``q(σ) = IK(pose(σ))`` including the corner blends — with the per-slide velocity and
  acceleration limits and the programmed feed (a 7th coordinate ``τ(σ) = ∫ |dG/dσ| / F dσ`` whose
  rate is limited to 1), but *no jerk limit*, from rest to rest between exact stops, plus dwells.
  Any jerk-limited profile on this path within the same v/a limits takes at least this long (up to
  toppra's grid discretisation);
* the FK path deviation of both modes (every sample; ``--stride k``: every k-th);
* the end-to-end real-time factor of ``compile_program`` in cartesian mode (best of
  ``--repeat``), the number the ≥ 100× target is about.
"""
from __future__ import annotations

import argparse
import glob
import os
import time

import numpy as np

from tiarapost.blocks import Block, Pose
from tiarapost.interp import CartesianInterpolator, InterpLimits, JointInterpolator
from tiarapost.interp.deviation import path_deviation
from tiarapost.interp.bound import lower_bound_s
from tiarapost.kinematics import inverse
from tiarapost.machine import load_machine


def _drain(interp, blocks):
    """All chunks of ``blocks`` and the wall time it took (s)."""
    t0 = time.perf_counter()
    chunks = list(interp.generate(blocks))
    return chunks, time.perf_counter() - t0

def compile_rt(machine, blocks, repeat: int) -> float:
    """Best-of-``repeat`` real-time factor of ``compile_program`` in cartesian mode, end to end
    (feasibility check, interpolation, MCAP writing, FK deviation of every sample), on the blocks
    packed in a BlockTable as ``tiarapost compile`` loads them."""
    import tempfile

    from tiarapost.blocktable import BlockTable
    from tiarapost.compiler import CompileOptions, compile_program

    blocks = BlockTable.from_blocks(blocks)

    best, dur = np.inf, 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(max(1, repeat)):
            r = compile_program(machine, blocks, os.path.join(tmp, "b.mcap"),
                                program_name="bench", program_text=None,
                                options=CompileOptions(interpolation="cartesian"))
            best, dur = min(best, r.elapsed_s), r.duration_s
    return dur / best


def _cpu_s() -> float:
    """CPU seconds of this process and of the compile's worker process (tiarapost.worker),
    which runs the check and the meters."""
    from tiarapost import worker

    total = time.process_time()
    w = worker.start()
    try:
        with open(f"/proc/{w.proc.pid}/stat") as f:
            st = f.read().rsplit(")", 1)[1].split()
        total += (int(st[11]) + int(st[12])) / os.sysconf("SC_CLK_TCK")
    except (AttributeError, OSError):
        pass
    return total


def program_tolerance_mm(machine, blocks) -> float:
    """The path tolerance a program asks for: its largest G64 P, else the machine's."""
    p = [b.tolerance_mm for b in blocks if b.blend == "blended" and b.tolerance_mm > 0]
    return max(p) if p else machine.program.path_tolerance_mm


def cam_programs(tmp: str) -> list[str]:
    """benchmarks/cam/*.ngc and, if LinuxCNC is installed, its 3D_Chips.ngc translated into the
    workspace in ``tmp`` (GPL: generated at run time, not committed)."""
    import importlib.util

    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cam")
    spec = importlib.util.spec_from_file_location("cam_generate",
                                                  os.path.join(here, "generate.py"))
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    files = sorted(glob.glob(os.path.join(here, "*.ngc")))
    chips = gen.linuxcnc_3d_chips(os.path.join(tmp, "linuxcnc_3d_chips.ngc"))
    return files + ([chips] if chips else [])


def _bound(m, blocks, lim) -> float:
    """The toppra bound, or NaN (with the reason on stderr) when it cannot be computed."""
    import sys

    try:
        return lower_bound_s(m, blocks, lim, m.program.path_tolerance_mm)
    except Exception as exc:                     # a benchmark row, not a failure of the run
        print(f"  (bound failed: {type(exc).__name__}: {exc})", file=sys.stderr)
        return np.nan


def cam_table(m, lim, repeat: int, no_bound: bool) -> None:
    """The issue 12 acceptance table (module docstring)."""
    import tempfile

    from tiarapost.blocktable import load_program_compact
    from tiarapost.compiler import compile_program
    from tiarapost.gcode import GcodeSettings

    st = GcodeSettings.from_machine(m.config)
    dyn = m.dynamics
    print(f"{'CAM program':24s} {'blocks':>6s} {'cart s':>8s} {'joint s':>8s} {'c/j':>5s} "
          f"{'bound s':>8s} {'c/bnd':>5s} {'dev mm':>9s} {'P mm':>6s} {'|j|/J':>5s} "
          f"{'|a|/A':>5s} {'|v|/V':>5s} {'>=95%F':>6s} {'cmp xRT':>7s} {'cpu xRT':>7s}  warning")
    with tempfile.TemporaryDirectory() as tmp:
        # the compile's worker process imported, as `tiarapost compile` has it (started first,
        # it imports while the program is parsed) and a long-running process always has it
        from tiarapost import worker
        w = worker.start()
        if w is not None:
            w.wait_ready()
        for f in cam_programs(tmp):
            packed = load_program_compact(f, st).blocks     # as `tiarapost compile` loads it
            blocks = tuple(packed)
            best, cpu = None, np.inf
            for _ in range(max(1, repeat)):
                c0 = _cpu_s()
                r = compile_program(m, packed, os.path.join(tmp, "c.mcap"),
                                    program_name=os.path.basename(f), program_text=None)
                cpu = min(cpu, _cpu_s() - c0)
                best = r if best is None or r.elapsed_s < best.elapsed_s else best
            ji = JointInterpolator(lambda G, n: inverse(m, G, n).slides, lim)
            _drain(ji, list(blocks))
            tj, tc = ji.summary.duration_s, best.duration_s
            tol = program_tolerance_mm(m, blocks)
            tb = np.nan if no_bound else _bound(m, list(blocks), lim)
            pk = [float(np.max(best.peak_jerk_mm_s3)) / dyn.jerk_mm_s3,
                  float(np.max(best.peak_accel_mm_s2)) / dyn.accel_mm_s2,
                  float(np.max(best.peak_vel_mm_s)) / dyn.vel_mm_s]
            print(f"{os.path.basename(f)[:24]:24s} {len(blocks):6d} {tc:8.2f} {tj:8.2f} "
                  f"{tc / tj:5.2f} {tb:8.2f} {tc / tb:5.2f} {best.deviation['max_mm']:9.2e} "
                  f"{tol:6.3g} {pk[0]:5.2f} {pk[1]:5.2f} {pk[2]:5.2f} "
                  f"{best.feed.get('full_feed_fraction', np.nan):6.1%} "
                  f"{tc / best.elapsed_s:7.0f} {tc / cpu:7.0f}  {'slow' if best.warnings else ''}")
    print("targets: c/j <= 1.10, c/bnd <= 1.30, dev <= P (every sample), peaks <= 1, "
          ">=95%F = fraction of feed-move time at >= 95 % of F, cmp xRT >= 100 (wall, best of "
          "--repeat; cpu xRT: per CPU second of the process and its worker process, all "
          "threads, which a shared machine's load does not change); bound = toppra without "
          "jerk on the cartesian path")


def generated_blocks() -> list[Block]:
    """Fallback program: a 5-axis zig-zag with 0.5 mm CAM segments and a corner."""
    x = np.arange(801) * 0.5 - 200.0
    pts = np.c_[x, 30 * np.sin(x / 40.0), np.full_like(x, 2100.0)]
    return [Block(i, i + 1, 1, "linear", Pose(tuple(pts[i])), Pose(tuple(pts[i + 1])), 100.0,
                  "blended", 0.01) for i in range(len(pts) - 1)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", default=os.path.join(os.path.dirname(__file__), "..",
                                                       "examples"))
    ap.add_argument("--no-bound", action="store_true", help="skip the toppra lower bound")
    ap.add_argument("--stride", type=int, default=1,
                    help="examples table: FK deviation every k-th sample (default: every one)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="compile runs per program (best is reported); 0 skips compile")
    ap.add_argument("--cam-only", action="store_true", help="only the CAM acceptance table")
    ap.add_argument("--no-cam", action="store_true", help="skip the CAM acceptance table")
    args = ap.parse_args()
    m = load_machine()
    lim = InterpLimits.from_machine(m.config)
    if not args.no_cam:
        cam_table(m, lim, args.repeat, args.no_bound)
        if args.cam_only:
            return
        print()
    tol = m.program.path_tolerance_mm
    progs = []
    files = sorted(glob.glob(os.path.join(args.examples, "*.ngc")) +
                   glob.glob(os.path.join(args.examples, "*.csv")))
    if files:
        from tiarapost.gcode import GcodeSettings, load_program

        st = GcodeSettings.from_machine(m.config)
        for f in files:
            progs.append((os.path.basename(f), list(load_program(f, st).blocks)))
    else:
        progs.append(("generated", generated_blocks()))
    print(f"{'program':28s} {'blocks':>6s} | {'joint s':>8s} {'x RT':>6s} {'dev mm':>8s} | "
          f"{'cart s':>8s} {'x RT':>6s} {'dev mm':>8s} {'peak':>5s} | {'bound s':>8s} "
          f"{'cart/bnd':>8s} {'cart/jnt':>8s} | {'cmp xRT':>7s}")
    tot = np.zeros(5)
    for name, blocks in progs:
        ji = JointInterpolator(lambda G, n: inverse(m, G, n).slides, lim)
        cj, wj = _drain(ji, blocks)
        ci = CartesianInterpolator(m, lim)
        cc, wc = _drain(ci, blocks)
        dj = path_deviation(m, cj, blocks, stride=args.stride).max_mm
        dc = path_deviation(m, cc, blocks, stride=args.stride).max_mm
        tj, tc = ji.summary.duration_s, ci.summary.duration_s
        tb = np.nan if args.no_bound else lower_bound_s(m, blocks, lim, tol)
        tot += [tj, wj, tc, wc, 0.0 if np.isnan(tb) else tb]
        rt = compile_rt(m, blocks, args.repeat) if args.repeat > 0 else np.nan
        print(f"{name:28s} {len(blocks):6d} | {tj:8.2f} {tj / wj:6.0f} {dj:8.4f} | {tc:8.2f} "
              f"{tc / wc:6.0f} {dc:8.2e} {ci.report.max_limit_ratio:5.2f} | {tb:8.2f} "
              f"{tc / tb:8.3f} {tc / tj:8.3f} | {rt:7.0f}")
    print(f"{'total':28s} {'':6s} | {tot[0]:8.2f} {tot[0] / tot[1]:6.0f} {'':8s} | "
          f"{tot[2]:8.2f} {tot[2] / tot[3]:6.0f} {'':8s} {'':5s} | {tot[4]:8.2f} "
          f"{tot[2] / tot[4] if tot[4] else np.nan:8.3f} {tot[2] / tot[0]:8.3f}")
    print("x RT = program seconds per wall second of generate(); peak = max(|j|/J, |a|/A, |v|/V); "
          "bound = toppra without jerk on the cartesian path; cmp xRT = compile_program end to "
          "end, cartesian, best of --repeat")


if __name__ == "__main__":
    main()
