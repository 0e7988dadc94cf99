"""Seeded random part programs through the whole pipeline (parse → check → interpolate → MCAP →
verify): G1 with tilts, G2/G3 by R, dwells, G61 and G64 with and without P, runs of short
chords, feeds from 5 to 500 mm/s. Invariants: the compile ends (feasible or with an infeasible
report), its stream verifies, and its motion takes no longer than a generous multiple of the
programmed time (length / feed, plus a stop's worth per block). A fuzz run like this found a
G64 arc of R10 that ran for hours (straight parts of 1e-8 mm between blends) and, once that was
mended, a blend whose speed jumped at its end (verify: an acceleration step over J·T).
The default run takes 4 seeds (seed 5's program ran for hours before that mend), ``pytest -m
slow`` 40 more (10 of them did)."""
from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from tiarapost.compiler import CompileOptions, compile_program
from tiarapost.errors import InfeasibleError
from tiarapost.gcode import GcodeSettings, parse_program
from tiarapost.interp import CartesianInterpolator
from tiarapost.machine import load_machine
from tiarapost.stream import verify_stream

M = load_machine()
SETTINGS = GcodeSettings.from_machine(M.config)
#: the programmed time's multiple the motion may take, and a stop's worth a block (s)
TIME_FACTOR, PER_BLOCK_S = 3.0, 0.1


def random_program(seed: int) -> str:
    """A program of 3–25 random statements around (0, 0, 2100) (its lines, ``\\n``-joined)."""
    rng = random.Random(seed)
    lines = ["G21 G90", "G0 X0 Y0 Z2100"]
    x = y = 0.0
    z = 2100.0
    for _ in range(rng.randint(3, 25)):
        r = rng.random()
        if r < 0.15:
            lines.append(rng.choice(["G61", "G64", f"G64 P{rng.choice([0.001, 0.01, 0.05, 0.2])}"]))
        if r < 0.6:
            x, y, z = x + rng.uniform(-40, 40), y + rng.uniform(-40, 40), z + rng.uniform(-10, 10)
            tilt = rng.choice(["", f" A{rng.uniform(-10, 10):.3f}", f" B{rng.uniform(-10, 10):.3f}"])
            lines.append(f"G1 X{x:.4f} Y{y:.4f} Z{z:.4f}{tilt} "
                         f"F{rng.choice([300, 1200, 3000, 9000, 30000])}")
        elif r < 0.8:
            ex, ey = x + rng.uniform(-30, 30), y + rng.uniform(-30, 30)
            radius = max(1.0, np.hypot(ex - x, ey - y) / 2 + rng.uniform(0.1, 20))
            lines.append(f"G{rng.choice([2, 3])} X{ex:.4f} Y{ey:.4f} R{radius:.4f} F1500")
            x, y = ex, ey
        elif r < 0.85:
            lines.append(f"G4 P{rng.uniform(0, 0.3):.3f}")
        else:
            step = rng.uniform(0.01, 1.0)
            for _ in range(rng.randint(5, 60)):
                x += step * rng.choice([1, -1]) * rng.random()
                y += step * rng.random()
                lines.append(f"G1 X{x:.4f} Y{y:.4f} F{rng.choice([600, 3000])}")
    return "\n".join(lines + ["M2"]) + "\n"


def _programmed_time_s(blocks) -> float:
    """Σ length / feed of the moves, plus the dwells (s)."""
    return sum(float(np.linalg.norm(np.subtract(b.end.G, b.start.G))) / b.feed_mm_s
               for b in blocks if b.kind != "dwell" and b.feed_mm_s > 0) \
        + sum(b.dwell_s for b in blocks)


def _assert_motion_within_budget(blocks, what: str) -> None:
    """The cartesian motion of ``blocks`` ends within TIME_FACTOR × its programmed time plus
    PER_BLOCK_S a block; run before the compile, so a motion that does not end stops there."""
    budget = TIME_FACTOR * _programmed_time_s(blocks) + PER_BLOCK_S * len(blocks)
    cap = int(budget / M.servo.sample_period_s)
    samples = 0
    for chunk in CartesianInterpolator(M).generate(blocks):
        samples += len(chunk)
        assert samples <= cap, f"motion past {budget:.1f} s: {what}"


def _check(seed: int, tmp_path) -> None:
    text = random_program(seed)
    blocks = list(parse_program(text, SETTINGS, name=f"random_{seed}.ngc").blocks)
    _assert_motion_within_budget(blocks, f"seed {seed}\n{text}")
    for mode in ("cartesian", "joint"):
        out = tmp_path / f"{seed}_{mode}.mcap"
        try:
            compile_program(M, blocks, str(out), program_name=f"random_{seed}.ngc",
                            program_text=text.encode(),
                            options=CompileOptions(interpolation=mode))
        except InfeasibleError:
            continue
        report = verify_stream(str(out))
        assert report.ok, f"seed {seed} {mode}: {report}\n{text}"
        out.unlink()


DEFAULT_SEEDS = (0, 1, 2, 5)


@pytest.mark.parametrize("seed", DEFAULT_SEEDS)
def test_random_programs_compile_verify_and_end(seed, tmp_path):
    _check(seed, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [s for s in range(44) if s not in DEFAULT_SEEDS])
def test_random_programs_compile_verify_and_end_soak(seed, tmp_path):
    _check(seed, tmp_path)


FUZZ = Path(__file__).parent / "interp" / "fuzz"


@pytest.mark.parametrize("name, before", [
    ("slow_arc.ngc", "a G64 arc's sub-nm straight parts: hours of motion, no end"),
    ("blend_speed_step.ngc", "23,703 s of motion; then a blend's speed step verify refused"),
    ("jerk_step_a.ngc", "an acceleration step of 1.008 J·T at a jerk step, refused by verify"),
    ("jerk_step_b.ngc", "an acceleration step of 1.015 J·T at a jerk step, refused by verify"),
])
def test_fuzzed_programs_that_failed_once(name, before, tmp_path):
    """The loose fuzz's finds (2026-12-25), kept: each compiles in cartesian mode to a stream
    that verifies, in bounded time. ``before`` says how each failed."""
    text = (FUZZ / name).read_text()
    blocks = list(parse_program(text, SETTINGS, name=name).blocks)
    _assert_motion_within_budget(blocks, before)
    out = tmp_path / "f.mcap"
    compile_program(M, blocks, str(out), program_name=name, program_text=text.encode())
    report = verify_stream(str(out))
    assert report.ok, (before, report)
