"""tiarapost check: feasibility of a part program along every block."""
from __future__ import annotations

import numpy as np

from ..errors import UsageError
from ._common import add_machine_argument, eprint, load_machine

HELP = "feasibility report of a part program: stroke, pivots, singularity, clearance, feed"


def add_arguments(p):
    p.add_argument("program", metavar="PROG", help="part program (G-code, or thesis block .csv)")
    add_machine_argument(p)
    p.add_argument("--json", action="store_true", help="the report as one JSON document on stdout")
    p.add_argument("--html", metavar="F", default=None,
                   help="write a self-contained HTML report with plots to F")
    p.add_argument("--start", nargs="+", type=float, metavar="X Y Z [NX NY NZ]", default=None,
                   help="start pose of the program (default: the machine file's start pose)")


def _start(values):
    if values is None:
        return None, None
    if len(values) not in (3, 6) or not np.all(np.isfinite(values)):
        raise UsageError("--start expects X Y Z or X Y Z NX NY NZ (finite numbers)")
    n = values[3:] if len(values) == 6 else None
    if n is not None and np.linalg.norm(n) == 0:
        raise UsageError("--start: the tool axis must be non-zero")
    return tuple(values[:3]), (tuple(n) if n is not None else None)


def run(args) -> int:
    from ..check import check_program
    from ..gcode import GcodeSettings, load_program

    start_G, start_n = _start(args.start)
    m = load_machine(args)
    settings = GcodeSettings.from_machine(m.config, start_G=start_G, start_n=start_n)
    program = load_program(args.program, settings)
    report = check_program(m, program.blocks)
    eprint(f"{args.program}:")
    eprint(report.table())
    if args.html:
        from ..report.html import write_html

        write_html(report, m, args.html, program_name=str(args.program))
        eprint(f"wrote {args.html}")
    if args.json:
        import sys

        sys.stdout.write(report.to_json() + "\n")
    return report.return_code
