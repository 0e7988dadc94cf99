"""tiarapost sensitivity: pose errors caused by each geometric error source (thesis Table 6.1) and
the linearised error map (singular values, unobservable parameter combinations)."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..outputs import figure_format, save_figure
from ._common import add_machine_argument, load_machine, print_json

HELP = "pose error per geometric error source (Table 6.1) and the linearised error map"
DEFAULT_POSES = 300


def add_arguments(p):
    p.add_argument("program", nargs="?", metavar="PROG",
                   help="path to analyse (G-code or thesis CSV); default: the Fig. 5.14 rectangle")
    p.add_argument("--leg", type=int, default=None, metavar="I",
                   help="leg perturbed in the Table 6.1 cases (0–5; default 1, the thesis' slide 1)")
    p.add_argument("--poses", type=int, default=DEFAULT_POSES, metavar="N",
                   help=f"random reachable poses for the observability analysis (default {DEFAULT_POSES})")
    p.add_argument("--seed", type=int, default=0, help="random seed of those poses")
    p.add_argument("--plot", metavar="F", help="write a figure (PNG/SVG): case errors, singular values")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    g = p.add_argument_group("Monte Carlo (instead of the Table 6.1 analysis)")
    g.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="N trials: every one of the 54 parameters off by N(0, σ); the tool-tip "
                        "error on the path per trial")
    g.add_argument("--sigma-mm", type=float, default=0.05, metavar="MM",
                   help="σ of the length parameters (default 0.05 mm)")
    g.add_argument("--sigma-deg", type=float, default=0.05, metavar="DEG",
                   help="σ of the slide-axis directions (default 0.05°)")
    from ..scale.executor import add_executor_arguments

    add_executor_arguments(g)


def _map_doc(e, S):
    return {"rank": e["rank"], "condition": e["condition"],
            "singular_values": e["singular_values"],
            "null_space": [S.describe(v) for v in e["null_space"]],
            "gauge_residual": e["gauge_residual"],
            "weakest": [S.describe(v) for v in e["weakest"]]}


def run(args) -> int:
    from ..calibration import params as P
    from ..calibration import plan as PL
    from ..calibration import sensitivity as S

    leg = S.TABLE61_LEG if args.leg is None else args.leg
    if not 0 <= leg < 6:
        raise UsageError("--leg must be 0…5")
    if args.poses < 20:
        raise UsageError("--poses must be at least 20")
    if args.plot:
        figure_format(args.plot, "sensitivity plot")   # before the work
    m = load_machine(args)
    G, n = S.program_path(args.program, m) if args.program else S.rectangle_path()
    if args.monte_carlo is not None:
        return _monte_carlo(args, m, G, n)
    res = S.table61(m, G, n, leg)
    rank = S.ranking(res)
    path_map = S.error_map(m, G, n, 5)
    Gr, nr = PL.random_reachable(m, args.poses, np.random.default_rng(args.seed))
    maps = {d: S.error_map(m, Gr, nr, d) for d in (3, 5)}
    gain = path_map["gain"].reshape(6, 9)
    groups = {g: float(np.max(gain[:, list(ix)])) for g, ix in P.GROUPS.items()}
    doc = {
        "path": args.program or "Fig. 5.14 rectangle (reconstructed)", "samples": len(G), "leg": leg,
        "cases": [{"case": r.case, "description": r.description,
                   "max_abs": dict(zip(S.ERROR_NAMES, r.max_abs)),
                   "max_position_mm": r.max_position_mm, "max_spin_deg": r.max_spin_deg,
                   "each_leg_max_position_mm": r.all_legs_max_position_mm,
                   "thesis": dict(zip(S.ERROR_NAMES, S.THESIS_TABLE61[r.case])),
                   "converged": r.converged} for r in res],
        "ranking": [{"source": s, "max_position_mm": v} for s, v in rank],
        "gain_per_unit": {"unit": "mm of tool tip (RMS over the path) per mm or per rad",
                          "max_over_legs": groups, "per_parameter": dict(zip(P.names(), path_map["gain"]))},
        "error_map": {"path_5d": _map_doc(path_map, S),
                      "random_poses": args.poses,
                      "measure_3d": _map_doc(maps[3], S), "measure_5d": _map_doc(maps[5], S)},
    }
    if args.plot:
        _plot(args.plot, res, maps, S)
        doc["plot"] = args.plot
    if args.json:
        print_json(doc)
        return 0
    print(f"Table 6.1 cases on {doc['path']} ({len(G)} samples), leg {leg} perturbed; "
          "max |actual − programmed| (thesis value in brackets):")
    for r in res:
        a = r.max_abs
        t = S.THESIS_TABLE61[r.case]
        print(f" {r.case}  G {a[0]:8.4f} {a[1]:8.4f} {a[2]:8.4f} mm  [{t[0]:g} {t[1]:g} {t[2]:g}]"
              f"   n {a[3]:.1e} {a[4]:.1e} {a[5]:.1e}   |ΔG| {r.max_position_mm:.4f} mm"
              f" (worst leg {r.all_legs_max_position_mm.max():.4f})  {r.description}")
    print("ranking (worst first, any leg): " + " > ".join(f"{s} {v:.3f} mm" for s, v in rank))
    print("tool-tip gain per unit error (max over legs): "
          + ", ".join(f"{g} {v:.3g}" + (" mm/rad" if g == "slide_axis" else " mm/mm")
                      for g, v in groups.items()))
    for d in (3, 5):
        e = maps[d]
        print(f"{d}-D measurements on {args.poses} random poses: rank {e['rank']}/54, "
              f"condition {e['condition']:.3g}, {len(e['null_space'])} null direction(s) "
              f"(= rotations of the platform joints about the tool tip: residual {e['gauge_residual']:.1e})")
        print("   weakest: " + "; ".join(" ".join(f"{w:+.2f}·{nm}" for nm, w in S.describe(v, 4))
                                         for v in e["weakest"][:2]))
    print(f"this path alone (5-D): rank {path_map['rank']}/54, condition {path_map['condition']:.3g}")
    return 0


def _plot(path, res, maps, S):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.5))
    cases = [r.case for r in res]
    ours = [max(r.max_position_mm, 1e-12) for r in res]
    thesis = [max(S.THESIS_TABLE61[c][:3]) for c in cases]
    x = np.arange(len(cases))
    a1.bar(x - 0.2, ours, 0.4, label="ours: max |ΔG|")
    a1.bar(x + 0.2, thesis, 0.4, label="thesis Table 6.1: max component")
    a1.set_yscale("log")
    a1.set_xticks(x, [str(c) for c in cases])
    a1.set_xlabel("case")
    a1.set_ylabel("max tool-tip error (mm)")
    a1.legend()
    for d, e in maps.items():
        a2.semilogy(e["singular_values"] / e["singular_values"][0], ".-", label=f"{d}-D measurements")
    a2.set_xlabel("index")
    a2.set_ylabel("σ / σ_max (scaled identification Jacobian)")
    a2.legend()
    fig.tight_layout()
    try:
        save_figure(fig, path, "sensitivity plot", dpi=110)
    finally:
        plt.close(fig)


def _monte_carlo(args, m, G, n) -> int:
    from ..scale.executor import executor_from_args
    from ..scale.montecarlo import MonteCarloSpec, monte_carlo

    spec = MonteCarloSpec(args.monte_carlo, args.sigma_mm, args.sigma_deg, args.seed)
    with executor_from_args(args) as ex:
        doc = monte_carlo(m, G, n, spec, ex)
    doc["path"] = args.program or "Fig. 5.14 rectangle (reconstructed)"
    if args.json:
        print_json(doc)
        return 0
    e, a = doc["max_position_error_mm"], doc["max_axis_error_deg"]
    print(f"{spec.trials} trials on {doc['path']} ({doc['samples']} samples), every parameter "
          f"off by N(0, {spec.sigma_mm:g} mm / {spec.sigma_deg:g}°):")
    print(f"  max tool-tip error over the path: mean {e['mean']:.4f}, 95 % {e['p95']:.4f}, "
          f"worst {e['max']:.4f} mm")
    print(f"  max tool-axis error: mean {a['mean']:.4f}, 95 % {a['p95']:.4f}, "
          f"worst {a['max']:.4f}°" + ("" if doc["all_converged"] else
                                      " (FK did not converge everywhere)"))
    return 0
