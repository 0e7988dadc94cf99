"""The two user-space ends of the HAL FIFOs, both files: rows into ``halstreamer``, rows out
of ``halsampler`` (docs/linuxcnc.md, "The feed").

:func:`write_rows` turns the verified chunks into the streamer's text rows (one per servo
period, :data:`.config.STREAM_COLUMNS`), framed by the arming hold and the final hold so that
HAL itself sequences arm → brake release → stream → brakes on → amplifiers off, exactly to the
period — the **whole run written before anything moves**, its SHA-256 taken as it is written.
:func:`open_rows` reads the file back through the descriptor ``halstreamer`` will get as its
stdin and checks that digest, so what HAL plays is byte for byte what was written from the
verified stream; while the run goes only C programs (``halstreamer``, ``rtapi_app``,
``halsampler``) stand between the file and the pins — a starved Python process cannot make
the FIFO run dry.
:class:`SampleReader` follows the file ``halsampler`` writes (nothing is lost when it lags),
vectorised per read.
"""
from __future__ import annotations

import hashlib
import math
import os

import numpy as np

from ...errors import RuntimeFault
from .config import HOLD_AFTER, HOLD_BEFORE, SAMPLE_COLUMNS, STREAM_COLUMNS

#: 17 significant digits: every float64 setpoint reaches HAL's double exactly
_ROW = " ".join(["%.17g"] * 12 + ["%d"] * 5) + "\n"
N_SAMPLE = len(SAMPLE_COLUMNS)
#: bytes read back per step of the digest check
_READ_BYTES = 1 << 20
#: samples-file bytes parsed per :meth:`SampleReader.take` (≈ 25 000 rows): a play that lags
#: far behind catches up in bounded steps, not one parse of the whole backlog
TAKE_BYTES = 4 << 20


def _rows(pos, vel, sample, block, line, run, release) -> bytes:
    n = len(pos)
    a = np.empty((n, len(STREAM_COLUMNS)))
    a[:, 0:6], a[:, 6:12] = pos, vel
    a[:, 12], a[:, 13], a[:, 14], a[:, 15], a[:, 16] = sample, block, line, run, release
    return ((_ROW * n) % tuple(a.ravel().tolist())).encode()


def hold_rows(at_mm, n: int, sample: int, run: int, release: int) -> bytes:
    at = np.broadcast_to(np.asarray(at_mm, float), (n, 6))
    return _rows(at, np.zeros((n, 6)), sample, 0, 0, run, release)


def hold_count(period_s: float, delay_s: float) -> int:
    return int(math.ceil(delay_s / period_s - 1e-9))


class Rows:
    """What :func:`write_rows` wrote: ``path``, ``samples`` (stream samples), ``rows`` (all
    rows, holds included), ``sha256`` (hex digest of the file's bytes)."""

    def __init__(self, path: str, samples: int, rows: int, sha256: str):
        self.path, self.samples, self.rows, self.sha256 = path, samples, rows, sha256


def write_rows(path: str, chunks, first_mm, hold_n: int, expected: int | None,
               interrupted=lambda: None) -> Rows:
    """Write the whole run to ``path``: ``hold_n`` rows holding the first setpoint with the
    brakes on, ``hold_n`` with the brakes released, every stream sample, ``hold_n`` holding
    the last setpoint with the brakes on, one row with the amplifiers off.

    Raises :class:`RuntimeFault` (nothing has moved yet) when the stream raises, skips a
    sample, ends before ``expected`` samples, or ``interrupted()`` returns a reason (checked
    per chunk: a signal during the preparation)."""
    h = hashlib.sha256()
    samples, next_k, last = 0, None, first_mm
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o400)
    with os.fdopen(fd, "wb") as out:
        def put(b: bytes) -> None:
            h.update(b)
            out.write(b)

        put(hold_rows(first_mm, hold_n, HOLD_BEFORE, 1, 0))
        put(hold_rows(first_mm, hold_n, HOLD_BEFORE, 1, 1))
        try:
            for ch in chunks:
                why = interrupted()
                if why:
                    raise RuntimeFault(f"interrupted by {why} before anything moved")
                if next_k is not None and ch.k0 != next_k:
                    raise RuntimeFault(f"stream not played: sample {next_k} missing (got "
                                       f"{ch.k0})")
                n = len(ch)
                put(_rows(ch.position, ch.velocity, ch.k0 + np.arange(n), ch.block, ch.line,
                          1, 1))
                next_k, last = ch.k0 + n, ch.position[-1]
                samples += n
        except RuntimeFault:
            raise
        except Exception as exc:   # noqa: BLE001 - a changed/unreadable stream: refused
            raise RuntimeFault(f"stream not played: stream unreadable: {exc}") from None
        if expected is not None and samples < expected:
            raise RuntimeFault(f"stream not played: stream ended after {samples} of {expected} "
                               "samples")
        put(hold_rows(last, hold_n, HOLD_AFTER, 1, 0))
        put(hold_rows(last, 1, HOLD_AFTER, 0, 0))
    return Rows(path, samples, samples + 3 * hold_n + 1, h.hexdigest())


def open_rows(rows: Rows):
    """The rows file opened read-only, its digest checked through that descriptor and the
    position back at 0: ``halstreamer``'s stdin. Raises :class:`RuntimeFault` on a mismatch."""
    f = open(rows.path, "rb")
    try:
        h = hashlib.sha256()
        while True:
            b = f.read(_READ_BYTES)
            if not b:
                break
            h.update(b)
        if h.hexdigest() != rows.sha256:
            raise RuntimeFault(f"the rows file {rows.path} changed after it was written "
                               "(SHA-256 mismatch): nothing moved")
        f.seek(0)
    except BaseException:
        f.close()
        raise
    return f


class SampleReader:
    """Follows the file ``halsampler`` writes; :meth:`take` returns the complete rows added
    since the last call (at most :data:`TAKE_BYTES` of them), as an (N, 20) float array
    (columns :data:`.config.SAMPLE_COLUMNS`), and copies their text to ``raw_out``."""

    def __init__(self, path: str, raw_out=None):
        self.f = open(path, "rb")
        self.raw_out = raw_out
        self._tail = b""

    def take(self) -> np.ndarray:
        buf = self._tail + self.f.read(TAKE_BYTES)
        cut = buf.rfind(b"\n") + 1
        self._tail = buf[cut:]
        if not cut:
            return np.empty((0, N_SAMPLE))
        text = buf[:cut]
        if self.raw_out is not None:
            self.raw_out.write(text)
        try:
            vals = np.array(text.split(), float)
        except ValueError:   # not a number somewhere: keep the well-formed rows
            lines = [ln.split() for ln in text.splitlines()]
            vals = np.array([w for w in lines if len(w) == N_SAMPLE and _numeric(w)],
                            float).ravel()
        n = len(vals) // N_SAMPLE
        return vals[:n * N_SAMPLE].reshape(n, N_SAMPLE)

    def close(self) -> None:
        self.f.close()


def _numeric(words) -> bool:
    try:
        [float(w) for w in words]
    except ValueError:
        return False
    return True
