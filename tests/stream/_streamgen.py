"""Synthetic setpoint streams for the stream tests: exact cubic integration of a bang-bang
jerk profile (so positions are continuous with velocities, velocities with accelerations, to
the trapezoidal-rule bounds). Physically plausible: the motion runs in whole jerk cycles
(+, −, −, + over 4·phase samples, after which velocity and acceleration are back to zero;
every other cycle mirrored, so the slides go back and forth) and then holds, so every stream
starts and ends at rest as verify requires."""
from __future__ import annotations

import numpy as np

from tiarapost.samples import SampleChunk
from tiarapost.stream import StreamMeta

T_S = 0.0003
J_PEAK, A_PEAK, V_PEAK = 4e5, 1e4, 600.0
AXIS_SCALE = np.array([1.0, -1.0, 0.5, -0.5, 0.25, 1.0])
POSITION_RANGE_MM = ((-1000.0, 1000.0),) * 6
"""Travel range of the synthetic streams (they stay within ±36.5 mm)."""


def sample_chunks(n_samples: int, chunk: int = 5000, blocks: int = 7, jerk: float = 2e5,
                  phase: int = 150, k_start: int = 0):
    """Yield SampleChunks of an exactly integrated piecewise-constant-jerk motion that starts
    at rest, runs as many whole jerk cycles as fit before the last sample, then holds."""
    p, v, a = np.zeros(6), np.zeros(6), np.zeros(6)
    cycle = 4 * phase
    k_stop = (max(n_samples - 1, 0) // cycle) * cycle   # last sample of the motion: at rest
    per = max(1, -(-n_samples // blocks))
    k0 = 0
    while k0 < n_samples:
        n = min(chunk, n_samples - k0)
        k = np.arange(k0, k0 + n)
        sign = (np.array([1.0, -1.0, -1.0, 1.0])[(k // phase) % 4] * (k < k_stop)
                * np.where((k // cycle) % 2, -1.0, 1.0))   # there and back again
        j = sign[:, None] * jerk * AXIS_SCALE
        A = a + np.concatenate([np.zeros((1, 6)), np.cumsum(j[:-1] * T_S, axis=0)])
        dv = A * T_S + j * T_S ** 2 / 2
        V = v + np.concatenate([np.zeros((1, 6)), np.cumsum(dv[:-1], axis=0)])
        dp = V * T_S + A * T_S ** 2 / 2 + j * T_S ** 3 / 6
        P = p + np.concatenate([np.zeros((1, 6)), np.cumsum(dp[:-1], axis=0)])
        p, v, a = P[-1] + dp[-1], V[-1] + dv[-1], A[-1] + j[-1] * T_S
        blk = (k // per).astype(np.int32)
        G = np.stack([k * 1e-3, -k * 2e-3, 1959.0 + 0 * k], axis=1)
        nn = np.tile([0.0, 0.0, 1.0], (n, 1))
        yield SampleChunk(k_start + k0, P, V, A, j, blk, 3 * blk + 1, G, nn)
        k0 += n


def stored(ref: dict) -> dict:
    """``ref``'s fields as the stream stores them: on the format's grid (schema.QUANTUM)."""
    from tiarapost.stream.schema import quantize

    return {f: quantize(v, "g" if f == "G" else f)
            if f in ("position", "velocity", "acceleration", "jerk", "G", "n") else v
            for f, v in ref.items()}


def make_meta(**kw) -> StreamMeta:
    base = dict(sample_period_s=T_S, jerk_mm_s3=J_PEAK, accel_mm_s2=A_PEAK, vel_mm_s=V_PEAK,
                interpolation="joint", machine_hash="m" * 64, program_hash="p" * 64,
                program_name="test.ngc", extra={"path_deviation_mm": 0.012, "segments": 7},
                position_range_mm=POSITION_RANGE_MM)
    base.update(kw)
    return StreamMeta(**base)


PROGRAM = b"G21 G90\nG1 X10 F100\nM2\n"


def rechunk(chunks, size: int):
    """The same samples cut into SampleChunks of ``size``."""
    chunks = list(chunks)
    names = ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")
    whole = {f: np.concatenate([getattr(c, f) for c in chunks]) for f in names}
    total = whole["block"].shape[0]
    for k0 in range(0, total, size):
        yield SampleChunk(chunks[0].k0 + k0, **{f: v[k0:k0 + size] for f, v in whole.items()})


def run_command(argv: list[str]) -> int:
    """Run one tiarapost subcommand the way ``tiarapost.cli.main`` does, building only that
    subcommand's parser (so these tests don't depend on other commands importing)."""
    import importlib

    from tiarapost import cli
    from tiarapost.errors import TiaraError

    name, rest = argv[0], argv[1:]
    module = importlib.import_module(f"tiarapost.commands.{cli.COMMANDS[name]}")
    parser = cli._Parser(prog=f"tiarapost {name}")
    module.add_arguments(parser)
    try:
        args = parser.parse_args(rest)
    except SystemExit as exc:
        return int(exc.code)
    args.command = name
    try:
        return int(module.run(args) or 0)
    except TiaraError as exc:
        import sys

        print(f"tiarapost {name}: {exc}", file=sys.stderr)
        return exc.exit_code


def cut(chunks, start: int, stop: int) -> SampleChunk:
    """Samples [start, stop) of ``chunks`` as one SampleChunk numbered from 0 (a stream cut out
    of a longer motion: it may start or end in motion)."""
    whole = list(rechunk(chunks, 1 << 30))[0]
    names = ("position", "velocity", "acceleration", "jerk", "block", "line", "G", "n")
    return SampleChunk(0, **{f: getattr(whole, f)[start:stop] for f in names})
