"""tiarapost plot F.mcap -o F.png: six-axis jerk/acceleration/velocity/position profiles."""
from __future__ import annotations

HELP = "plot a setpoint stream's six-axis profiles (thesis Figs 5.10-5.13 style) to PNG/SVG"


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap", help="setpoint stream written by compile")
    parser.add_argument("-o", "--output", metavar="F.png", required=True,
                        help="image to write; format from the extension (.png, .svg, .pdf)")
    parser.add_argument("--what", default="jerk,acceleration,velocity,position",
                        help="comma-separated panels (default: %(default)s)")


def run(args) -> int:
    from ..outputs import figure_format
    from ..report.profiles import parse_what, plot_profiles
    from ..stream import open_stream
    from .info import readable

    what = parse_what(args.what)
    figure_format(args.output, "plot")   # before reading the stream
    with open_stream(readable(args.stream)) as r:
        plot_profiles(r, args.output, what, title=f"{r.meta.program_name} ({r.duration_s:.3f} s)")
    return 0
