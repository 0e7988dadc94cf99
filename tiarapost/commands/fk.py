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
    if args.json:
        print_json(doc)
    else:
        eprint("G = " + " ".join(f"{v:.6f}" for v in doc["G"]) + "   n = "
               + " ".join(f"{v:.6f}" for v in doc["n"]))
        eprint(f"{doc['iterations']} iterations, residual {doc['residual_mm']:.2e} mm")
    return 0 if doc["converged"] else 1
