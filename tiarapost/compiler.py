"""The main job: part program → feasibility check → interpolation → verified MCAP stream.

:func:`compile_program` runs the stages in order, streaming: the interpolator yields sample chunks
that go straight to the MCAP writer (memory bounded by the chunk size, not the program length).
On the way every sample's forward-kinematics path deviation and tool-tip speed are measured
(:class:`~tiarapost.interp.deviation.DeviationMeter`,
:class:`~tiarapost.interp.feedrate.FeedMeter`), so the reported maximum deviation is the maximum
over all samples and the result can warn when the program runs slow. An infeasible program
writes nothing (unless ``force``).
"""
from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Iterable, Iterator

from .blocks import Block
from .errors import InfeasibleError, UsageError
from .limits import DEFAULT_MAX_DURATION_S, project
from .machine.model import Machine
from .meters import RemoteMeters, ThreadMeters
from .samples import SampleChunk

if TYPE_CHECKING:
    from .stream import WriteSummary

MODES = ("cartesian", "joint")
#: programs of more blocks check and measure in this process, not in the worker process
#: (:mod:`tiarapost.worker`): its copy of the blocks and its own peak would come on top of
#: this process's memory (issue 14's 600 MB at 1M blocks)
WORKER_MAX_BLOCKS = 300_000
#: a program of fewer samples (projected) does not wait for a worker still importing (≈ 0.5 s
#: at a process's first compile, when the CLI started it) but runs in this process: its whole
#: compile takes about as long as the wait (≈ 3 µs a sample)
WORKER_WAIT_SAMPLES = 200_000
#: round-off allowed on top of a compile's deviation bound (:func:`_deviation_warnings`; the
#: property tests' margin), mm
DEVIATION_SLACK_MM = 1e-7
#: flagged blocks of the feasibility summary a compile keeps (all of them: check --json)
SUMMARY_FLAGGED_BLOCKS = 10


@dataclass(frozen=True)
class CompileOptions:
    """How to compile.

    Attributes
    ----------
    interpolation : str
        ``"cartesian"`` (default: IK at every sample, path-exact) or ``"joint"`` (the thesis').
    force : bool
        Write the stream even if the feasibility check fails, for inspection only (info, plot,
        Foxglove): its metadata says ``forced`` and ``feasible: false`` with the first
        violation (``infeasible``), so ``verify`` and ``play`` refuse it.
    path_tolerance_mm : float or None
        Cartesian path tolerance (default: the machine file's).
    thesis_short_moves : bool
        Joint mode only: the thesis' short-move rules verbatim (limits may be exceeded).
    max_duration_s : float
        Refuse (before any work) a program whose time passes this (:func:`project`).
    """

    interpolation: str = "cartesian"
    force: bool = False
    path_tolerance_mm: float | None = None
    thesis_short_moves: bool = False
    max_duration_s: float = DEFAULT_MAX_DURATION_S

    def __post_init__(self):
        if not (self.max_duration_s > 0):   # NaN too; inf = no limit
            raise UsageError(f"max_duration_s must be > 0, got {self.max_duration_s!r}")
        if self.interpolation not in MODES:
            raise UsageError(f"interpolation must be one of {MODES}, got {self.interpolation!r}")


@dataclass(frozen=True)
class CheckSummary:
    """What a compile keeps of the feasibility :class:`~tiarapost.check.Report` while it
    interpolates: the report's per-block columns (margins, bounds, lines, kinds, ≈ 85 B a
    block, and its trace of up to 200,000 poses) are dropped before the interpolation
    (issue 14); a full report is ``check --json --blocks``.

    ``feasibility`` is ``Report.to_dict(all_blocks=False)`` with at most ``flagged`` flagged
    blocks, ``infeasible`` the :func:`infeasible_summary` of an infeasible report."""

    feasible: bool
    blocks_total: int
    feasibility: dict
    infeasible: dict | None = None

    @classmethod
    def of(cls, report, flagged: int = SUMMARY_FLAGGED_BLOCKS) -> "CheckSummary":
        if isinstance(report, CheckSummary):
            return report
        return cls(bool(report.feasible), len(report.blocks),
                   report.to_dict(all_blocks=False, max_flagged=flagged),
                   None if report.feasible else infeasible_summary(report))


@dataclass(frozen=True)
class CompileResult:
    """What a compile produced (``to_dict`` gives the ``compile --json`` document).

    ``stream`` is the writer's :class:`~tiarapost.stream.WriteSummary` (samples, duration, size,
    peak |j|, |a|, |v| per axis); the ones the CLI reports are also properties of the result.
    ``deviation`` is the FK path deviation of every sample (max, where: sample, block, line);
    ``feed`` the tool-tip feed statistics (:meth:`FeedMeter.stats
    <tiarapost.interp.feedrate.FeedMeter.stats>`); ``blocks`` per block programmed and achieved
    feed, their ratio and (when the interpolator says) what limited it; ``warnings`` what a user
    should be told (e.g. the program runs slow), one sentence each.
    """

    program_name: str
    interpolation: str
    stream: "WriteSummary"
    feasible: bool
    deviation: dict
    blocks: list = field(repr=False)
    elapsed_s: float = 0.0
    #: a forced infeasible stream: :func:`infeasible_summary` (also in the stream's metadata)
    infeasible: dict | None = None
    feed: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    check: CheckSummary | None = field(default=None, repr=False)

    output = property(lambda self: self.stream.path)
    samples = property(lambda self: self.stream.samples)
    duration_s = property(lambda self: self.stream.duration_s)
    bytes = property(lambda self: self.stream.bytes)
    peak_jerk_mm_s3 = property(lambda self: self.stream.peak_jerk_mm_s3)
    peak_accel_mm_s2 = property(lambda self: self.stream.peak_accel_mm_s2)
    peak_vel_mm_s = property(lambda self: self.stream.peak_vel_mm_s)

    def to_dict(self) -> dict:
        return {
            "output": self.output, "program": self.program_name,
            "interpolation": self.interpolation, "samples": self.samples,
            "duration_s": self.duration_s, "bytes": self.bytes, "feasible": self.feasible,
            "peak": {"jerk_mm_s3": self.peak_jerk_mm_s3, "accel_mm_s2": self.peak_accel_mm_s2,
                     "vel_mm_s": self.peak_vel_mm_s},
            "forced": not self.feasible, "infeasible": self.infeasible,
            "deviation": self.deviation, "feed": self.feed, "warnings": list(self.warnings),
            "blocks": self.blocks,
            "elapsed_s": self.elapsed_s,
            "realtime_factor": self.duration_s / self.elapsed_s if self.elapsed_s > 0 else None,
        }


def make_interpolator(machine: Machine, options: CompileOptions):
    """The interpolator of ``options.interpolation`` for ``machine``."""
    from . import kinematics as kin
    from .interp import InterpLimits

    limits = InterpLimits.from_machine(machine.config)
    if options.interpolation == "joint":
        from .interp import JointInterpolator

        return JointInterpolator(lambda G, n: kin.inverse_slides(machine, G, n), limits,
                                 thesis_short_moves=options.thesis_short_moves)
    from .interp import CartesianInterpolator

    tol = options.path_tolerance_mm
    return CartesianInterpolator(machine, limits,
                                 path_tolerance_mm=machine.program.path_tolerance_mm
                                 if tol is None else tol)


def _deviation_warnings(deviation: dict, blocks, path_tolerance_mm: float,
                        mode: str = "cartesian") -> list[str]:
    """The program's tolerance is its largest G64 P or the path tolerance; a deviation over it
    plus what the stream's position grid can add (``grid_tip_mm``) and FK round-off
    (:data:`DEVIATION_SLACK_MM`) is said. Cartesian mode bounds the path by it, so there it is
    the interpolator's fault; joint mode (the thesis') interpolates straight lines in slide
    space between the block ends and leaves the path by design (7.4 mm on one 283 mm block)."""
    if not len(blocks):
        return []
    import numpy as np

    from .blocktable import columns

    tol = max(float(np.max(columns(blocks, "tolerance_mm")[0])), float(path_tolerance_mm))
    grid = float(deviation.get("grid_tip_mm", 0.0))
    if not deviation["max_mm"] > tol + grid + DEVIATION_SLACK_MM:
        return []
    where = (f"path deviation {deviation['max_mm']:.4g} mm at block {deviation['block']} (line "
             f"{deviation['line']}) is over the program's tolerance {tol:.4g} mm")
    if mode == "joint":
        return [f"{where}: joint mode moves the slides in straight lines between block ends, "
                "and the tool tip leaves the programmed path (thesis §5.6); --interpolation "
                "cartesian keeps it within the tolerance"]
    return [f"{where} plus the position grid's {grid:.2g} mm: an interpolator fault, please "
            "report it with the program"]


def program_hash(text: bytes) -> str:
    return hashlib.sha256(text).hexdigest()


def _checked(machine: Machine, blocks) -> object:
    """The feasibility check as a compile keeps it: the :class:`CheckSummary` of a feasible
    program, the whole report of an infeasible one (its table is what the user reads)."""
    from .check import check_program

    report = check_program(machine, blocks)
    return CheckSummary.of(report) if report.feasible else report


def _accept(report, force: bool) -> CheckSummary:
    """``report``'s summary; :class:`InfeasibleError` (with the report) when it is infeasible
    and not ``force``."""
    if not report.feasible and not force:
        if isinstance(report, CheckSummary):
            inf = report.infeasible
            raise InfeasibleError(f"program is infeasible: {inf['blocks']} block(s) cannot be "
                                  f"executed (first at line {inf['first_line']}); nothing "
                                  "written", report)
        bad = report.infeasible_blocks
        raise InfeasibleError(f"program is infeasible: {len(bad)} block(s) cannot be executed "
                              f"(first at line {bad[0].line}); nothing written", report)
    return CheckSummary.of(report)


def compile_program(machine: Machine, blocks: tuple[Block, ...], output: str, *,
                    program_name: str, program_text: bytes | None,
                    options: CompileOptions = CompileOptions(),
                    progress: Callable[[int], None] | None = None,
                    report=None, projection=None) -> CompileResult:
    """Compile ``blocks`` into the MCAP stream ``output``.

    ``report`` is the feasibility :class:`~tiarapost.check.Report` (or its
    :class:`CheckSummary`, which is all the compile keeps of it: a caller that drops its own
    reference to the report frees its per-block columns before the interpolation) and
    ``projection`` the :func:`~tiarapost.limits.project` of ``blocks`` (checked against
    ``options.max_duration_s``) if the caller already has them (computed otherwise). Raises
    :class:`InfeasibleError` (with the report: the whole one when the compile checked) and
    leaves nothing at ``output`` when the program is infeasible and ``options.force`` is
    false.

    The check (without ``report``) and the meters run in the process's worker
    (:mod:`tiarapost.worker`), beside the interpolation: the stream is written to its
    temporary name meanwhile, and an infeasible verdict stops the writing and removes it. Off
    the main thread, or over :data:`WORKER_MAX_BLOCKS` blocks, the check runs first and the
    meters on a thread; so does a program under :data:`WORKER_WAIT_SAMPLES` while the worker
    is still starting. Either way the stream and the result are the same (docs/architecture.md,
    "Processes").
    """
    from . import worker
    from .check import check_program
    from .interp.feedrate import block_feeds, slow_warnings
    from .stream import StreamMeta, write_stream

    t0 = time.perf_counter()
    if projection is None:
        projection = project(blocks, machine.servo.sample_period_s, options.max_duration_s)
    T = machine.servo.sample_period_s
    if len(blocks) <= WORKER_MAX_BLOCKS:
        side = worker.start()
    else:                       # a worker the CLI started would hold ≈ 40 MB for nothing
        side = None
        worker.discard()
    if side is not None and not side.ready() and (projection.samples < WORKER_WAIT_SAMPLES
                                                  or not side.wait_ready()):
        side = None             # a short program is done before the worker has imported;
                                # a worker that does not start leaves the work here
    if side is not None:        # the program goes to the worker once, for both jobs
        program = (side.put(machine), side.put(blocks))
    pending = side.call(_checked, *program) if report is None and side else None
    if pending is None:
        state = {"check": _accept(report if report is not None
                                  else check_program(machine, blocks), options.force)}
    else:
        state = {"check": None}
    del report                  # its per-block columns are not needed from here on

    def settle() -> CheckSummary:
        """The check's verdict (waiting for it if it still runs); raises when infeasible."""
        if state["check"] is None:
            state["check"] = _accept(pending.result(), options.force)
        return state["check"]

    def gated(chunks: Iterable[SampleChunk]) -> Iterator[SampleChunk]:
        """``chunks``, stopped as soon as the check running beside finds the program
        infeasible."""
        for c in chunks:
            if state["check"] is None and pending.ready():
                settle()
            yield c

    dyn = machine.dynamics
    meta = StreamMeta(
        sample_period_s=T, jerk_mm_s3=dyn.jerk_mm_s3,
        accel_mm_s2=dyn.accel_mm_s2, vel_mm_s=dyn.vel_mm_s,
        interpolation=options.interpolation, machine_hash=machine.hash,
        program_hash=program_hash(program_text or b""), program_name=program_name,
        extra={},
        position_range_mm=tuple((0.0, float(s)) for s in machine.stroke),
    )
    # held in a dict and dropped as soon as done with, so that its per-block arrays are freed
    # before the per-block record is written (issue 14)
    held = {"interp": make_interpolator(machine, options)}
    chunks = held["interp"].generate(blocks)
    chunks = chunks if pending is None else gated(chunks)
    measured = ThreadMeters(chunks, (machine, blocks, T)) if side is None else \
        RemoteMeters(chunks, side, (*program, T))
    extra: dict = {}

    def finish() -> dict:
        """Called by the writer after the last sample: feasibility, deviation, feeds,
        warnings."""
        deviation, feed = measured.wait()
        check = settle()
        extra.update({"feasible": check.feasible, "forced": bool(options.force)})
        if not check.feasible:
            extra["infeasible"] = check.infeasible
        extra["deviation"], extra["feed"] = deviation, feed
        extra["blocks"] = block_feeds(held.pop("interp").summary, blocks)
        extra["warnings"] = list(slow_warnings(extra["feed"], extra["blocks"]))
        tol = options.path_tolerance_mm
        extra["warnings"] += _deviation_warnings(
            deviation, blocks, machine.program.path_tolerance_mm if tol is None else tol,
            options.interpolation)
        return extra

    try:
        summary = write_stream(output, iter(measured), meta, program_text, progress=progress,
                               finish=finish, scene_machine=machine)
    except BaseException as exc:
        verdict = None
        if state["check"] is None and pending is not None and isinstance(exc, Exception) \
                and not isinstance(exc, InfeasibleError):
            try:                # an infeasible program's own failure: report the verdict
                settle()
            except InfeasibleError as infeasible:
                verdict = infeasible
        if side is not None:    # its jobs are abandoned midway: the next compile starts anew
            worker.discard()
        if verdict is not None:
            raise verdict from exc
        raise
    finally:
        measured.close()
    if side is not None:
        side.drop(*program)
    check = state["check"]
    return CompileResult(
        program_name=program_name, interpolation=options.interpolation, stream=summary,
        feasible=check.feasible, deviation=extra["deviation"], blocks=extra["blocks"],
        elapsed_s=time.perf_counter() - t0, infeasible=extra.get("infeasible"),
        feed=extra["feed"], warnings=tuple(extra["warnings"]), check=check)


def infeasible_summary(report) -> dict:
    """How many blocks are infeasible and the first violation, for a forced stream's metadata
    (``verify``/``play`` name it when they refuse the stream)."""
    bad = report.infeasible_blocks
    b = bad[0]
    v = next(v for v in b.violations if v.severity == "error")
    where = (f" struts {v.pair[0]}-{v.pair[1]}" if v.pair else
             f" axis {v.axis}" if v.axis is not None else "")
    first = f"{v.kind}{where} by {float(v.by):.4g} {v.unit}"
    return {"blocks": len(bad), "first_block": b.index, "first_line": b.line,
            "first_violation": first,
            "message": f"compiled with --force from an infeasible program ({len(bad)} "
                       f"infeasible block(s), first at line {b.line}: {first}): for "
                       "inspection only, not for the machine"}
