"""tiarapost batch compile|check PROGS…: many programs at once, serially or on Dask."""
from __future__ import annotations

import os

from ._common import add_machine_argument, add_reading_arguments, print_json, tty_progress

HELP = "compile or check many programs (nightly verification), in this process or on Dask"

#: the reading options (``add_reading_arguments``) given to every program's check or compile as
#: they are (dest, flag, a file or directory whose path is made absolute for the workers)
PASSED = (("setup", "--setup", True), ("tool_table", "--tool-table", True),
          ("tool_table_units", "--tool-table-units", False),
          ("subroutine_path", "--subroutine-path", True),
          ("chordal_tolerance", "--chordal-tolerance", False))


def add_arguments(p) -> None:
    from ..scale.executor import add_executor_arguments

    p.add_argument("action", choices=("compile", "check"), help="what to do with each program")
    p.add_argument("programs", nargs="+", metavar="PROG", help="part programs")
    p.add_argument("-o", "--output-dir", metavar="DIR",
                   help="compile: write DIR/<program>.mcap for each program (required)")
    p.add_argument("--interpolation", choices=("cartesian", "joint"), default=None,
                   help="compile: interpolation mode (default: compile's)")
    p.add_argument("--path-tolerance", type=float, metavar="MM",
                   help="compile: the corner tolerance of G64 without P (default: compile's)")
    add_machine_argument(p)
    add_reading_arguments(p)
    add_executor_arguments(p)
    p.add_argument("--json", action="store_true", help="the summary as one JSON document")


def run(args) -> int:
    from ..errors import UsageError
    from ..scale import batch
    from ..scale.executor import executor_from_args

    if args.action == "compile":
        if not args.output_dir:
            raise UsageError("batch compile needs -o DIR")
        if not os.path.isdir(args.output_dir):
            raise UsageError(f"-o {args.output_dir}: no such directory")
        bad = batch.clashes(args.programs)
        if bad:
            raise UsageError("programs would write the same stream: " + "; ".join(bad))
    extra = []
    if args.machine:
        extra += ["--machine", os.path.abspath(args.machine)]
    if args.interpolation and args.action == "compile":
        extra += ["--interpolation", args.interpolation]
    if args.path_tolerance is not None and args.action == "compile":
        extra += ["--path-tolerance", repr(args.path_tolerance)]
    for dest, flag, is_path in PASSED:
        value = getattr(args, dest)
        for v in value if isinstance(value, list) else [] if value is None else [value]:
            extra += [flag, os.path.abspath(v) if is_path else str(v)]
    items = batch.items(args.action, args.programs, args.output_dir, tuple(extra))
    with executor_from_args(args) as ex:
        shown = tty_progress(f"batch {args.action}")
        results = list(ex.map(batch.run_item, items, progress=shown))
    doc = batch.summarize(results)
    if args.json:
        print_json(doc)
    else:
        print(batch.table(doc))
    return max((r.exit_code for r in results), default=0)
