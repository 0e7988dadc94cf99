"""Prove a setpoint stream whole and self-consistent before anything moves (vectorized).

Checks, in order, stopping at the first problem: both magics, footer, summary CRC, the data
section record by record up to DataEnd and its data-section CRC, that the summary's chunk
indexes match the chunks found, channels/schemas/metadata, then per chunk: chunk CRC, record
framing against the message indexes, sample times contiguous at the stated period
(log = publish = k·T_s), no NaN/inf, every sample within the metadata limits, and positions
continuous with the velocities (trapezoidal rule); finally message counts against Statistics
and the metadata's sample count.
"""
from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np
from mcap.opcode import Opcode
from mcap.records import DataEnd, Header

from ..errors import StreamError
from . import schema as S
from .reader import MALFORMED, StreamReader, _read

LIMIT_REL_TOL = 1e-6
"""|jerk|, |acc|, |vel| may exceed the metadata peak by this fraction (float rounding)."""
POSITION_RANGE_TOL_MM = 1e-6
"""Positions may leave the metadata travel range by this much (mm)."""
CONTINUITY_TOL_MM = 1e-4
"""Allowed |p[k+1] − p[k] − T_s·(v[k] + v[k+1])/2| beyond the trapezoidal rule's own error
bound J_peak·T_s³/12 (mm); 1e-4 mm is 1/24 of a BLU of the Tiara (20 mm / 8192 counts)."""


@dataclass(frozen=True)
class VerifyResult:
    """Outcome of :func:`verify_stream`.

    ``ok`` is True only if every check passed; otherwise ``problem`` names the first failure.
    ``samples`` counts the setpoints verified before stopping.
    """

    ok: bool
    problem: str | None
    samples: int
    duration_s: float = 0.0
    chunks: int = 0
    max_continuity_error_mm: float = 0.0
    peaks: dict = field(default_factory=dict)


_VALUE_FIELDS = ["position", "velocity", "acceleration", "jerk"]


class _Fail(Exception):
    pass


def _walk_data_section(buf, lay) -> set[int]:
    """Walk top-level records from the header to DataEnd; check the data-section CRC.

    Returns the offsets of the Chunk records found."""
    end = lay.footer.summary_start
    pos = 8
    op, ln = struct.unpack_from("<BQ", buf, pos)
    if op != Opcode.HEADER:
        raise _Fail("first record is not an MCAP header")
    header = _read(Header, buf, pos + 9, ln)
    if not header.library.startswith("tiarapost/"):
        raise _Fail(f"not written by tiarapost (library {header.library!r})")
    pos += 9 + ln
    chunks = set()
    while True:
        if pos + 9 > end:
            raise _Fail(f"data section ends without a DataEnd record (byte {pos})")
        op, ln = struct.unpack_from("<BQ", buf, pos)
        if pos + 9 + ln > end:
            raise _Fail(f"record at byte {pos} (opcode {op:#04x}) overruns the data section")
        if op == Opcode.CHUNK:
            chunks.add(pos)
        elif op == Opcode.DATA_END:
            data_end = _read(DataEnd, buf, pos + 9, ln)
            if pos + 9 + ln != end:
                raise _Fail("bytes between DataEnd and the summary section")
            if data_end.data_section_crc == 0:
                raise _Fail("data-section CRC missing in DataEnd")
            crc = zlib.crc32(buf[:pos])
            if crc != data_end.data_section_crc:
                raise _Fail(f"data-section CRC mismatch (DataEnd {data_end.data_section_crc:#010x}"
                            f", computed {crc:#010x})")
            return chunks
        elif op in (Opcode.FOOTER, Opcode.HEADER) or op == 0:
            raise _Fail(f"unexpected record opcode {op:#04x} at byte {pos}")
        pos += 9 + ln


def _check(r: StreamReader) -> tuple[int, int, float, dict]:
    buf, lay, meta = r.buffer, r.layout, r.meta
    found = _walk_data_section(buf, lay)
    if found != {c.chunk_start_offset for c in lay.chunk_indexes}:
        raise _Fail("chunk indexes in the summary do not match the chunks in the data section")
    T_ns = meta.period_ns
    T = T_ns * 1e-9
    limits = {"jerk": meta.jerk_mm_s3, "acceleration": meta.accel_mm_s2,
              "velocity": meta.vel_mm_s}
    if not all(np.isfinite(v) and v > 0 for v in limits.values()):
        raise _Fail(f"metadata limits are not positive numbers: {limits}")
    rng = None
    if meta.position_range_mm is not None:
        rng = np.asarray(meta.position_range_mm, float)
        if rng.shape != (6, 2):
            raise _Fail("metadata position_range_mm is not 6 (min, max) pairs")
    lim_vec = np.repeat([limits["velocity"], limits["acceleration"], limits["jerk"]], 6) \
        * (1.0 + LIMIT_REL_TOL)
    cont_tol = CONTINUITY_TOL_MM + meta.jerk_mm_s3 * T ** 3 / 12.0
    next_k = 0
    prev_p = prev_v = None
    counts = {c: 0 for c in S.CHANNELS}
    peaks = {f: np.zeros(6) for f in limits}
    worst = 0.0
    for d in r.decoded():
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
        a = np.abs(X[:, 6:])
        peak = a.max(axis=0)
        for q, f in enumerate(("velocity", "acceleration", "jerk")):
            np.maximum(peaks[f], peak[6 * q:6 * q + 6], out=peaks[f])
        if np.any(peak > lim_vec):
            i, c = np.argwhere(a > lim_vec)[0]
            f = _VALUE_FIELDS[1 + c // 6]
            raise _Fail(f"sample {next_k + int(i)} axis {int(c % 6)}: |{f}| = {a[i, c]:.6g} "
                        f"exceeds the metadata limit {limits[f]:.6g}")
        p, v = X[:, :6], X[:, 6:12]
        if rng is not None:
            out = (p < rng[:, 0] - POSITION_RANGE_TOL_MM) | (p > rng[:, 1] + POSITION_RANGE_TOL_MM)
            if out.any():
                i, ax = np.argwhere(out)[0]
                raise _Fail(f"sample {next_k + int(i)} axis {int(ax)}: position "
                            f"{p[i, ax]:.6f} mm outside the metadata range {tuple(rng[ax])}")
        if prev_p is not None:
            p = np.concatenate([prev_p[None], p])
            v = np.concatenate([prev_v[None], v])
            k_first = next_k - 1
        else:
            k_first = next_k
        if p.shape[0] > 1:
            err = np.abs(np.diff(p, axis=0) - 0.5 * T * (v[1:] + v[:-1]))
            e = float(err.max())
            worst = max(worst, e)
            if e > cont_tol:
                i, ax = np.argwhere(err > cont_tol)[0]
                raise _Fail(f"samples {k_first + int(i)}–{k_first + int(i) + 1} axis {int(ax)}: "
                            f"position step disagrees with the velocities by {err[i, ax]:.3g} mm "
                            f"(tolerance {cont_tol:.3g} mm)")
        prev_p, prev_v = p[-1].copy(), v[-1].copy()
        next_k += n
    stats = lay.statistics.channel_message_counts
    for c, (topic, _sid) in S.CHANNELS.items():
        if counts[c] != int(stats.get(c, 0)):
            raise _Fail(f"{topic}: {counts[c]} messages found, statistics say "
                        f"{int(stats.get(c, 0))}")
    if next_k != r._meta_samples:
        raise _Fail(f"{next_k} samples found, metadata says {r._meta_samples}")
    if next_k == 0:
        raise _Fail("stream has no setpoint samples")
    return next_k, len(lay.chunk_indexes), worst, peaks


def verify_stream(path) -> VerifyResult:
    """Check that ``path`` is a whole, self-consistent setpoint stream. Never raises for a bad
    file: the result's ``problem`` names the first failure."""
    path = os.fspath(path)
    try:
        r = StreamReader(path)
    except StreamError as exc:
        return VerifyResult(False, str(exc), 0)
    with r:
        try:
            samples, chunks, worst, peaks = _check(r)
        except (_Fail, StreamError) as exc:
            msg = str(exc)
            return VerifyResult(False, msg if msg.startswith(path) else f"{path}: {msg}", 0)
        except MALFORMED as exc:
            return VerifyResult(False, f"{path}: malformed MCAP file ({type(exc).__name__}: "
                                f"{exc})", 0)
    return VerifyResult(True, None, samples, samples * r.meta.period_ns * 1e-9, chunks, worst,
                        {f: p for f, p in peaks.items()})
