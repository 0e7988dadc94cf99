"""tiarapost fk: tool pose for six slide positions."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ._common import add_machine_argument, eprint, load_machine, print_json

HELP = "forward kinematics: tool pose for six slide positions (mm from home)"


def add_arguments(p):
    p.add_argument("slides", nargs=6, type=float, metavar="L", help="L0 … L5, mm from home")
    p.add_argument("--guess", nargs=6, type=float, metavar=("X", "Y", "Z", "NX", "NY", "NZ"),
                   help="start pose of the Newton iteration (default: the machine's start pose)")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def run(args) -> int:
    vals = list(args.slides) + list(args.guess or [])
    if not np.all(np.isfinite(vals)):
        raise UsageError("values must be finite")
    from .. import kinematics as kin

    m = load_machine(args)
    gG = gn = None
    if args.guess:
        gG, gn = np.array(args.guess[:3]), np.array(args.guess[3:])
        if np.linalg.norm(gn) == 0:
            raise UsageError("the guess tool axis must be non-zero")
    r = kin.forward(m, np.array(args.slides), gG, gn)
    doc = {"G": r.G[0], "n": r.n[0], "spin_deg": float(r.spin_deg[0]),
           "iterations": int(r.iterations[0]), "residual_mm": float(r.residual_mm[0]),
           "converged": bool(r.converged[0])}
    if not doc["converged"]:
        doc["error"] = _not_converged(m, args.slides, doc)
    if args.json:
        print_json(doc)
    elif doc["converged"]:
        print("G = " + " ".join(f"{v:.6f}" for v in doc["G"]) + "   n = "
              + " ".join(f"{v:.6f}" for v in doc["n"]))
        print(f"{doc['iterations']} iterations, residual {doc['residual_mm']:.2e} mm")
    else:
        eprint(f"tiarapost fk: {doc['error']}")
        eprint("  last iterate (not a solution): G = " + " ".join(f"{v:.3f}" for v in doc["G"])
               + "   n = " + " ".join(f"{v:.4f}" for v in doc["n"]))
    return 0 if doc["converged"] else 1


def _not_converged(m, slides, doc) -> str:
    from ..kinematics import FK_CONVERGED_MM

    msg = (f"did not converge after {doc['iterations']} iterations, residual "
           f"{doc['residual_mm']:.4g} mm (> {FK_CONVERGED_MM:g} mm): no tool pose with these "
           "leg lengths was found from the start pose; the slides may be outside the "
           "workspace, or try --guess near the expected pose")
    lam = np.asarray(slides, dtype=float)
    out = [i for i in range(6) if not 0.0 <= lam[i] <= m.stroke[i]]
    if out:
        msg += "; outside the stroke: " + ", ".join(
            f"axis {i} ({lam[i]:g} not in [0, {m.stroke[i]:g}] mm)" for i in out)
    return msg
