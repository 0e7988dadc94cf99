"""Playing a setpoint stream: checks before motion, then one sample per servo cycle."""
from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import StreamError
from .config import RuntimeConfig
from .servo import ServoCore


@dataclass
class RunResult:
    """The outcome of a run (the ``--json`` document of ``tiarapost play``)."""

    completed: bool
    stopped_by: str | None
    cycles: int
    deadline_misses: int
    max_following_error_counts: list
    loop_cost_us: dict
    refused: str | None = None
    events: list = field(default_factory=list)
    realtime: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"completed": self.completed, "stopped_by": self.stopped_by,
                "cycles": self.cycles, "deadline_misses": self.deadline_misses,
                "max_following_error_counts": [round(float(e), 1)
                                               for e in self.max_following_error_counts],
                "loop_cost_us": self.loop_cost_us, "refused": self.refused,
                "events": self.events, "realtime": self.realtime}


def refused(reason: str) -> RunResult:
    """A run that never started (nothing was written to the DACs)."""
    return RunResult(False, None, 0, 0, [0.0] * 6, {"p50": None, "p99": None}, refused=reason)


def run_stream(chunks, backend, servo, config: RuntimeConfig | None = None, *, faults=(),
               logger=None, expected_samples: int | None = None, core: ServoCore | None = None,
               opened: bool = False, home_offset=None, armed: bool = False,
               finish: bool = True, on_core=None,
               far_hint: str = "jog there first") -> RunResult:
    """Play an iterable of :class:`~tiarapost.samples.SampleChunk` on ``backend``.

    The first setpoint must be within ``config.start_tolerance_mm`` of the actual positions,
    otherwise the run is refused before anything is written to the DACs. Then: arm (brakes
    release only once the amplifiers hold), one sample per cycle, finish (brakes on, DACs 0,
    amplifiers off). A stream that raises while being read, skips samples, or ends before
    ``expected_samples`` stops the machine with ``stopped_by="stream"``.

    ``armed=True``: ``core`` is already armed and holding (after homing or a previous move);
    the run continues from it without re-arming, and a refused start brings it to the safe
    state through :meth:`ServoCore.finish`. ``on_core(core)`` is called before anything moves
    (the CLI's Ctrl-C = E-stop handler). ``finish=False`` leaves it armed, holding the last
    setpoint, for the next move. The maximum following errors reported are this run's.
    ``far_hint`` ends the refusal of a first setpoint too far away: what the user can do.
    """
    rc = config or RuntimeConfig()
    if not opened:
        backend.open()
    core = core or ServoCore(backend, servo, rc, faults=faults, logger=logger,
                             home_offset=home_offset)
    if on_core is not None:
        on_core(core)
    it = iter(chunks)
    try:
        first = next(it)
    except StopIteration:
        return refused("the stream has no samples")
    except (StreamError, OSError, ValueError) as exc:
        return _refuse(core, armed, f"stream unreadable: {exc}")
    actual = core.read_mm()
    sp0 = first.position[0].tolist()
    dist = max(abs(a - s) for a, s in zip(actual, sp0))
    if dist > rc.start_tolerance_mm:
        return _refuse(core, armed, f"first setpoint is {dist:.3f} mm from the actual position "
                       f"(limit {rc.start_tolerance_mm} mm); {far_hint}")
    if armed:
        core.max_fe[:] = [0.0] * 6
        stop = None
    else:
        stop = core.arm()
    cycles = 0
    cpm = core.cpm
    last = [s * cpm for s in sp0]
    if stop is None:
        stop, cycles, last = _play(core, first, it, expected_samples, cpm)
    if stop is None and finish:
        stop = core.finish(last)
    return RunResult(stop is None, stop, cycles, core.budget.total, list(core.max_fe),
                     core.loop_cost_us(), events=core.events)


def _refuse(core: ServoCore, armed: bool, reason: str) -> RunResult:
    if armed:   # it holds: let the brakes take the load gently before refusing
        core.finish([float(a) for a in core.act])
    return refused(reason)


def _play(core: ServoCore, first, it, expected, cpm):
    cycles = 0
    next_k = first.k0
    last = None
    chunk = first
    while True:
        if chunk.k0 != next_k:
            return core.inhibit("stream", detail=f"sample {next_k} missing (got {chunk.k0})"), \
                cycles, last
        pos = (chunk.position * cpm).tolist()
        vel = chunk.velocity.tolist()
        acc = chunk.acceleration.tolist()
        for j in range(len(pos)):
            core.sample_index = next_k + j
            r = core.cycle(pos[j], vel[j], acc[j])
            if r is not None:
                return r, cycles, pos[j]
            cycles += 1
        next_k += len(pos)
        last = pos[-1]
        try:
            chunk = next(it)
        except StopIteration:
            break
        except Exception as exc:  # noqa: BLE001 - any read failure must stop the machine
            return core.inhibit("stream", detail=f"stream unreadable: {exc}"), cycles, last
    if expected is not None and next_k - first.k0 < expected:
        return core.inhibit("stream", detail=f"stream ended after {next_k - first.k0} of "
                            f"{expected} samples"), cycles, last
    return None, cycles, last


def check_stream(path, machine):
    """Everything that must hold before a stream may move ``machine``
    (a :class:`tiarapost.machine.Machine`).

    Returns ``(reader, None)`` or ``(None, reason)``: the file opened once and verified whole
    through that open reader against the machine (as ``tiarapost verify --machine``: its
    machine hash, its period the servo period, its limits within the machine's dynamics, its
    travel range within the strokes). The reader's ``chunks()`` yields only the bytes
    verified: a chunk changed since (or unreadable) raises StreamError.
    """
    from ..stream import open_stream, verify_stream

    try:
        reader = open_stream(path)
    except StreamError as exc:
        return None, f"stream not verified: {exc}"
    v = verify_stream(reader, machine)
    if not v.ok:
        reader.close()
        return None, f"stream not verified: {v.problem}"
    return reader, None
