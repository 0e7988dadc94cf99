"""The optional 3-D scene of a setpoint stream: Foxglove ``/scene`` and ``/tf`` JSON messages
(:mod:`tiarapost.report.foxglove`) built from the commanded samples at
:data:`~tiarapost.report.foxglove.SCENE_RATE_HZ`, packed into MCAP chunks of their own (the
setpoint chunks keep their fixed-size records). The static parts go first, at t = 0.
"""
from __future__ import annotations

import struct

import numpy as np
from mcap.opcode import Opcode

from . import schema as S

_HEAD = struct.Struct("<BQHIQQ")     # opcode, length, channel, sequence, log time, publish time
_TOPIC_CHANNEL = {topic: cid for cid, (topic, _sid) in S.SCENE_CHANNELS.items()}


class SceneTrack:
    """Scene messages for a stream of ``machine`` at ``period_ns``."""

    def __init__(self, machine, period_ns: int):
        from ..report import foxglove as fx

        self.fx = fx
        self.machine = machine
        self.every = fx.scene_every(period_ns * 1e-9)
        self.period_ns = int(period_ns)
        self.started = False

    def chunk(self, k0: int, a: dict) -> tuple[bytes, list] | None:
        """(uncompressed chunk data, [(channel, log_times, offsets)]) for the samples
        ``k0 …`` of the setpoint chunk ``a`` (its quantized arrays), or ``None``."""
        n = a["block"].shape[0]
        first = (-k0) % self.every
        sel = np.arange(first, n, self.every)
        msgs = []
        if not self.started:
            msgs += self.fx.static_messages(self.machine, 0)
            self.started = True
        if sel.size:
            t = (k0 + sel).astype(np.int64) * self.period_ns
            msgs += self.fx.moving_messages(self.machine, t, a["position"][sel], a["G"][sel],
                                            a["n"][sel])
        if not msgs:
            return None
        parts, times, offsets = [], {c: [] for c in S.SCENE_CHANNELS}, {c: [] for c in S.SCENE_CHANNELS}
        pos = 0
        for topic, t_ns, data in msgs:
            cid = _TOPIC_CHANNEL[topic]
            head = _HEAD.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + len(data), cid,
                              0, t_ns, t_ns)   # sequence 0, as every channel (format 3)
            times[cid].append(t_ns)
            offsets[cid].append(pos)
            parts += (head, data)
            pos += len(head) + len(data)
        index = [(cid, np.asarray(times[cid], np.uint64), np.asarray(offsets[cid], np.uint64))
                 for cid in S.SCENE_CHANNELS if times[cid]]
        return b"".join(parts), index
