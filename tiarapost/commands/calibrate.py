"""tiarapost calibrate: identify the geometric parameters from measured poses and write a
calibrated machine file; or (--monte-carlo N) simulate N calibrations to see how well a
measurement plan identifies the machine (serial or on Dask: docs/scale-out.md)."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..outputs import check_output
from ._common import add_machine_argument, load_machine, print_json

HELP = "identify per-leg kinematic parameters from measured poses; write a calibrated machine file"


def add_arguments(p):
    p.add_argument("measurements", metavar="MEAS.csv", nargs="?",
                   help="CSV: l0..l5 (mm from home), x,y,z (measured tool tip), optional nx,ny,nz")
    p.add_argument("-o", "--output", metavar="FILE",
                   help="calibrated machine file (TOML) to write (required with MEAS.csv)")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    g = p.add_argument_group("Monte Carlo (simulated measurements instead of MEAS.csv)")
    g.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="N simulated calibrations: a machine off by the Table 6.1 errors, "
                        "noisy measurements of a planned pose set, identification; the "
                        "distribution of the errors left")
    g.add_argument("--poses", type=int, default=50, metavar="N",
                   help="planned measurement poses per calibration (default 50)")
    g.add_argument("--noise-mm", type=float, default=0.01, metavar="MM",
                   help="measurement noise σ of each tool-tip coordinate (default 0.01 mm)")
    g.add_argument("--dofs", type=int, choices=(3, 5), default=5,
                   help="5: tool tip and axis measured (default); 3: the tool tip only")
    g.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    from ..scale.executor import add_executor_arguments

    add_executor_arguments(g)


def run(args) -> int:
    if args.monte_carlo is not None:
        return _monte_carlo(args)
    if not args.measurements or not args.output:
        raise UsageError("calibrate needs MEAS.csv and -o FILE (or --monte-carlo N)")
    from ..calibration import params as P
    from ..calibration.identify import identify
    from ..calibration.io import machine_source_path, read_measurements, write_machine_file

    check_output(args.output, "machine file")   # before the identification
    meas = read_measurements(args.measurements)
    if len(meas.G) < 12:
        raise UsageError(f"{args.measurements}: {len(meas.G)} poses; at least 12 are needed")
    m0 = load_machine(args)
    cal = identify(m0, meas)
    comment = (f"identified by tiarapost calibrate from {args.measurements}: {cal.n_poses} poses, "
               f"{cal.dofs}-D, RMS residual {cal.rms_before_mm:.4g} -> {cal.rms_after_mm:.4g} mm")
    write_machine_file(args.output, machine_source_path(args.machine), cal.machine, comment)
    names = P.names()
    units = [P.UNITS[i % P.PER_LEG] for i in range(P.N_PARAMS)]
    doc = {
        "output": args.output, "poses": cal.n_poses, "dofs": cal.dofs,
        "iterations": cal.iterations, "rank": cal.rank, "condition": cal.condition,
        "residual_rms_mm": {"before": cal.rms_before_mm, "after": cal.rms_after_mm},
        "residual_max_mm": {"before": cal.max_before_mm, "after": cal.max_after_mm},
        "leg_residual_rms_mm": {"before": cal.leg_rms_before_mm, "after": cal.leg_rms_after_mm},
        "sigma0_mm": cal.sigma0_mm,
        "unobservable": [[(names[i], float(v[i])) for i in np.argsort(-np.abs(v))[:6]]
                         for v in cal.null_space],
        "parameters": [{"name": nm, "unit": u, "change": float(t), "sigma": float(s),
                        "identifiable": bool(ok)}
                       for nm, u, t, s, ok in zip(names, units, cal.theta, cal.sigma, cal.identifiable)],
    }
    if args.json:
        print_json(doc)
        return 0
    print(f"{cal.n_poses} poses, {cal.dofs}-D measurements; {cal.iterations} iterations; "
          f"rank {cal.rank}/54, condition {cal.condition:.3g}")
    print(f"pose residual RMS {cal.rms_before_mm:.4g} -> {cal.rms_after_mm:.4g} mm "
          f"(max {cal.max_before_mm:.4g} -> {cal.max_after_mm:.4g}); leg residual RMS "
          f"{cal.leg_rms_before_mm:.4g} -> {cal.leg_rms_after_mm:.4g} mm; σ̂ = {cal.sigma0_mm:.3g} mm")
    print(f"{len(cal.null_space)} unobservable combination(s) fixed at the reference values "
          "(rotations of the platform joints about the tool tip); parameters marked * are "
          "individually identifiable:")
    for nm, u, t, s, ok in zip(names, units, cal.theta, cal.sigma, cal.identifiable):
        f, k = (1e3, "mrad") if u == "rad" else (1.0, "mm")
        print(f"  {nm:10s} {'*' if ok else ' '} {t * f:+10.5f} ± {s * f:.5f} {k}")
    print(f"wrote {args.output}")
    return 0


def _monte_carlo(args) -> int:
    from ..scale.calibration_mc import CalibrationMCSpec, calibration_monte_carlo, table
    from ..scale.executor import executor_from_args
    from ._common import tty_progress

    if args.measurements or args.output:
        raise UsageError("--monte-carlo simulates its measurements and writes no machine file: "
                         "give no MEAS.csv and no -o")
    spec = CalibrationMCSpec(args.monte_carlo, args.poses, args.noise_mm, args.dofs, args.seed)
    m = load_machine(args)
    with executor_from_args(args) as ex:
        doc = calibration_monte_carlo(m, spec, ex, progress=tty_progress("calibration trials"))
    if args.json:
        print_json(doc)
    else:
        print(table(doc))
    return 0
