"""The two user-space ends of the HAL FIFOs: rows into ``halstreamer``, rows out of ``halsampler``.

:func:`stream_rows` turns the verified chunks into the streamer's text rows (one per servo
period, :data:`.config.STREAM_COLUMNS`), framed by the arming hold and the final hold so that
HAL itself sequences arm → brake release → stream → brakes on → amplifiers off, exactly
to the period.
:class:`Feeder` writes them from a thread (``halstreamer`` blocks while the FIFO is full);
:class:`SampleReader` parses ``halsampler``'s lines from another, vectorised per read.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from .config import HOLD_AFTER, HOLD_BEFORE, SAMPLE_COLUMNS, STREAM_COLUMNS

_ROW = " ".join(["%.17g"] * 12 + ["%d"] * 5) + "\n"
N_SAMPLE = len(SAMPLE_COLUMNS)


def _rows(pos, vel, sample, block, line, run, release) -> bytes:
    n = len(pos)
    a = np.empty((n, len(STREAM_COLUMNS)))
    a[:, 0:6], a[:, 6:12] = pos, vel
    a[:, 12], a[:, 13], a[:, 14], a[:, 15], a[:, 16] = sample, block, line, run, release
    return ((_ROW * n) % tuple(a.ravel().tolist())).encode()


def hold_rows(at_mm, n: int, sample: int, run: int, release: int) -> bytes:
    at = np.broadcast_to(np.asarray(at_mm, float), (n, 6))
    return _rows(at, np.zeros((n, 6)), sample, 0, 0, run, release)


class Feeder(threading.Thread):
    """Writes the whole run into ``halstreamer``'s stdin: ``hold_n`` rows holding the first
    setpoint with the brakes on, ``hold_n`` with the brakes released, every stream sample,
    ``hold_n`` holding the last setpoint with the brakes on, one row with the amplifiers off.

    ``error`` is set (and the input closed: the FIFO then underruns and HAL stops itself) when
    the stream raises, skips a sample or ends before ``expected`` samples."""

    def __init__(self, proc, chunks, first_mm, hold_n: int, expected: int | None):
        super().__init__(daemon=True, name="halstreamer-feed")
        self.proc, self.chunks, self.first_mm = proc, chunks, first_mm
        self.hold_n, self.expected = hold_n, expected
        self.error: str | None = None
        self.samples = 0
        self.done = False

    def run(self) -> None:
        out = self.proc.stdin
        try:
            out.write(hold_rows(self.first_mm, self.hold_n, HOLD_BEFORE, 1, 0))
            out.write(hold_rows(self.first_mm, self.hold_n, HOLD_BEFORE, 1, 1))
            last, next_k = self.first_mm, None
            try:
                for ch in self.chunks:
                    if next_k is not None and ch.k0 != next_k:
                        self.error = f"sample {next_k} missing (got {ch.k0})"
                        return
                    n = len(ch)
                    out.write(_rows(ch.position, ch.velocity, ch.k0 + np.arange(n), ch.block,
                                    ch.line, 1, 1))
                    next_k, last = ch.k0 + n, ch.position[-1]
                    self.samples += n
            except Exception as exc:   # noqa: BLE001 - a changed/unreadable stream stops the run
                self.error = f"stream unreadable: {exc}"
                return
            if self.expected is not None and self.samples < self.expected:
                self.error = f"stream ended after {self.samples} of {self.expected} samples"
                return
            out.write(hold_rows(last, self.hold_n, HOLD_AFTER, 1, 0))
            out.write(hold_rows(last, 1, HOLD_AFTER, 0, 0))
            self.done = True
        except (BrokenPipeError, ValueError, OSError):
            pass   # halstreamer was ended (the run stopped)
        finally:
            try:
                out.close()
            except OSError:
                pass


def hold_count(period_s: float, delay_s: float) -> int:
    return int(math.ceil(delay_s / period_s - 1e-9))


class SampleReader(threading.Thread):
    """Reads ``halsampler``'s stdout; :meth:`take` returns the complete rows parsed since the
    last call, as an (N, 20) float array (columns :data:`.config.SAMPLE_COLUMNS`)."""

    def __init__(self, proc, raw_out=None):
        super().__init__(daemon=True, name="halsampler-read")
        self.proc, self.raw_out = proc, raw_out
        self._lock = threading.Lock()
        self._parts: list[bytes] = []
        self._tail = b""
        self.eof = False

    def run(self) -> None:
        f = self.proc.stdout
        while True:
            try:
                data = f.read1(1 << 16)
            except (OSError, ValueError):
                data = b""
            if not data:
                self.eof = True
                return
            with self._lock:
                self._parts.append(data)

    def take(self) -> np.ndarray:
        with self._lock:
            parts, self._parts = self._parts, []
        buf = self._tail + b"".join(parts)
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


def _numeric(words) -> bool:
    try:
        [float(w) for w in words]
    except ValueError:
        return False
    return True
