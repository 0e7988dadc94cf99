"""Read a run log (:mod:`tiarapost.runtime.log`) back: what ``info``, ``plot`` and ``verify``
show of a ``play --log`` file (commanded vs actual positions, following error per axis).

:func:`is_run_log` tells a run log from a setpoint stream by its channels; :func:`read_run_log`
returns a :class:`RunLogData` with the servo rows as arrays and the events and outcome as plain
data. Reading checks every CRC (``mcap``'s own reader) and that the rows are whole and in order;
a damaged file is a :class:`tiarapost.errors.StreamError` naming what is wrong.
"""
from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from ..errors import StreamError
from .log import RESULT_METADATA

SERVO_TOPIC = "/runtime/servo"
EVENT_TOPIC = "/runtime/events"


@dataclass(frozen=True)
class RunLogData:
    """A run log's content.

    Attributes
    ----------
    path : str
    t_s : ndarray (n,)
        Run time of each servo row, s.
    setpoint_mm, actual_mm : ndarray (n, 6)
        Commanded and measured slide positions, mm from home.
    following_error_counts : ndarray (n, 6)
        Setpoint − actual, encoder counts.
    amplifiers_on, brakes_hold : ndarray (n,) bool
    events : list[dict]
        Every ``/runtime/events`` message (arm, brakes_released, stop, finished …).
    run : dict
        The ``tiarapost.run`` metadata record (backend, stream, …) as written.
    result : dict or None
        The outcome (``tiarapost.run.result``: completed, stopped_by …), ``None`` if missing.
    """

    path: str
    t_s: np.ndarray
    setpoint_mm: np.ndarray
    actual_mm: np.ndarray
    following_error_counts: np.ndarray
    amplifiers_on: np.ndarray
    brakes_hold: np.ndarray
    events: list
    run: dict
    result: dict | None

    @property
    def rows(self) -> int:
        return int(len(self.t_s))

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) > 1 else 0.0

    def max_following_error_counts(self) -> list[float]:
        """Largest |following error| per axis over the run (counts)."""
        if not len(self.t_s):
            return [0.0] * 6
        return [float(v) for v in np.abs(self.following_error_counts).max(axis=0)]

    def summary(self) -> dict:
        """The ``info --json`` document of a run log."""
        return {"file": self.path, "kind": "run log", "rows": self.rows,
                "duration_s": self.duration_s, "run": self.run, "result": self.result,
                "events": self.events,
                "max_following_error_counts": self.max_following_error_counts()}


def _channels(path: str):
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - any reader failure means: not a readable MCAP summary
        return None
    if summary is None:
        return None
    return {c.topic for c in summary.channels.values()}


def is_run_log(path: str) -> bool:
    """True when ``path`` is an MCAP file with the run log's servo channel."""
    topics = _channels(path)
    return bool(topics) and SERVO_TOPIC in topics


def _decoded(value: str):
    try:
        return json.loads(value)
    except (TypeError, ValueError):
        return value


_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4 + 8   # opcode, length, summary start/offset, crc; magic
_DATA_END_BYTES = 1 + 8 + 4                  # opcode, length, data section crc
_DATA_END = 0x0F
_CRC_BLOCK = 1 << 20


def _crc(fh, start: int, stop: int) -> int:
    fh.seek(start)
    crc, left = 0, stop - start
    while left > 0:
        block = fh.read(min(_CRC_BLOCK, left))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


def check_file_crcs(path: str) -> None:
    """The MCAP whole-file checks the record readers skip: the data section's CRC (DataEnd)
    and the summary's CRC (Footer) — so a flipped byte anywhere, message indexes included,
    is found. Raises :class:`StreamError`."""
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        if size < 8 + _DATA_END_BYTES + _FOOTER_BYTES:
            raise StreamError(f"{path}: too short for an MCAP file ({size} bytes)")
        fh.seek(size - _FOOTER_BYTES)
        footer = fh.read(_FOOTER_BYTES - 8)
        summary_start, _offset, summary_crc = struct.unpack_from("<QQI", footer, 9)
        if summary_start and summary_crc and _crc(fh, summary_start, size - 8 - 4) != summary_crc:
            raise StreamError(f"{path}: summary CRC mismatch (damaged run log)")
        end = (summary_start or size - _FOOTER_BYTES) - _DATA_END_BYTES
        fh.seek(end)
        rec = fh.read(_DATA_END_BYTES)
        if len(rec) < _DATA_END_BYTES or rec[0] != _DATA_END:
            raise StreamError(f"{path}: no DataEnd record where the summary says (damaged run log)")
        (data_crc,) = struct.unpack_from("<I", rec, 9)
        if data_crc and _crc(fh, 0, end) != data_crc:
            raise StreamError(f"{path}: data section CRC mismatch (damaged run log)")


def read_run_log(path: str) -> RunLogData:
    """Read and check a whole run log. Raises :class:`StreamError` if it is damaged."""
    from mcap.reader import make_reader

    try:
        check_file_crcs(path)
    except OSError as exc:
        raise StreamError(f"cannot read {path}: {exc.strerror or exc}") from None

    t, sp, act, fe, amps, brakes, events = [], [], [], [], [], [], []
    run: dict = {}
    result = None
    last_seq = -1
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            # every message is read, so that every chunk's CRC is checked (the 3-D scene too)
            for _schema, channel, message in reader.iter_messages(log_time_order=True):
                if channel.topic not in (SERVO_TOPIC, EVENT_TOPIC):
                    continue
                doc = json.loads(message.data)
                if channel.topic == EVENT_TOPIC:
                    events.append(doc)
                    continue
                if message.sequence != last_seq + 1:
                    raise StreamError(f"{path}: servo row {last_seq + 1} missing "
                                      f"(found {message.sequence})")
                last_seq = message.sequence
                t.append(doc["t_s"])
                sp.append(doc["setpoint_mm"])
                act.append(doc["actual_mm"])
                fe.append(doc["following_error_counts"])
                amps.append(doc["amplifiers_on"])
                brakes.append(doc["brakes_hold"])
            for rec in reader.iter_metadata():
                if rec.name == "tiarapost.run":
                    run = dict(rec.metadata)
                elif rec.name == RESULT_METADATA:
                    result = {k: _decoded(v) for k, v in rec.metadata.items()}
    except StreamError:
        raise
    except OSError as exc:
        raise StreamError(f"cannot read {path}: {exc.strerror or exc}") from None
    except Exception as exc:  # noqa: BLE001 - mcap raises many kinds for a damaged file
        raise StreamError(f"{path}: damaged run log ({type(exc).__name__}: {exc})") from None

    def arr(rows, dtype=float):
        a = np.asarray(rows, dtype=dtype)
        return a.reshape(-1, 6) if dtype is float else a.reshape(-1)

    return RunLogData(path=path, t_s=np.asarray(t, dtype=float), setpoint_mm=arr(sp),
                      actual_mm=arr(act), following_error_counts=arr(fe),
                      amplifiers_on=arr(amps, bool), brakes_hold=arr(brakes, bool),
                      events=events, run=run, result=result)


def check_run_log(data: RunLogData) -> str | None:
    """What is wrong with a run log that read back whole, or ``None``: the outcome record must
    be there (it is written on every way a run ends) and the rows finite and in time order."""
    if data.result is None:
        return f"{data.path}: no outcome record ({RESULT_METADATA}): the run did not close its log"
    if data.rows and not (np.all(np.isfinite(data.setpoint_mm))
                          and np.all(np.isfinite(data.actual_mm))):
        return f"{data.path}: non-finite positions in the servo rows"
    if data.rows > 1 and np.any(np.diff(data.t_s) <= 0):
        return f"{data.path}: servo rows out of time order"
    return None
