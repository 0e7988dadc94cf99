"""The optional 3-D scene of a setpoint stream: Foxglove ``/scene`` and ``/tf`` JSON messages
(:mod:`tiarapost.report.foxglove`) built from the commanded samples at
:data:`~tiarapost.report.foxglove.SCENE_RATE_HZ`, packed into MCAP chunks of their own (the
setpoint chunks keep their fixed-size records). The static parts go first, at t = 0.

The moving messages are fixed-width JSON (``foxglove.FixedTemplate``), so the updates of a
chunk are rows of one numpy array — Message headers included — built without a Python loop
per update; variable-length messages (the static ones, or the ``%`` fallback when a number
does not fit its slot) go through :func:`_records`. The updates of several setpoint chunks
are built in one batch (:meth:`SceneTrack.build`: the ≈ 60 small numpy calls of a batch are
shared by ≈ 200 updates instead of 25, ``_chunkwriter.SCENE_BATCH``) and split back into one
scene chunk per setpoint chunk, so the file does not depend on the batch.
"""
from __future__ import annotations

import numpy as np
from mcap.opcode import Opcode

from . import schema as S
from ._chunk import _MESSAGE_HEAD      # opcode, length, channel, sequence, log time, publish time

_TIME_AT = 1 + 8 + 2 + 4             # byte of the log time in a Message record (publish: +8)
_TOPIC_CHANNEL = {topic: cid for cid, (topic, _sid) in S.SCENE_CHANNELS.items()}


def _records(msgs) -> tuple[bytes, dict[int, list], dict[int, list]]:
    """Message records of ``(topic, t_ns, data)`` back to back, with their times and offsets
    per channel."""
    parts, times, offsets = [], {c: [] for c in S.SCENE_CHANNELS}, {c: [] for c in S.SCENE_CHANNELS}
    pos = 0
    for topic, t_ns, data in msgs:
        cid = _TOPIC_CHANNEL[topic]
        head = _MESSAGE_HEAD.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + len(data), cid,
                          0, t_ns, t_ns)   # sequence 0, as every channel (format 3)
        times[cid].append(t_ns)
        offsets[cid].append(pos)
        parts += (head, data)
        pos += len(head) + len(data)
    return b"".join(parts), times, offsets


class SceneTrack:
    """Scene messages for a stream of ``machine`` at ``period_ns``."""

    def __init__(self, machine, period_ns: int):
        from ..report import foxglove as fx

        self.fx = fx
        self.machine = machine
        self.every = fx.scene_every(period_ns * 1e-9)
        self.period_ns = int(period_ns)
        self.started = False
        self._rows = None                    # (row template, tf length, scene length)
        self._taken: list[tuple] = []        # (t_ns, position, G, n) of each chunk to build

    def _row_template(self, tf_len: int, sc_len: int) -> np.ndarray:
        """One update's two Message records (``/tf`` then ``/scene``) with their times 0."""
        if self._rows is None or self._rows[1:] != (tf_len, sc_len):
            tf_cid, sc_cid = (_TOPIC_CHANNEL[t] for t in (self.fx.TF_TOPIC, self.fx.SCENE_TOPIC))
            head = (_MESSAGE_HEAD.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + tf_len, tf_cid, 0, 0, 0)
                    + bytes(tf_len)
                    + _MESSAGE_HEAD.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + sc_len, sc_cid, 0, 0, 0)
                    + bytes(sc_len))
            self._rows = (np.frombuffer(head, np.uint8), tf_len, sc_len)
        return self._rows[0]

    def take(self, k0: int, a: dict) -> None:
        """Keep the scene samples of the setpoint chunk ``a`` of the samples ``k0 …``
        (``block``; ``position`` quantized; ``G``, ``n`` as given: the rows drawn are quantized
        by :meth:`build`, as ``/tool_pose`` stores them) for the next :meth:`build`."""
        n = a["block"].shape[0]
        sel = np.arange((-k0) % self.every, n, self.every)
        self._taken.append(((k0 + sel) * self.period_ns, a["position"][sel], a["G"][sel],
                            a["n"][sel]))

    def pending(self) -> int:
        """Setpoint chunks taken since the last :meth:`build`."""
        return len(self._taken)

    def build(self) -> list[tuple[bytes, list] | None]:
        """For each setpoint chunk taken since the last call, in order: its scene chunk,
        (uncompressed chunk data, [(channel, log_times, offsets)]), or ``None`` (no update and
        nothing static). The moving messages of all of them are one :func:`moving_arrays`
        batch."""
        fx = self.fx
        taken, self._taken = self._taken, []
        if not taken:
            return []
        t, position, G, n = (np.concatenate(c) for c in zip(*taken))
        t = t.astype(np.int64)
        G, n = S.quantize(G, "g"), S.quantize(n, "n")
        batch = fx.moving_arrays(self.machine, t, position, G, n) if t.size else None
        out, at = [], 0
        for c in taken:
            part = slice(at, at + c[0].size)
            at = part.stop
            static = []
            if not self.started:
                static = fx.static_messages(self.machine, 0)
                self.started = True
            arrays, moving = None, []
            if c[0].size and batch is not None:
                arrays = batch[part]
            elif c[0].size:               # a number too wide for its slot in the batch:
                args = (self.machine, t[part], position[part], G[part], n[part])   # this
                arrays = fx.moving_arrays(*args)                        # chunk on its own
                if arrays is None:        # ... and in this chunk: the % path
                    moving = fx.moving_messages(*args)
            out.append(self._chunk(static, moving, arrays, t[part]))
        return out

    def _chunk(self, static: list, moving: list, arrays, t: np.ndarray):
        """One scene chunk: the ``static`` and ``moving`` messages, then the fixed-width
        updates ``arrays`` at times ``t`` (or ``None``)."""
        fx = self.fx
        if not static and not moving and arrays is None:
            return None
        head, times, offsets = _records(static + moving)
        index = [(cid, np.asarray(times[cid], np.uint64), np.asarray(offsets[cid], np.uint64))
                 for cid in S.SCENE_CHANNELS]
        if arrays is None:
            return head, [(c, tt, o) for c, tt, o in index if tt.size]
        tf_len = fx.fixed_template()[1]
        K, sc_len = arrays.shape[0], arrays.shape[1] - tf_len
        row = self._row_template(tf_len, sc_len)
        h = _MESSAGE_HEAD.size
        rows = np.repeat(row[None], K, axis=0)
        rows[:, h:h + tf_len] = arrays[:, :tf_len]
        rows[:, 2 * h + tf_len:] = arrays[:, tf_len:]
        stamp = np.repeat(t.astype("<u8")[:, None], 2, axis=1).view(np.uint8)   # (K, 16)
        rows[:, _TIME_AT:_TIME_AT + 16] = stamp
        rows[:, h + tf_len + _TIME_AT:h + tf_len + _TIME_AT + 16] = stamp
        start = np.uint64(len(head)) + np.arange(K, dtype=np.uint64) * np.uint64(row.size)
        tt = t.astype(np.uint64)
        moving_index = {_TOPIC_CHANNEL[fx.TF_TOPIC]: start,
                        _TOPIC_CHANNEL[fx.SCENE_TOPIC]: start + np.uint64(h + tf_len)}
        index = [(cid, np.concatenate([tms, tt]), np.concatenate([offs, moving_index[cid]]))
                 for cid, tms, offs in index]
        return head + rows.tobytes(), index
