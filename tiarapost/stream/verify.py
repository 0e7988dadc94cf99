"""Prove a setpoint stream whole, self-consistent and physically playable before anything moves.

Checks, in order, stopping at the first problem: both magics, footer, summary CRC, the metadata
(every value finite, limits positive, a travel range with min ≤ max), optionally its agreement
with a machine file, the data section record by record up to DataEnd and its data-section CRC
(computed in blocks), that the summary's chunk indexes match the chunks found, then per chunk:
chunk CRC, record framing against the message indexes, sample times contiguous at the stated
period (log = publish = k·T_s), no NaN/inf, every sample within the metadata limits and the
travel range, positions continuous with the velocities and velocities with the accelerations
(trapezoidal rule), accelerations changing no faster than the jerk limit allows; the first and
the last sample at rest; finally message counts against Statistics and the metadata's sample
count. Every chunk's digest is recorded, so a reader that passed plays only these bytes.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
from mcap.opcode import Opcode
from mcap.records import DataEnd, Header

from ..errors import StreamError, printable
from . import schema as S
from ._layout import MALFORMED, _read, record_head
from .reader import StreamReader

LIMIT_REL_TOL = 1e-6
"""|jerk|, |acc|, |vel| may exceed the metadata peak by this fraction (float rounding); the
same relative headroom applies to every bound below that is derived from the jerk limit."""
POSITION_RANGE_TOL_MM = 1e-6
"""Positions may leave the metadata travel range by this much (mm)."""
CONTINUITY_TOL_MM = 1e-4
"""Allowed |p[k+1] − p[k] − T_s·(v[k] + v[k+1])/2| beyond the trapezoidal rule's own error
bound J_peak·T_s³/12 (mm); 1e-4 mm is 1/24 of a BLU of the Tiara (20 mm / 8192 counts)."""
VELOCITY_CONSISTENCY_TOL_MM_S = 1e-6
"""Allowed |v[k+1] − v[k] − T_s·(a[k] + a[k+1])/2| beyond the trapezoidal rule's own error
bound J_peak·T_s²/4 (mm/s). The bound: with |da/dt| ≤ J the acceleration departs from the
chord between two samples by a tent of area at most J·T_s²/4 (reached when the jerk flips
from +J to −J mid-period, as joint mode does); this constant absorbs float rounding only."""
ACCEL_STEP_TOL_MM_S2 = 1e-6
"""Allowed |a[k+1] − a[k]| beyond J_peak·T_s (mm/s²): with |jerk| ≤ J the acceleration cannot
change by more in one period; float rounding only. (The jerk samples themselves are not
integrated: jerk is discontinuous inside a period, so a trapezoidal check of acceleration
against jerk could not be tighter than 2·J·T_s.)"""
REST_PERIODS = 1.0
"""The first and the last sample must be at rest: reachable from (and able to return to)
standstill within this many sample periods at |jerk| ≤ J_peak, i.e. |a| ≤ J·(n·T_s) and
|v| ≤ J·(n·T_s)²/2 with n = REST_PERIODS (0.018 mm/s and 120 mm/s² for the Tiara). Joint-mode
streams start and end at exactly zero; cartesian-mode streams start one period into the first
move (|v|, |a| at 0.14 of these bounds)."""
STROKE_TOL_MM = 1e-6
"""With a machine: the stream's travel range must lie within [0, stroke_i] of every slide to
this (mm) — far inside the runtime's soft limits [−soft_margin_mm, stroke_i + soft_margin_mm]
(``RuntimeConfig``, 0.5 mm), so a verified stream never trips them by itself."""


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of :func:`verify_stream`.

    ``ok`` is True only if every check passed; otherwise ``problem`` names the first failure.
    ``samples`` counts the setpoints verified before stopping. ``max_*`` are the largest
    consistency errors met (position from velocity, velocity from acceleration, acceleration
    step). ``chunk_digests`` holds the SHA-256 digest of every chunk verified (in file order);
    :meth:`StreamReader.chunks` compares them as the samples are read. ``machine_checked``:
    the metadata was also checked against a machine file.
    """

    ok: bool
    problem: str | None
    samples: int
    duration_s: float = 0.0
    chunks: int = 0
    max_continuity_error_mm: float = 0.0
    peaks: dict = field(default_factory=dict)
    max_velocity_error_mm_s: float = 0.0
    max_accel_step_mm_s2: float = 0.0
    machine_checked: bool = False
    chunk_digests: tuple = field(default=(), repr=False)


_VALUE_FIELDS = ["position", "velocity", "acceleration", "jerk"]


class _Fail(Exception):
    pass


def _pair(r) -> str:
    return f"[{float(r[0]):g}, {float(r[1]):g}]"


def _finite_positive(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0


def check_meta(meta: S.StreamMeta) -> np.ndarray:
    """Metadata values finite and consistent, and not a ``--force``d infeasible program
    (summary ``feasible: false``); returns the travel range (6, 2). Raises _Fail."""
    if not _finite_positive(meta.sample_period_s):
        raise _Fail(f"metadata sample_period_s is not a positive number: {meta.sample_period_s}")
    limits = {"jerk_mm_s3": meta.jerk_mm_s3, "accel_mm_s2": meta.accel_mm_s2,
              "vel_mm_s": meta.vel_mm_s}
    if not all(_finite_positive(v) for v in limits.values()):
        raise _Fail(f"metadata limits are not positive numbers: {limits}")
    if meta.extra.get("feasible") is False:   # the compiler's message names the violation
        info = meta.extra.get("infeasible")
        msg = info.get("message") if isinstance(info, dict) else None
        raise _Fail(printable(msg) if isinstance(msg, str) and msg else
                    "the stream was compiled with --force from an infeasible program: for "
                    "inspection only, not for the machine")
    if meta.position_range_mm is None:
        raise _Fail("metadata position_range_mm missing (required: verify proves every "
                    "position within the travel range)")
    try:
        rng = np.asarray(meta.position_range_mm, float)
    except (TypeError, ValueError):
        rng = np.empty(0)
    if rng.shape != (6, 2):
        raise _Fail("metadata position_range_mm is not 6 (min, max) pairs")
    if not np.isfinite(rng).all():
        ax = int(np.argwhere(~np.isfinite(rng))[0][0])
        raise _Fail(f"metadata position_range_mm of axis {ax} is not finite: {_pair(rng[ax])}")
    if np.any(rng[:, 0] > rng[:, 1]):
        ax = int(np.flatnonzero(rng[:, 0] > rng[:, 1])[0])
        raise _Fail(f"metadata position_range_mm of axis {ax} has min > max: {_pair(rng[ax])}")
    return rng


def check_machine(meta: S.StreamMeta, rng: np.ndarray, machine) -> None:
    """The stream agrees with ``machine`` (a :class:`tiarapost.machine.Machine`): same machine
    hash, period = servo period, metadata limits within the machine's dynamics, travel range
    within [0, stroke] of each slide (± STROKE_TOL_MM). Raises _Fail."""
    if meta.machine_hash != machine.hash:
        raise _Fail(f"stream was compiled for machine {meta.machine_hash[:12]}…, the machine "
                    f"file is {machine.hash[:12]}…")
    period_ns = int(round(float(machine.servo.sample_period_s) * 1e9))
    if meta.period_ns != period_ns:
        raise _Fail(f"stream period {meta.period_ns} ns differs from the servo period "
                    f"{period_ns} ns")
    dyn = machine.dynamics
    for name in ("jerk_mm_s3", "accel_mm_s2", "vel_mm_s"):
        mine, theirs = getattr(meta, name), float(getattr(dyn, name))
        if mine > theirs * (1.0 + LIMIT_REL_TOL):
            raise _Fail(f"metadata {name} = {mine:g} exceeds the machine's {theirs:g}")
    stroke = np.asarray(machine.stroke, float)
    out = (rng[:, 0] < -STROKE_TOL_MM) | (rng[:, 1] > stroke + STROKE_TOL_MM)
    if out.any():
        ax = int(np.flatnonzero(out)[0])
        raise _Fail(f"metadata position_range_mm of axis {ax} {_pair(rng[ax])} leaves the "
                    f"slide's stroke [0, {stroke[ax]:g}] mm")


def _walk_data_section(r: StreamReader) -> set[int]:
    """Walk top-level records from the header to DataEnd; check the data-section CRC
    (incrementally, in blocks). Returns the offsets of the Chunk records found."""
    src, lay = r.source, r.layout
    end = lay.footer.summary_start
    pos = 8
    op, ln = record_head(src, pos, lay)
    if op != Opcode.HEADER or pos + 9 + ln > end:
        raise _Fail("first record is not an MCAP header")
    header = _read(Header, src.read(pos + 9, ln), 0, ln)
    if not header.library.startswith("tiarapost/"):
        raise _Fail(f"not written by tiarapost (library {header.library!r})")
    pos += 9 + ln
    chunks = set()
    while True:
        if pos + 9 > end:
            raise _Fail(f"data section ends without a DataEnd record (byte {pos})")
        op, ln = record_head(src, pos, lay)
        if pos + 9 + ln > end:
            raise _Fail(f"record at byte {pos} (opcode {op:#04x}) overruns the data section")
        if op == Opcode.CHUNK:
            chunks.add(pos)
        elif op == Opcode.DATA_END:
            data_end = _read(DataEnd, src.read(pos + 9, ln), 0, ln)
            if pos + 9 + ln != end:
                raise _Fail("bytes between DataEnd and the summary section")
            if data_end.data_section_crc == 0:
                raise _Fail("data-section CRC missing in DataEnd")
            crc = src.crc32(0, pos)
            if crc != data_end.data_section_crc:
                raise _Fail(f"data-section CRC mismatch (DataEnd {data_end.data_section_crc:#010x}"
                            f", computed {crc:#010x})")
            return chunks
        elif op in (Opcode.FOOTER, Opcode.HEADER) or op == 0:
            raise _Fail(f"unexpected record opcode {op:#04x} at byte {pos}")
        pos += 9 + ln


def _check_rest(x: np.ndarray, k: int, which: str, v_tol: float, a_tol: float) -> None:
    """Sample ``x`` (24 values) at rest: |v| ≤ v_tol and |a| ≤ a_tol on every axis."""
    for name, vals, tol, unit in (("velocity", x[6:12], v_tol, "mm/s"),
                                  ("acceleration", x[12:18], a_tol, "mm/s^2")):
        bad = np.flatnonzero(np.abs(vals) > tol)
        if bad.size:
            ax = int(bad[0])
            raise _Fail(f"sample {k} axis {ax}: the stream {which} in motion ({name} "
                        f"{vals[ax]:.6g} {unit}; at rest means |{name}| <= {tol:.3g} {unit})")


def _check(r: StreamReader, machine) -> dict:
    lay, meta = r.layout, r.meta
    rng = check_meta(meta)
    if machine is not None:
        check_machine(meta, rng, machine)
    found = _walk_data_section(r)
    if found != {c.chunk_start_offset for c in lay.chunk_indexes}:
        raise _Fail("chunk indexes in the summary do not match the chunks in the data section")
    T_ns = meta.period_ns
    T = T_ns * 1e-9
    J = meta.jerk_mm_s3
    limits = {"jerk": J, "acceleration": meta.accel_mm_s2, "velocity": meta.vel_mm_s}
    slack = 1.0 + LIMIT_REL_TOL
    # every stored value is the exact one rounded to its grid q (schema.QUANTUM, checked per
    # chunk): each bound below grows by what the rounding can add, |error| ≤ q/2 a value
    qp, qv, qa, qj = (S.QUANTUM[f] for f in _VALUE_FIELDS)
    grid = np.repeat([1.0 / qp, 1.0 / qv, 1.0 / qa, 1.0 / qj], 6)
    lim_vec = (np.repeat([limits["velocity"], limits["acceleration"], limits["jerk"]], 6) * slack
               + np.repeat([qv, qa, qj], 6) / 2)
    cont_tol = CONTINUITY_TOL_MM + J * T ** 3 / 12.0 + qp + T * qv / 2
    vel_tol = VELOCITY_CONSISTENCY_TOL_MM_S + J * T ** 2 / 4.0 * slack + qv + T * qa / 2
    step_tol = ACCEL_STEP_TOL_MM_S2 + J * T * slack + qa
    tol12 = np.repeat([cont_tol, vel_tol], 6)
    t_rest = REST_PERIODS * T
    rest = (J * t_rest ** 2 / 2.0 * slack + qv / 2, J * t_rest * slack + qa / 2)
    next_k = 0
    prev = None
    counts = {c: 0 for c in (*S.CHANNELS, *S.SCENE_CHANNELS)}
    peaks = {f: np.zeros(6) for f in limits}
    worst = np.zeros(3)
    digests = []
    lo = rng[:, 0] - POSITION_RANGE_TOL_MM - qp / 2
    hi = rng[:, 1] + POSITION_RANGE_TOL_MM + qp / 2
    for d in r.decoded(want_digests=True):
        digests.append(d.digest)
        rows = d.setpoints
        for c, v in d.counts.items():
            counts[c] += v
        n = rows.shape[0]
        if n == 0:
            continue
        t = rows["log_time"]
        want = (np.arange(next_k, next_k + n, dtype=np.uint64)) * np.uint64(T_ns)
        bad = np.flatnonzero((t != want) | (rows["publish_time"] != t))
        if bad.size:
            i = int(bad[0])
            raise _Fail(f"sample {next_k + i}: time {int(t[i])} ns, expected {int(want[i])} ns "
                        f"(not contiguous at {T_ns} ns)")
        if d.index.message_start_time != int(t[0]) or d.index.message_end_time < int(t[-1]):
            raise _Fail(f"chunk at byte {d.index.chunk_start_offset}: index times wrong")
        # one packed copy of the 24 doubles per row: position | velocity | acceleration | jerk
        X = np.ascontiguousarray(rows.view(S.SETPOINT_VALUES)["values"])
        if not np.isfinite(X).all():
            i, c = np.argwhere(~np.isfinite(X))[0]
            raise _Fail(f"sample {next_k + int(i)}: non-finite {_VALUE_FIELDS[c // 6]}")
        scaled = X * grid
        off = scaled != np.round(scaled)
        if off.any():
            i, c = np.argwhere(off)[0]
            raise _Fail(f"sample {next_k + int(i)}: {_VALUE_FIELDS[c // 6]} {X[i, c]!r} is not "
                        f"on the format's grid ({S.QUANTUM[_VALUE_FIELDS[c // 6]]!r})")
        a = np.abs(X[:, 6:])
        peak = a.max(axis=0)
        for q, f in enumerate(("velocity", "acceleration", "jerk")):
            np.maximum(peaks[f], peak[6 * q:6 * q + 6], out=peaks[f])
        if np.any(peak > lim_vec):
            i, c = np.argwhere(a > lim_vec)[0]
            f = _VALUE_FIELDS[1 + c // 6]
            raise _Fail(f"sample {next_k + int(i)} axis {int(c % 6)}: |{f}| = {a[i, c]:.6g} "
                        f"exceeds the metadata limit {limits[f]:.6g}")
        p = X[:, :6]
        out = (p < lo) | (p > hi)
        if out.any():
            i, ax = np.argwhere(out)[0]
            raise _Fail(f"sample {next_k + int(i)} axis {int(ax)}: position "
                        f"{p[i, ax]:.6f} mm outside the metadata range {_pair(rng[ax])}")
        if prev is None:
            _check_rest(X[0], 0, "starts", *rest)
            Xc, k_first = X, next_k
        else:
            Xc, k_first = np.concatenate([prev[None], X]), next_k - 1
        if Xc.shape[0] > 1:
            _check_steps(Xc, k_first, T, tol12, step_tol, worst)
        prev = X[-1].copy()
        next_k += n
    stats = lay.statistics.channel_message_counts
    for c, (topic, _sid) in (*S.CHANNELS.items(), *S.SCENE_CHANNELS.items()):
        if counts[c] != int(stats.get(c, 0)):
            raise _Fail(f"{topic}: {counts[c]} messages found, statistics say "
                        f"{int(stats.get(c, 0))}")
    if next_k != r.meta_samples:
        raise _Fail(f"{next_k} samples found, metadata says {r.meta_samples}")
    if next_k == 0:
        raise _Fail("stream has no setpoint samples")
    _check_rest(prev, next_k - 1, "ends", *rest)
    return dict(samples=next_k, chunks=len(lay.chunk_indexes), peaks=peaks,
                max_continuity_error_mm=float(worst[0]), max_velocity_error_mm_s=float(worst[1]),
                max_accel_step_mm_s2=float(worst[2]), chunk_digests=tuple(digests))


def _check_steps(Xc: np.ndarray, k_first: int, T: float, tol12: np.ndarray, step_tol: float,
                 worst: np.ndarray) -> None:
    """Consecutive samples of ``Xc`` (rows of 24 values, the first is sample ``k_first``):
    position vs velocity and velocity vs acceleration by the trapezoidal rule, and the
    acceleration step against the jerk limit. Updates ``worst`` (3,) in place."""
    D = np.diff(Xc[:, :18], axis=0)
    err = np.abs(D[:, :12] - (0.5 * T) * (Xc[:-1, 6:18] + Xc[1:, 6:18]))
    step = np.abs(D[:, 12:])
    e = np.array([err[:, :6].max(), err[:, 6:].max(), step.max()])
    np.maximum(worst, e, out=worst)
    if e[0] > tol12[0] or e[1] > tol12[6]:
        i, c = np.argwhere(err > tol12)[0]
        ax, k = int(c % 6), k_first + int(i)
        if c < 6:
            raise _Fail(f"samples {k}–{k + 1} axis {ax}: position step disagrees with the "
                        f"velocities by {err[i, c]:.3g} mm (tolerance {tol12[0]:.3g} mm)")
        raise _Fail(f"samples {k}–{k + 1} axis {ax}: velocity step disagrees with the "
                    f"accelerations by {err[i, c]:.3g} mm/s (tolerance {tol12[6]:.3g} mm/s)")
    if e[2] > step_tol:
        i, ax = np.argwhere(step > step_tol)[0]
        k = k_first + int(i)
        raise _Fail(f"samples {k}–{k + 1} axis {int(ax)}: acceleration changes by "
                    f"{step[i, ax]:.6g} mm/s^2 in one period, more than the jerk limit allows "
                    f"({step_tol:.6g} mm/s^2)")


def verify_stream(stream, machine=None) -> VerifyResult:
    """Check that ``stream`` (a path, or an open :class:`StreamReader`) is a whole,
    self-consistent setpoint stream that starts and ends at rest; with ``machine`` (a
    :class:`tiarapost.machine.Machine`) also that it was compiled for that machine.

    Never raises for a bad file: the result's ``problem`` names the first failure. An open
    reader is left open and its :attr:`~StreamReader.verified` set to the result, so its
    :meth:`~StreamReader.chunks` then yields only the bytes verified (or raises).
    """
    if isinstance(stream, StreamReader):
        r, own = stream, False
    else:
        try:
            r, own = StreamReader(os.fspath(stream)), True
        except StreamError as exc:
            return VerifyResult(False, str(exc), 0)
    path = r.path
    try:
        found = _check(r, machine)
        res = VerifyResult(True, None,
                           duration_s=max(found["samples"] - 1, 0) * r.meta.period_ns * 1e-9,
                           machine_checked=machine is not None, **found)
    except (_Fail, StreamError) as exc:
        msg = str(exc)
        res = VerifyResult(False, msg if msg.startswith(path) else f"{path}: {msg}", 0)
    except MALFORMED as exc:
        res = VerifyResult(False, f"{path}: malformed MCAP file ({type(exc).__name__}: {exc})", 0)
    finally:
        if own:
            r.close()
    if not own:
        r.verified = res
    return res
