"""tiarapost workspace: reachable tool-tip extents for one tool axis, or the 5-axis atlas over a
set of orientations (--orientations; serial or on Dask: docs/scale-out.md)."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..outputs import figure_format
from ._common import add_machine_argument, load_machine, print_json, tty_progress

HELP = ("compute the workspace for a tool axis (extents; XY and 3-D plots), or the atlas over "
        "many orientations (--orientations)")


def add_arguments(p):
    p.add_argument("--n", nargs=3, type=float, default=[0.0, 0.0, 1.0],
                   metavar=("NX", "NY", "NZ"), help="tool axis (default 0 0 1)")
    p.add_argument("--step", type=float, default=None, metavar="MM", help="grid step (mm)")
    p.add_argument("--plot", metavar="FILE", help="write the XY and 3-D views (PNG/SVG)")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    g = p.add_argument_group("atlas (positions × orientations)")
    g.add_argument("--orientations", metavar="TILT_MAX[:TILT_STEP[:AZ_STEP]]",
                   help="evaluate every tool axis tilted up to TILT_MAX° from Z_B, at TILT_STEP° "
                        "(default 10) and azimuth AZ_STEP° (default 45), e.g. 30:5:15")
    g.add_argument("--part", nargs=6, type=float, metavar=("X0", "Y0", "Z0", "X1", "Y1", "Z1"),
                   help="a part's box (mm, frame B): which orientations reach all of it")
    g.add_argument("--atlas", metavar="F.npz", help="write the reduced atlas arrays here")
    g.add_argument("--atlas-chunks", metavar="DIR",
                   help="write the full atlas (a bit per pose) as one .npz per orientation chunk")
    from ..scale.executor import add_executor_arguments

    add_executor_arguments(g)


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
    if args.orientations is not None:
        return _atlas(args, m, step)
    ws = ws_mod.compute(m, n, step, progress=tty_progress("workspace"))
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


MM3_PER_M3 = 1e9


def parse_orientations(text: str) -> tuple[float, float, float]:
    """``"30:5:15"`` → (30, 5, 15); missing parts take the defaults (10° tilt, 45° azimuth)."""
    parts = text.split(":")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise UsageError(f"--orientations {text!r}: expected TILT_MAX[:TILT_STEP[:AZ_STEP]] "
                         "in degrees") from None
    if not 1 <= len(vals) <= 3:
        raise UsageError(f"--orientations {text!r}: expected 1 to 3 numbers")
    return tuple(vals + [10.0, 45.0][len(vals) - 1:])


def _atlas(args, m, step) -> int:
    from ..outputs import check_output
    from ..scale.atlas import AtlasSpec, compute_atlas, plot_atlas
    from ..scale.executor import executor_from_args

    tmax, tstep, astep = parse_orientations(args.orientations)
    spec = AtlasSpec(step_mm=step, tilt_max_deg=tmax, tilt_step_deg=tstep,
                     azimuth_step_deg=astep, part=tuple(args.part) if args.part else None)
    if args.atlas:
        check_output(args.atlas, "atlas")
    with executor_from_args(args) as ex:
        atlas = compute_atlas(m, spec, ex, chunk_dir=args.atlas_chunks,
                              progress=tty_progress(f"atlas ({spec.poses:,} poses)"))
    doc = atlas.summary()
    if args.atlas:
        atlas.save(args.atlas)
        doc["atlas"] = args.atlas
    if args.plot:
        plot_atlas(atlas, args.plot)
        doc["plot"] = args.plot
    if args.json:
        print_json(doc)
        return 0
    v = doc["volume_mm3"]
    print(f"{doc['orientations']} orientations × {doc['positions']:,} positions = "
          f"{doc['poses']:,} poses (step {step:g} mm)")
    print(f"reachable volume per orientation {v['min'] / MM3_PER_M3:.3f} … "
          f"{v['max'] / MM3_PER_M3:.3f} m³; "
          f"{doc['all_orientations_points']:,} positions reachable with every orientation")
    from ..scale.atlas import MARGINS

    print("smallest margins over the reachable poses: " + "; ".join(
        f"{label} {mg['min']:.4g}" + (f" ({mg['negative_points']:,} positions < 0)"
                                      if mg["negative_points"] else "")
        for (field, label), mg in ((fl, doc["margins"][fl[0]]) for fl in MARGINS)
        if mg["min"] is not None))
    if "part" in doc:
        pt = doc["part"]
        print(f"part box {pt['box_mm']}: {pt['feasible_orientations']} of {doc['orientations']} "
              f"orientations reach all of it (largest tilt {pt['largest_feasible_tilt_deg']}°)")
    return 0
