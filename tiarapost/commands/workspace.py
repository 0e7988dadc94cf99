"""tiarapost workspace: reachable tool-tip extents for one tool axis."""
from __future__ import annotations

import sys

import numpy as np

from ..errors import UsageError
from ..outputs import figure_format
from ._common import add_machine_argument, load_machine, print_json

HELP = "compute the workspace for a tool axis (extents; XY and 3-D plots)"


def add_arguments(p):
    p.add_argument("--n", nargs=3, type=float, default=[0.0, 0.0, 1.0],
                   metavar=("NX", "NY", "NZ"), help="tool axis (default 0 0 1)")
    p.add_argument("--step", type=float, default=None, metavar="MM", help="grid step (mm)")
    p.add_argument("--plot", metavar="FILE", help="write the XY and 3-D views (PNG/SVG)")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def run(args) -> int:
    from .. import workspace as ws_mod

    n = np.asarray(args.n, float)
    step = ws_mod.DEFAULT_STEP_MM if args.step is None else args.step
    if not np.all(np.isfinite(n)) or np.linalg.norm(n) == 0 or n[2] <= 0:
        raise UsageError("--n must be a finite vector with NZ > 0")
    if not (np.isfinite(step) and 1.0 <= step <= 500.0):
        raise UsageError("--step must be between 1 and 500 mm")
    if args.plot:
        figure_format(args.plot, "workspace plot")   # before the seconds of computing
    m = load_machine(args)

    def progress(done, total):
        if sys.stderr.isatty():
            sys.stderr.write(f"\rworkspace: {100 * done // total:3d}%")
            if done == total:
                sys.stderr.write("\n")

    ws = ws_mod.compute(m, n, step, progress=progress)
    z0 = ws_mod.lowest_z(m, 0.0, 0.0, n)
    doc = {**ws.extents(), "points": int(len(ws.points)), "step_mm": step,
           "n": ws.n, "z_start_at_xy0": z0}
    if args.plot:
        ws_mod.plot(ws, args.plot)
        doc["plot"] = args.plot
    if args.json:
        print_json(doc)
    else:
        for a in "xyz":
            print(f"{a}: {doc[a][0]:8.1f} … {doc[a][1]:8.1f} mm" if doc[a] else f"{a}: empty")
        print(f"{doc['points']} reachable grid points (step {step:g} mm); "
              f"workspace starts at Z = {z0:.1f} mm on the Z_B axis")
    return 0
