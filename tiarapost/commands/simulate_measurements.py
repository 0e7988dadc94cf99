"""tiarapost simulate-measurements: synthetic laser-tracker measurements of planned poses on a
"true" machine (optionally creating that machine by random perturbation)."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..outputs import check_output
from ._common import add_machine_argument, load_machine, print_json

HELP = "simulate measurements of planned poses on a (perturbed) true machine"


def add_arguments(p):
    p.add_argument("poses", metavar="poses.csv", help="planned poses (calibration-plan output)")
    p.add_argument("--truth", required=True, metavar="TRUE.toml", help="the true machine file")
    p.add_argument("--perturb", nargs=3, type=float, default=None,
                   metavar=("JOINT_MM", "LEG_MM", "SLIDE_DEG"),
                   help="first WRITE --truth as the nominal machine with every joint coordinate, "
                        "leg length and slide axis off by these magnitudes, random signs "
                        "(Table 6.1: 0.05 1 1)")
    p.add_argument("--noise", type=float, required=True, metavar="MM",
                   help="measurement noise σ per tip coordinate (axis: MM/100 per component)")
    p.add_argument("--no-axis", action="store_true", help="3-D measurements (no nx,ny,nz)")
    p.add_argument("-o", "--output", required=True, metavar="MEAS.csv")
    p.add_argument("--seed", type=int, default=0)
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def run(args) -> int:
    from ..calibration.io import machine_source_path, read_poses, write_machine_file, \
        write_measurements
    from ..calibration.measure import perturbed_machine, simulate
    from ..machine import load_machine as load_file

    if not (np.isfinite(args.noise) and args.noise >= 0):
        raise UsageError("--noise must be ≥ 0")
    check_output(args.output, "measurements")   # before the work
    if args.perturb:
        check_output(args.truth, "true machine file")
    rng = np.random.default_rng(args.seed)
    m = load_machine(args)
    if args.perturb:
        j, L, s = args.perturb
        if not all(np.isfinite(v) and v >= 0 for v in args.perturb):
            raise UsageError("--perturb magnitudes must be ≥ 0")
        truth = perturbed_machine(m, rng, joint_mm=j, leg_mm=L, slide_deg=s)
        write_machine_file(args.truth, machine_source_path(args.machine), truth,
                           f"synthetic true machine: perturbation {j} mm, {L} mm, {s} deg, "
                           f"seed {args.seed}")
    truth = load_file(args.truth)
    G, n, lam = read_poses(args.poses)
    meas = simulate(m, truth, G, n, args.noise, rng, slides=lam, axis=not args.no_axis)
    write_measurements(args.output, meas)
    err = np.linalg.norm(meas.G - G, axis=1)
    doc = {"output": args.output, "poses": len(G), "truth": args.truth, "noise_mm": args.noise,
           "dofs": meas.dofs, "max_deviation_mm": float(err.max())}
    if args.json:
        print_json(doc)
    else:
        print(f"wrote {len(G)} {meas.dofs}-D measurements to {args.output}; the true machine "
              f"misses the planned poses by up to {err.max():.4g} mm")
    return 0
