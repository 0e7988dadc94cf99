"""The run log: actual positions, following errors, DAC outputs, IO state and events → MCAP.

Two JSON channels (JSON Schema, so Foxglove plots every field):

* ``/runtime/servo`` — every ``decimation``-th cycle (default 10: 3.3 ms, 333 Hz; logging each
  0.3 ms cycle would cost more than the loop body): ``t_s``, ``setpoint_mm[6]``,
  ``actual_mm[6]``, ``following_error_counts[6]``, ``dac_codes[6]``, ``dac_V[6]``,
  ``inputs`` (the 32-bit Appendix B word), ``amplifiers_on``, ``brakes_hold``.
* ``/runtime/events`` — every event (arm, brakes_released, stop with reason/axis/sample, finished).

With the machine given, the log also shows the machine in Foxglove's 3-D panel
(:mod:`tiarapost.report.foxglove`: ``/scene``, ``/tf``): the *actual* slide positions of one
row in ``SCENE_ROWS_EVERY`` are kept (a few floats, 20 Hz) and turned into the platform pose by
FK and the scene messages when the log is closed — nothing is added to the servo cycle.

The outcome (the ``--json`` document: completed, stopped_by, events …) is a Metadata record
``tiarapost.run.result`` written at close, on every way a run ends. Log time = run time
(virtual or wall). Written to a temporary name (:mod:`tiarapost.outputs`, checked before the
run starts) and renamed at close.
"""
from __future__ import annotations

import json
from array import array

from ..outputs import AtomicFile

RESULT_METADATA = "tiarapost.run.result"

SERVO_SCHEMA = {
    "type": "object",
    "properties": {
        "t_s": {"type": "number"},
        "setpoint_mm": {"type": "array", "items": {"type": "number"}},
        "actual_mm": {"type": "array", "items": {"type": "number"}},
        "following_error_counts": {"type": "array", "items": {"type": "number"}},
        "dac_codes": {"type": "array", "items": {"type": "integer"}},
        "dac_V": {"type": "array", "items": {"type": "number"}},
        "inputs": {"type": "integer"},
        "amplifiers_on": {"type": "boolean"},
        "brakes_hold": {"type": "boolean"},
    },
}
EVENT_SCHEMA = {"type": "object", "properties": {"kind": {"type": "string"},
                                                 "reason": {"type": ["string", "null"]},
                                                 "t_s": {"type": "number"}}}
DEFAULT_DECIMATION = 10
SCENE_CHUNK_ROWS = 4096
"""FK of the kept rows is solved this many at a time when the log closes."""


def _plain(o):
    return o.item() if hasattr(o, "item") else str(o)


class RunLog:
    """MCAP run log writer (``mcap.writer.Writer``)."""

    def __init__(self, path, decimation: int = DEFAULT_DECIMATION, metadata: dict | None = None,
                 machine=None, period_s: float = 3e-4):
        from mcap.writer import Writer

        self._out = AtomicFile(path, "wb", what="run log")
        self.path = self._out.path
        self.decimation = max(1, int(decimation))
        self.w = Writer(self._out.file, enable_data_crcs=True)
        self.w.start(profile="", library="tiarapost.runtime")
        s1 = self.w.register_schema("tiarapost.ServoState", "jsonschema",
                                    json.dumps(SERVO_SCHEMA).encode())
        s2 = self.w.register_schema("tiarapost.RuntimeEvent", "jsonschema",
                                    json.dumps(EVENT_SCHEMA).encode())
        self.ch_servo = self.w.register_channel("/runtime/servo", "json", s1)
        self.ch_event = self.w.register_channel("/runtime/events", "json", s2)
        if metadata:
            self.w.add_metadata("tiarapost.run", {k: str(v) for k, v in metadata.items()})
        self.rows = 0
        self.machine = machine
        # the kept rows' times (ns) and actual slides (mm, 6 a row), flat typed arrays: 56 B a
        # row (an hours-long run at 20 Hz: ≈ 44 MB in 11 h, not a list of lists)
        self._scene_t = array("q")
        self._scene_mm = array("d")
        if machine is not None:
            from ..report.foxglove import scene_every

            self.scene_rows_every = max(1, scene_every(period_s) // self.decimation)

    def row(self, core, sp_counts) -> None:
        cpm = core.cpm
        t_ns = int(round(core.t_s() * 1e9))
        act = core.act
        doc = {"t_s": core.t_s(),
               "setpoint_mm": [round(s / cpm, 5) for s in sp_counts],
               "actual_mm": [round(a / cpm, 5) for a in act],
               "following_error_counts": [round(s - a, 1) for s, a in zip(sp_counts, act)],
               "dac_codes": list(core.codes),
               "dac_V": [round(c * core.lsb_V, 4) for c in core.codes],
               "inputs": int(core.word), "amplifiers_on": core.amps_on,
               "brakes_hold": core.brakes_hold}
        self.w.add_message(self.ch_servo, log_time=t_ns, publish_time=t_ns,
                           data=json.dumps(doc).encode(), sequence=self.rows)
        if self.machine is not None and self.rows % self.scene_rows_every == 0:
            self._scene_t.append(t_ns)
            self._scene_mm.extend(doc["actual_mm"])
        self.rows += 1

    def _write_scene(self) -> None:
        """The kept rows as Foxglove 3-D scene messages (pose by FK of the actual slides)."""
        import numpy as np

        from ..kinematics import forward
        from ..report import foxglove as fx

        ids = {}
        for topic, name in fx.TOPICS.items():
            sid = self.w.register_schema(name, "jsonschema", fx.schemas()[name])
            ids[topic] = self.w.register_channel(topic, "json", sid)
        times = np.frombuffer(self._scene_t, np.int64)
        slides = np.frombuffer(self._scene_mm, np.float64).reshape(-1, 6)
        t0 = int(times[0]) if len(times) else 0

        def write(msgs) -> None:          # each chunk's messages as they are made
            for topic, t_ns, data in msgs:
                self.w.add_message(ids[topic], log_time=t_ns, publish_time=t_ns, data=data)

        write(fx.static_messages(self.machine, t0))
        guess = None
        for lo in range(0, len(times), SCENE_CHUNK_ROWS):
            t = times[lo:lo + SCENE_CHUNK_ROWS]
            lam = slides[lo:lo + SCENE_CHUNK_ROWS]
            fk = forward(self.machine, lam, *(guess or ()))
            ok = fk.converged
            write(fx.moving_messages(self.machine, t[ok], lam[ok], fk.G[ok], fk.n[ok],
                                     fk.spin_deg[ok]))
            if ok.any():
                guess = (fk.G[ok][-1], fk.n[ok][-1])

    def event(self, ev: dict) -> None:
        t_ns = int(round(ev["t_s"] * 1e9))
        self.w.add_message(self.ch_event, log_time=t_ns, publish_time=t_ns,
                           data=json.dumps(ev).encode())

    def close(self, result: dict | None = None) -> None:
        """Write the outcome (``result``, the run's JSON document) and commit the file."""
        if self._out.done:
            return
        try:
            doc = {k: v if isinstance(v, str) else json.dumps(v, default=_plain)
                   for k, v in (result or {"completed": False, "stopped_by": "error"}).items()}
            if self.machine is not None:
                self._write_scene()
            self.w.add_metadata(RESULT_METADATA, doc)
            self.w.finish()
        except BaseException:
            self._out.discard()
            raise
        self._out.commit()
