"""tiarapost check: feasibility of a part program along every block."""
from __future__ import annotations

from ._common import add_program_arguments, eprint, gcode_settings, load_machine

HELP = "feasibility report of a part program: stroke, pivots, singularity, clearance, feed"


def add_arguments(p):
    add_program_arguments(p)
    p.add_argument("--json", action="store_true", help="the report as one JSON document on stdout")
    p.add_argument("--html", metavar="F", default=None,
                   help="write a self-contained HTML report with plots to F")


def run(args) -> int:
    from ..check import check_program
    from ..gcode import load_program
    from ..outputs import check_output

    if args.html:
        check_output(args.html, "HTML report")   # before the check
    m = load_machine(args)
    program = load_program(args.program, gcode_settings(args, m.config))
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
