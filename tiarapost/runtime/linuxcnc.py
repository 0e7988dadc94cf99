"""``play --backend linuxcnc``: the verified stream played by LinuxCNC's HAL (docs/linuxcnc.md).

The servo loop, the safety chain and the stop run in HAL's servo thread (the graph of
:mod:`.hal.config`); the feed is file to FIFO and FIFO to file, both ends C programs; this
process prepares, then only watches, and turns what HAL did into the usual
:class:`~.play.RunResult` and run log:

1. write the whole run (holds and every verified sample) to a rows file, its SHA-256 taken as
   it is written — a stream error or a signal here is a refusal, nothing started;
2. start a HAL instance with the generated (or the user's) configuration, or attach to one;
3. simulation: put the six simulated slides at the start; check the first setpoint against
   the feedback (``start_tolerance_mm``) and that no fault is latched — else refuse, nothing
   moved;
4. ``halsampler`` into a file; the rows file read back through the descriptor that becomes
   ``halstreamer``'s stdin, its digest checked; the FIFO filled (or the whole run in it);
   clear the stop request, raise ``tiara-reset`` (the latch resets on its rising edge; held
   until HAL enabled, so a stalled non-real-time thread cannot miss it): from the next period
   HAL plays hold (brakes on) → release → stream → hold (brakes on) → amplifiers off;
5. follow the sampled rows: following error, the status word; a latch drop ends the run with
   the reason found in the row of the drop; a signal, a stalled HAL or an exception set
   ``tiara-stop-request`` (the :class:`HalBackend` stop path).
"""
from __future__ import annotations

import os
import subprocess
import tempfile
import time

import numpy as np

from ..errors import RuntimeFault, UsageError
from . import iomap
from .config import RuntimeConfig
from .hal import config as hc
from .hal.backend import HalBackend, HalCore
from .hal.feed import SampleReader, hold_count, open_rows, write_rows
from .play import RunResult, refused

B = hc.BIT
WATCH_S = 0.01            # the watch loop's poll interval
ROWS_FILE, SAMPLES_FILE = "rows.txt", "samples.txt"   # in the run's private directory
FILL_TIMEOUT_S = 20.0     # halstreamer must fill the FIFO within this
FILL_FRACTION = 0.9       # of the FIFO's depth before the run starts (its ring keeps slack)
FULL_STILL_S = 0.5        # the FIFO depth unchanged this long: full (a user INI's depth)
SETTLE_S = 2.0            # the feedback must reach the first setpoint within this
ENABLE_TIMEOUT_S = 10.0   # after the reset, the latch must be ok within this
RESET_RETRY_S = 1.0       # not enabled yet after this: the reset edge is raised again
STALL_S = 10.0            # no sampled row for this long: HAL or halsampler stalled (2 s
#                           tripped once here, at load ~25, with the thread stalling ~1 s)
STOP_WAIT_S = 10.0        # after a stop request, the latch must be seen dropping within this
#: reasons in the order they are reported when several bits are up in the row of the stop
_REASONS = ((B["tiara-stop-request"], "estop"), (B["tiara-fault-amp"], "amp_fault"),
            (B["tiara-fault-limit"], "limit"), (B["tiara-fault-soft-limit"], "soft_limit"),
            (B["tiara-fault-following-error"], "following_error"),
            (B["tiara-fault-underrun"], "stream"))
#: ``--fault`` kinds on the simulation variant: the HAL command that injects each
FAULT_KINDS = ("amp_fault", "limit", "following_error", "estop")


class _LogRow:
    """The fields :meth:`~.log.RunLog.row` reads, filled from one sampled row."""

    def __init__(self, cpm, lsb_V):
        self.cpm, self.lsb_V = cpm, lsb_V
        self.t = 0.0

    def fill(self, t_s, row, status):
        self.t = t_s
        self.act = (row[6:12] * self.cpm).tolist()
        self.codes = [int(round(v / self.lsb_V)) for v in row[12:18]]
        self.word = iomap.encode([bool(status & B[f"tiara-max-lim-{i}"]) for i in range(6)],
                                 [bool(status & B[f"tiara-min-lim-{i}"]) for i in range(6)],
                                 [bool(status & B[f"tiara-amp-fault-{i}"]) for i in range(6)])
        self.amps_on = bool(status & B["tiara-amp-enable"])
        self.brakes_hold = not status & B["tiara-brake-release"]

    def t_s(self):
        return self.t


def check_faults(faults, simulated: bool):
    for f in faults:
        if not simulated:
            raise UsageError("--fault on --backend linuxcnc needs the simulation configuration "
                             "(no --hal-config, no --hal-attach)")
        if f.kind not in FAULT_KINDS:
            raise UsageError(f"--fault {f.kind} is not available on --backend linuxcnc "
                             f"({', '.join(FAULT_KINDS)})")


def play_on_hal(backend: HalBackend, stop, machine, rc: RuntimeConfig, first, chunks, *,
                expected: int | None, start_mm=None, faults=(), logger=None,
                raw_out=None) -> RunResult:
    """Play on the started/attached HAL ``backend.session`` (see the module docstring)."""
    session = backend.session
    servo = machine.servo
    T, cpm = float(servo.sample_period_s), float(servo.counts_per_mm)
    first_mm = first.position[0].tolist()
    work = backend.workdir = tempfile.mkdtemp(prefix="tiarapost-hal-run-")
    t0 = time.monotonic()
    try:   # the whole run, written and digested before HAL is started: nothing moves yet
        rows = write_rows(os.path.join(work, ROWS_FILE), chunks, first_mm,
                          hold_count(T, rc.brake_release_delay_s), expected,
                          interrupted=lambda: stop.signal)
    except RuntimeFault as exc:
        return refused(str(exc))
    feed = {"rows": rows.rows, "rows_file_bytes": os.path.getsize(rows.path),
            "rows_sha256": rows.sha256, "prepare_s": round(time.monotonic() - t0, 3)}
    session.start()   # a failure here moved nothing: the CLI reports it (a signal is held)
    core = HalCore(cpm, T)
    core.logger = logger
    core.stop_fd = backend.open_stop_channel()
    stop.attach(core)
    sim = session.hal is not None and session.hal.endswith(hc.SIM_HAL_FILE)
    if sim:
        at = list(start_mm) if start_mm is not None else first_mm
        session.cmd(*(f"setp sim-fb.{i}.offset {at[i]!r}" for i in range(6)))
    why = _check_start(session, rc, first_mm)   # before any row enters the FIFO
    if why is not None:
        return refused(why)
    samples = os.path.join(work, SAMPLES_FILE)
    with open(samples, "wb") as out:   # halsampler writes a file: no row lost if we lag
        sampler = session.popen(["halsampler"], stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.DEVNULL, die_with_parent=True)
    backend.procs.append(sampler)
    reader = backend.reader = SampleReader(samples, raw_out)
    try:
        src = open_rows(rows)
    except RuntimeFault as exc:
        return refused(str(exc))
    with src, open(os.path.join(work, "halstreamer.err"), "w+b") as err:
        streamer = session.popen(["halstreamer"], stdin=src, stdout=subprocess.DEVNULL,
                                 stderr=err, die_with_parent=True)
        backend.procs.append(streamer)
        why = _wait_filled(session, streamer, err, rows.rows)
    if why is not None:
        return refused(why)
    session.cmd("sets tiara-stop-request FALSE", "sets tiara-reset FALSE")
    if core.estop_requested:
        core._raise_stop()
        return refused(f"interrupted by {core.estop_detail} before anything moved")
    pre_sample = session.values("tiara-sample")[0]
    session.cmd("setp sampler.0.overruns 0", "setp period-meter.reset TRUE",
                "sets tiara-reset TRUE")
    return _watch(session, core, reader, sampler, faults, logger, servo, rc, T, cpm,
                  pre_sample, feed)


def _check_start(session, rc, first_mm) -> str | None:
    """Refusal reason, or None: the FIFO is empty, no fault is active that a reset would not
    clear, and the slides are at the first setpoint."""
    stale = int(session.values("streamer.0.curr-depth", kind="getp")[0])
    if stale:   # an attached instance after a stopped run: those rows would play first
        return (f"the stream FIFO still holds {stale} rows of an earlier run: reload the HAL "
                "configuration (halrun -U, then load it again)")
    settle = time.monotonic() + SETTLE_S
    while True:   # a stalled non-real-time thread may not have run since the offsets were set
        vals = session.values(*(f"tiara-fb-{i}" for i in range(6)), "tiara-estop-ok",
                              "tiara-fault-soft-limit", "tiara-fault-limit", "tiara-fault-amp")
        fb = [float(v) for v in vals[:6]]
        dist = max(abs(a - s) for a, s in zip(fb, first_mm))
        if dist <= rc.start_tolerance_mm or time.monotonic() > settle:
            break
        time.sleep(0.05)
    flags = dict(zip(("estop", "soft", "limit", "amp"), (v == "TRUE" for v in vals[6:])))
    if not flags["estop"]:
        return "the E-stop chain is open (tiara-estop-ok is FALSE): nothing moved"
    for key, what in (("amp", "an amplifier fault"), ("limit", "a limit switch"),
                      ("soft", "a slide outside its soft limits")):
        if flags[key]:
            return f"{what} is active before the run: nothing moved"
    if dist > rc.start_tolerance_mm:
        return (f"first setpoint is {dist:.3f} mm from the actual position (limit "
                f"{rc.start_tolerance_mm} mm); move the slides there first")
    return None


def _wait_filled(session, streamer, err, n_rows: int) -> str | None:
    """None once the FIFO is (nearly) full or holds the whole run; else the refusal."""
    deadline = time.monotonic() + FILL_TIMEOUT_S
    want = min(FILL_FRACTION * hc.STREAM_DEPTH, n_rows)
    last, since = -1, time.monotonic()
    while True:
        code = streamer.poll()   # before the depth: an exit after it would look short
        depth = int(session.values("streamer.0.curr-depth", kind="getp")[0])
        if depth != last:
            last, since = depth, time.monotonic()
        if code is not None and (code != 0 or depth < n_rows):
            err.seek(0)
            text = err.read().decode(errors="replace").strip()[-300:]
            return (f"halstreamer ended (exit {code}) with {depth} of {n_rows} rows in the "
                    f"FIFO: {text or 'no message'}")
        full = depth > 0 and time.monotonic() - since > FULL_STILL_S   # a user's smaller depth
        if depth >= want or full or code == 0:
            return None
        if time.monotonic() > deadline:
            return f"halstreamer did not fill the FIFO ({depth} of {want:.0f} rows)"
        time.sleep(0.02)


def _watch(session, core, reader, sampler, faults, logger, servo, rc, T, cpm,
           pre_sample: str, feed: dict) -> RunResult:
    """Follow the sampled rows until the run completes or the latch drops. ``pre_sample``:
    ``tiara-sample`` before the reset (a changed value means rows were played); ``feed``:
    what was prepared (reported in ``realtime.hal``)."""
    lsb = 2.0 * float(servo.dac_volts) / (1 << int(servo.dac_bits))
    lo, hi = rc.soft_limits_mm()
    st = _WatchState(_LogRow(cpm, lsb), lo, hi)
    pending = sorted(faults, key=lambda f: f.at_s)
    reset_t = time.monotonic()
    last_row_t, stop_asked, reset_released = reset_t, None, False
    last_pulse = reset_t
    while True:
        rows = reader.take()
        now = time.monotonic()
        if len(rows):
            last_row_t = now
            _consume(rows, st, core, logger, cpm, T)
        if st.finished or st.stopped:
            break
        if st.armed and not reset_released:
            reset_released = True
            session.cmd("sets tiara-reset FALSE", "setp period-meter.reset FALSE")
        if pending and st.armed and core.k * T >= pending[0].at_s:
            _inject(session, pending.pop(0))
        if not st.armed and now - last_pulse > RESET_RETRY_S and not core.estop_requested \
                and core.stopped_by is None:
            last_pulse = now   # a stalled thread may have missed the edge: raise it again
            session.cmd("sets tiara-stop-request FALSE", "sets tiara-reset FALSE")
            time.sleep(0.05)
            session.cmd("sets tiara-reset TRUE")
            if core.estop_requested:   # a signal during the pulse: its request stands
                core._raise_stop()
        if not st.armed and now - reset_t > ENABLE_TIMEOUT_S:
            enabled, sample = session.values("tiara-enable", "tiara-sample")
            if enabled == "TRUE" or sample != pre_sample:   # rows were played: the sampled
                core.inhibit("error", detail="halsampler fell behind: HAL played rows no "
                             "sampled row showed")   # rows lag (the sampler overran)
                break
            bits = [n for n in hc.STATUS_BITS[5:11] if st.status & B[n]]
            return refused("HAL did not enable (tiara-latch stayed in its stop state; "
                           f"faults: {', '.join(bits) or 'none'}; tiara-estop-ok "
                           f"{bool(st.status & B['tiara-estop-ok'])})")
        if stop_asked is None and (core.estop_requested or core.stopped_by is not None):
            stop_asked = now
        stalled = now - last_row_t > STALL_S or (sampler.poll() is not None and not len(rows))
        if stalled or (stop_asked is not None and now - stop_asked > STOP_WAIT_S):
            core.inhibit("error", detail=f"no sampled rows for {STALL_S:.0f} s (the HAL "
                         "thread or halsampler stalled)" if stalled else
                         "the latch did not drop after the stop request")
            break
        time.sleep(WATCH_S)
    completed = st.finished and core.stopped_by is None
    core.budget.total = st.late
    return RunResult(completed, None if completed else core.stopped_by, st.cycles, st.late,
                     list(core.max_fe), core.loop_cost_us(), events=core.events,
                     realtime={"hal": {**_hal_stats(session, st), **feed}})


class _WatchState:
    def __init__(self, log_row, soft_lo, soft_hi):
        self.log_row, self.soft_lo, self.soft_hi = log_row, soft_lo, soft_hi
        self.armed = self.released = self.finished = self.stopped = False
        self.late = self.rows = self.cycles = self.status = 0


def _consume(rows, st: _WatchState, core, logger, cpm, T) -> None:
    """Account for freshly sampled rows, vectorised: the transitions found by index, the
    run log's rows (every ``decimation``-th) the only per-row work."""
    st.rows += len(rows)
    status = rows[:, 19].astype(np.int64)
    st.status = int(status[-1])
    enabled = (status & B["tiara-enable"]) != 0
    if not st.armed:   # from the first row the streamer played (the reset's period has none)
        on = np.flatnonzero(enabled & ((status & B["tiara-run"]) != 0))
        if not len(on):
            return
        rows, status, enabled = rows[on[0]:], status[on[0]:], enabled[on[0]:]
        st.armed = True
        core.event("arm")
    active = ((status & B["tiara-run"]) != 0) & enabled
    if active.any():
        fe = np.abs(rows[active, 0:6] - rows[active, 6:12]).max(axis=0) * cpm
        core.max_fe = np.maximum(core.max_fe, fe).tolist()
    st.late += int(np.count_nonzero(status & B["tiara-late"]))
    samples = rows[:, 18].astype(np.int64)
    # the first row where the latch is down, or where the final hold has ended
    ends = np.flatnonzero(~enabled | ((samples < 0) & ((status & B["tiara-run"]) == 0)))
    end = int(ends[0]) if len(ends) else len(rows)
    k0, rel_j = core.k, None
    if not st.released:
        rel = np.flatnonzero((status[:end + 1] & B["tiara-brake-release"]) != 0)
        if len(rel) and (rel[0] < end or (end < len(rows) and enabled[end])):
            rel_j = int(rel[0])
    st.cycles += int(np.count_nonzero(samples[:end] >= 0))
    logged = (np.flatnonzero((k0 + np.arange(end)) % logger.decimation == 0).tolist()
              if logger is not None else [])
    for j in logged + [None]:   # the release event in its place among the logged rows
        if rel_j is not None and (j is None or j >= rel_j):
            core.k, core.sample_index = k0 + rel_j, int(samples[rel_j])
            core.event("brakes_released")
            st.released, rel_j = True, None
        if j is not None:
            core.sample_index = int(samples[j])
            st.log_row.fill((k0 + j) * T, rows[j], int(status[j]))
            logger.row(st.log_row, (rows[j, 0:6] * cpm).tolist())
    core.k = k0 + end
    if end == len(rows):
        core.sample_index = int(samples[-1])
        return
    core.sample_index = int(samples[end])
    if not enabled[end]:
        _stopped(rows[end], int(status[end]), core, cpm, st)
        st.stopped = True
    else:
        core.event("finished")
        st.finished = True


def _reason(row, s: int, core, cpm, st) -> tuple[str, int | None, str]:
    """Why the latch dropped in this row: (stopped_by, axis, detail)."""
    reason = next((r for bit, r in _REASONS if s & bit), None)
    if reason is None:
        return "estop", None, "E-stop chain (tiara-estop-ok FALSE)"
    if reason == "estop":
        return "estop", None, core.estop_detail or "tiara-stop-request"
    if reason == "amp_fault":
        return reason, next(i for i in range(6) if s & B[f"tiara-amp-fault-{i}"]), ""
    if reason == "limit":
        return reason, next((i for i in range(6) if s & (B[f"tiara-max-lim-{i}"]
                                                         | B[f"tiara-min-lim-{i}"])), None), ""
    if reason == "following_error":
        e = np.abs(row[0:6] - row[6:12]) * cpm
        axis = int(np.argmax(e))
        return reason, axis, f"{e[axis]:.0f} counts"
    if reason == "soft_limit":
        fb = row[6:12]
        axis = next((i for i in range(6) if not st.soft_lo[i] <= fb[i] <= st.soft_hi[i]), None)
        return reason, axis, f"{fb[axis]:.3f} mm" if axis is not None else ""
    return "stream", None, "FIFO underrun: halstreamer fell behind the servo thread"


def _stopped(row, s: int, core, cpm, st) -> None:
    """The row where the latch dropped: record the stop (unless we asked for it) and what the
    outputs were in that same period."""
    outputs = {"amplifiers_on": bool(s & B["tiara-amp-enable"]),
               "brakes_hold": not s & B["tiara-brake-release"],
               "stream_enable": bool(s & B["tiara-enable"]),
               "dac_V": [round(float(v), 6) for v in row[12:18]]}
    actual = [round(float(v), 4) for v in row[6:12]]
    if core.stopped_by is None:   # HAL stopped on its own, or on a signal
        reason, axis, detail = _reason(row, s, core, cpm, st)
        core.stopped_by = reason
        core.event("stop", reason=reason, axis=axis, detail=detail, actual_mm=actual,
                   hal_outputs=outputs)
    else:                         # we asked (stream error, exception): where it took effect
        ev = next(e for e in reversed(core.events) if e["kind"] == "stop")
        ev.update(actual_mm=actual, hal_outputs=outputs, hal_sample=core.sample_index)


def _hal_stats(session, st: _WatchState) -> dict:
    stats = {"mode": session.mode, "config": session.hal or "attached",
             "rows_sampled": st.rows, "late_periods": st.late}
    try:
        v = session.values("period-meter.min", "period-meter.max", "period-meter.jitter",
                           "sampler.0.overruns", kind="getp")
        stats.update(period_min_ns=int(v[0]), period_max_ns=int(v[1]), jitter_ns=int(v[2]),
                     sampler_overruns=int(v[3]))
    except (RuntimeFault, ValueError, OSError, subprocess.SubprocessError):
        pass
    return stats


#: a following-error fault: axis N's feedback jumps by this (over the 5 mm limit)
FE_JUMP_MM = 6.0


def _inject(session, f) -> None:
    """Set fault ``f`` on its HAL pin (the simulation variant's undriven inputs)."""
    if f.kind == "amp_fault":
        session.cmd(f"sets tiara-amp-fault-{f.axis} TRUE")
    elif f.kind == "limit":
        session.cmd(f"sets tiara-max-lim-{f.axis} TRUE")
    elif f.kind == "estop":
        session.cmd("sets tiara-estop-ok FALSE")
    else:   # following_error: an encoder jump
        off = float(session.values(f"sim-fb.{f.axis}.offset", kind="getp")[0])
        session.cmd(f"setp sim-fb.{f.axis}.offset {off + FE_JUMP_MM!r}")
