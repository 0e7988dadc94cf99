"""tiarapost ik: slide positions for one tool pose."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ._common import add_machine_argument, load_machine, print_json

HELP = "inverse kinematics: slide positions (mm from home) for a tool pose"


def add_arguments(p):
    p.add_argument("pose", nargs="+", type=float, metavar="X Y Z [NX NY NZ]",
                   help="tool tip in frame B (mm) and optionally the tool axis")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def evaluate(m, G, n) -> dict:
    """The ``ik`` document of one pose. Axes without a real root (the leg cannot reach the
    platform joint) have no pivot angles (null) and are not checked for them; a pose with
    such an axis has no Jacobian, so ``rcond`` is null."""
    from .. import kinematics as kin

    r = kin.inverse(m, G, n)
    has_root = r.reason[0] != kin.NO_ROOT
    piv = np.where(has_root[:, None], kin.pivot_angles(m, G, n, r.slides)[0], np.nan)
    viol = [{"axis": a, "kind": kin.REASONS[int(r.reason[0, a])], "by_mm": float(r.by_mm[0, a])}
            for a in range(6) if r.reason[0, a] != kin.OK]
    lim = m.limits.pivot_max_deg
    worst = np.max(np.abs(piv), axis=1)                      # NaN where there is no root
    for a in np.nonzero(has_root & (worst > lim))[0]:
        viol.append({"axis": int(a), "kind": "pivot", "by_deg": float(worst[a] - lim)})
    rcond = None
    if has_root.all():
        rcond = float(kin.conditioning(m, kin.jacobian(m, G, n, r.slides))[0])
    return {"slides": r.slides[0], "feasible": not viol, "violations": viol,
            "margins_mm": r.margin_mm[0], "pivot_angles_deg": piv,
            "pivot_margin_deg": lim - float(np.max(worst[has_root])) if has_root.any() else None,
            "rcond": rcond}


def _num(v: float) -> str:
    return f"{v:.4f}" if abs(v) < 1e6 else f"{v:.4g}"


def run(args) -> int:
    if len(args.pose) not in (3, 6):
        raise UsageError("expected X Y Z or X Y Z NX NY NZ")
    G = np.array(args.pose[:3])
    n = np.array(args.pose[3:] if len(args.pose) == 6 else [0.0, 0.0, 1.0])
    if not np.all(np.isfinite(args.pose)) or not np.any(n):
        raise UsageError("pose values must be finite and the tool axis non-zero")
    m = load_machine(args)
    doc = evaluate(m, G, n)                      # n normalised there, free of underflow
    if args.json:
        print_json(doc)
    else:
        print("slides (mm from home): " + " ".join(f"{_num(v):>9}" for v in doc["slides"]))
        for v in doc["violations"]:
            by = v.get("by_mm", v.get("by_deg"))
            unit = "mm" if "by_mm" in v else "deg"
            what = "unreachable (leg too short)" if v["kind"] == "unreachable" else v["kind"]
            print(f"  axis {v['axis']}: {what} by {_num(by)} {unit}")
        print("feasible" if doc["feasible"] else "NOT feasible")
    return 0 if doc["feasible"] else 1
