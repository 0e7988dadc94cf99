"""tiarapost plot F.mcap -o F.png: six-axis jerk/acceleration/velocity/position profiles of a
setpoint stream, or commanded vs actual and following error of a ``play --log`` run log."""
from __future__ import annotations

from ._common import add_machine_argument

HELP = ("plot a setpoint stream's six-axis profiles (thesis Figs 5.10-5.13 style), or a run "
        "log's commanded vs actual positions and following error, to PNG/SVG")


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap",
                        help="setpoint stream written by compile, or a run log of play --log")
    parser.add_argument("-o", "--output", metavar="F.png", required=True,
                        help="image to write; format from the extension (.png, .svg, .pdf)")
    parser.add_argument("--what", default="jerk,acceleration,velocity,position",
                        help="comma-separated panels of a stream (default: %(default)s)")
    add_machine_argument(parser)
    parser.epilog = "--machine draws that machine file's jerk/acceleration/velocity peaks."


def run(args) -> int:
    from ..outputs import figure_format
    from ..report.profiles import parse_what, plot_profiles
    from ..runtime.logread import is_run_log, read_run_log
    from ..stream import open_stream
    from ._common import load_machine
    from .info import readable

    what = parse_what(args.what)
    figure_format(args.output, "plot")   # before reading the stream
    limits = None
    if args.machine is not None:
        d = load_machine(args).config.dynamics
        limits = {"jerk": d.jerk_mm_s3, "acceleration": d.accel_mm_s2, "velocity": d.vel_mm_s}
    path = readable(args.stream)
    if is_run_log(path):
        from ..report.runlog_plot import plot_run_log

        plot_run_log(read_run_log(path), args.output)
    else:
        with open_stream(path) as r:
            plot_profiles(r, args.output, what, limits=limits,
                          title=f"{r.meta.program_name} ({r.duration_s:.3f} s)")
    print(f"wrote {args.output}")
    return 0
