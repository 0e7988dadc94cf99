"""tiarapost check: feasibility of a part program along every block."""
from __future__ import annotations

from ._common import (add_blocks_arguments, add_program_arguments, gcode_settings,
                      load_machine, print_json, write_blocks_json)

HELP = "feasibility report of a part program: stroke, pivots, singularity, clearance, feed"


def add_arguments(p):
    add_program_arguments(p)
    p.add_argument("--json", action="store_true",
                   help="the report as one JSON document on stdout: a summary (worst margins, "
                        "counts, the blocks with violations or warnings); every block with "
                        "--blocks")
    add_blocks_arguments(p)
    p.add_argument("--html", metavar="F", default=None,
                   help="write a self-contained HTML report with plots to F")


def run(args) -> int:
    from ..blocktable import load_program_compact
    from ..check import check_program
    from ..check.placement import placement_of
    from ..outputs import check_output

    if args.html:
        check_output(args.html, "HTML report")   # before the check
    if args.blocks_json:
        check_output(args.blocks_json, "per-block JSON")
    m = load_machine(args)
    program = load_program_compact(args.program, gcode_settings(args, m.config))
    report = check_program(m, program.blocks)
    placement = placement_of(m, report)
    written = []
    if args.html:
        from ..report.html import write_html

        write_html(report, m, args.html, program_name=str(args.program), placement=placement)
        written.append(args.html)
    if args.blocks_json:
        write_blocks_json(args.blocks_json, (b.to_dict() for b in report.blocks))
        written.append(args.blocks_json)
    if args.json:
        print_json({**report.to_dict(args.blocks),
                    "placement": placement and placement.to_dict()})
        return report.return_code
    print(f"{args.program}:")
    print(report.table())
    if placement:
        print(placement.text())
    for path in written:
        print(f"wrote {path}")
    return report.return_code
