"""tiarapost calibration-plan: choose well-conditioned measurement poses."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ..outputs import check_output
from ._common import add_machine_argument, load_machine, print_json

HELP = "choose a well-conditioned set of reachable measurement poses (greedy D-optimal)"


def add_arguments(p):
    p.add_argument("-n", "--count", type=int, default=50, metavar="N", help="poses (default 50)")
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="pose CSV to write: x,y,z,nx,ny,nz,l0..l5 (nominal slides)")
    p.add_argument("--dofs", type=int, choices=(3, 5), default=5,
                   help="what will be measured: 3 = tool tip, 5 = tip and axis (default 5)")
    p.add_argument("--max-tilt", type=float, default=None, metavar="DEG",
                   help="largest tool tilt from +z (default 25)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the candidate poses")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")


def run(args) -> int:
    from ..calibration import params as P
    from ..calibration import plan as PL
    from ..calibration.io import write_poses

    tilt = PL.MAX_TILT_DEG if args.max_tilt is None else args.max_tilt
    if not 0.0 <= tilt <= 60.0:
        raise UsageError("--max-tilt must be 0…60 degrees")
    need = 54 // args.dofs + 1
    if not need <= args.count <= PL.N_CANDIDATES:
        raise UsageError(f"-n must be {need}…{PL.N_CANDIDATES} for {args.dofs}-D measurements")
    check_output(args.output, "poses")   # before the planning
    m = load_machine(args)
    G, n, lam = PL.plan(m, args.count, np.random.default_rng(args.seed), dofs=args.dofs,
                        max_tilt_deg=tilt)
    write_poses(args.output, G, n, lam)
    H = P.pose_jacobian(m, G, n, lam, dofs=args.dofs).reshape(-1, P.N_PARAMS) / P.scale()
    s = np.linalg.svd(H, compute_uv=False)
    from ..calibration.identify import RANK_RTOL

    kept = s[s > RANK_RTOL * s[0]]
    doc = {"output": args.output, "poses": args.count, "dofs": args.dofs, "rank": len(kept),
           "condition": float(kept[0] / kept[-1]), "max_tilt_deg": tilt}
    if args.json:
        print_json(doc)
    else:
        print(f"wrote {args.count} poses to {args.output}: rank {len(kept)}/54, "
              f"condition {doc['condition']:.3g} ({args.dofs}-D)")
    return 0
