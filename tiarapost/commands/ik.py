"""tiarapost ik: slide positions for one tool pose."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ._common import add_machine_argument, eprint, load_machine, print_json

HELP = "inverse kinematics: slide positions (mm from home) for a tool pose"


def add_arguments(p):
    p.add_argument("pose", nargs="+", type=float, metavar="X Y Z [NX NY NZ]",
                   help="tool tip in frame B (mm) and optionally the tool axis")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def evaluate(m, G, n) -> dict:
    from .. import kinematics as kin

    r = kin.inverse(m, G, n)
    piv = kin.pivot_angles(m, G, n, r.slides)[0]
    viol = [{"axis": a, "kind": kin.REASONS[int(r.reason[0, a])], "by_mm": float(r.by_mm[0, a])}
            for a in range(6) if r.reason[0, a] != kin.OK]
    lim = m.limits.pivot_max_deg
    for a in range(6):
        worst = float(np.max(np.abs(piv[a])))
        if worst > lim:
            viol.append({"axis": a, "kind": "pivot", "by_deg": worst - lim})
    J = kin.jacobian(m, G, n, r.slides)
    return {"slides": r.slides[0], "feasible": not viol, "violations": viol,
            "margins_mm": r.margin_mm[0], "pivot_angles_deg": piv,
            "pivot_margin_deg": lim - np.max(np.abs(piv)),
            "rcond": float(kin.conditioning(m, J)[0])}


def run(args) -> int:
    if len(args.pose) not in (3, 6):
        raise UsageError("expected X Y Z or X Y Z NX NY NZ")
    G = np.array(args.pose[:3])
    n = np.array(args.pose[3:] if len(args.pose) == 6 else [0.0, 0.0, 1.0])
    if not np.all(np.isfinite(args.pose)) or np.linalg.norm(n) == 0:
        raise UsageError("pose values must be finite and the tool axis non-zero")
    m = load_machine(args)
    doc = evaluate(m, G, n / np.linalg.norm(n))
    if args.json:
        print_json(doc)
    else:
        eprint("slides (mm from home): " + " ".join(f"{v:9.4f}" for v in doc["slides"]))
        for v in doc["violations"]:
            by = v.get("by_mm", v.get("by_deg"))
            unit = "mm" if "by_mm" in v else "deg"
            eprint(f"  axis {v['axis']}: {v['kind']} by {by:.4f} {unit}")
        eprint("feasible" if doc["feasible"] else "NOT feasible")
    return 0 if doc["feasible"] else 1
