"""Wire format of the setpoint stream: channels, ros2msg schemas, CDR row layouts, metadata.

Every message is CDR (little endian, encapsulation ``00 01 00 00``) of a fixed-size ros2msg
type, so a whole MCAP Message record (opcode, length, channel, sequence, log/publish time, CDR
payload) is one row of a packed numpy structured dtype. ``docs/stream-format.md`` describes the
layout and why it was chosen.
"""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import StreamError

FORMAT_VERSION = 3
#: Version 3: every stored value lies on a power-of-two grid (QUANTUM, as version 2), every
#: Message has sequence 0 (the log time numbers the samples), and the setpoint chunks hold
#: /setpoints alone, /preview and /tool_pose (50 Hz) in a side chunk before each, so zstd sees
#: records repeating at a fixed stride; positions on 2⁻¹² mm, zstd level 1: ≤ 40 B a sample
#: with the message indexes (version 2: 45–46, version 1, full float64 noise: 108–163).
#: Per-block summaries live in their own Metadata record (BLOCKS_NAME).
QUANTUM = {"position": 2.0 ** -12,      # mm: 0.24 µm = BLU/10 (BLU 20/8192 mm), error ≤ 0.12 µm
           "velocity": 2.0 ** -8,       # mm/s
           "acceleration": 2.0 ** -2,   # mm/s²
           "jerk": 1.0,                 # mm/s³
           "g": 2.0 ** -13,             # mm (tool tip)
           "n": 2.0 ** -30}             # tool axis (unit vector, ≈ 1e-9)
"""The grid of each stored field (``docs/stream-format.md``, "Compact values"): a value is
stored as ``round(x / q) · q``, exactly representable in float64. ``verify`` adds the stated
quantisation error to every bound it checks."""
BLOCKS_NAME = "tiarapost.blocks"
"""Metadata record with the compiler's per-block lists (one JSON value per key), read only on
request (``StreamReader.block_summary()``), so opening a 1M-block stream stays small."""
#: keys of ``StreamMeta.extra`` (and of its ``deviation``) that hold one entry per block
PER_BLOCK_KEYS = ("blocks",)
PER_BLOCK_DEVIATION_KEYS = ("per_block_max_mm",)
PROFILE = "ros2"  # mcap well-known profile for ros2msg/cdr
METADATA_NAME = "tiarapost"
ATTACHMENT_MEDIA_TYPE = "text/plain"
DEFAULT_PERIOD_NS = 300_000

SETPOINT_TOPIC = "/setpoints"
PREVIEW_TOPIC = "/preview"
POSE_TOPIC = "/tool_pose"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

SETPOINT_SCHEMA_NAME = "tiarapost/msg/Setpoint"
SETPOINT_SCHEMA = b"""\
# One 0.3 ms setpoint sample of the six slides (tiarapost).
# Slide displacement from home in mm, and its time derivatives.
float64[6] position      # mm
float64[6] velocity      # mm/s
float64[6] acceleration  # mm/s^2
float64[6] jerk          # mm/s^3
int32 block              # source block index
uint32 line              # source program line (1-based)
"""
POSE_SCHEMA_NAME = "tiarapost/msg/ToolPose"
POSE_SCHEMA = b"""\
# Commanded tool pose (tiarapost), machine frame B.
float64[3] g   # tool-tip position G, mm
float64[3] n   # tool axis unit vector
int32 block    # source block index
"""

# Channel ids (fixed by this format) -> (topic, schema id)
SETPOINT_CHANNEL, PREVIEW_CHANNEL, POSE_CHANNEL = 1, 2, 3
SETPOINT_SCHEMA_ID, POSE_SCHEMA_ID = 1, 2
CHANNELS = {
    SETPOINT_CHANNEL: (SETPOINT_TOPIC, SETPOINT_SCHEMA_ID),
    PREVIEW_CHANNEL: (PREVIEW_TOPIC, SETPOINT_SCHEMA_ID),
    POSE_CHANNEL: (POSE_TOPIC, POSE_SCHEMA_ID),
}
SCHEMAS = {
    SETPOINT_SCHEMA_ID: (SETPOINT_SCHEMA_NAME, SETPOINT_SCHEMA),
    POSE_SCHEMA_ID: (POSE_SCHEMA_NAME, POSE_SCHEMA),
}

# Optional channels: the machine for Foxglove's 3-D panel (tiarapost.report.foxglove), JSON
# messages with Foxglove's own JSON schemas, in chunks of their own (docs/foxglove.md).
SCENE_CHANNEL, TF_CHANNEL = 4, 5
SCENE_SCHEMA_ID, TF_SCHEMA_ID = 3, 4
SCENE_CHANNELS = {SCENE_CHANNEL: ("/scene", SCENE_SCHEMA_ID), TF_CHANNEL: ("/tf", TF_SCHEMA_ID)}
SCENE_SCHEMA_NAMES = {SCENE_SCHEMA_ID: "foxglove.SceneUpdate", TF_SCHEMA_ID: "foxglove.FrameTransform"}
SCENE_MESSAGE_ENCODING = "json"
SCENE_SCHEMA_ENCODING = "jsonschema"


def scene_schemas() -> dict[int, tuple[str, bytes]]:
    """Schema id → (name, JSON schema bytes) of the optional 3-D scene channels."""
    from ..report.foxglove import schemas

    data = schemas()
    return {sid: (name, data[name]) for sid, name in SCENE_SCHEMA_NAMES.items()}


PREVIEW_INTERVAL_NS = 20_000_000  # /preview and /tool_pose: one message per ~20 ms (~50 Hz)

CDR_LE_HEADER = np.array([0, 1, 0, 0], dtype=np.uint8)

# MCAP Message record = opcode u8, length u64, channel u16, sequence u32, log u64, publish u64, data
_MESSAGE_HEAD = [("opcode", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                 ("log_time", "<u8"), ("publish_time", "<u8"), ("cdr", "u1", (4,))]
SETPOINT_RECORD = np.dtype(_MESSAGE_HEAD + [
    ("position", "<f8", (6,)), ("velocity", "<f8", (6,)), ("acceleration", "<f8", (6,)),
    ("jerk", "<f8", (6,)), ("block", "<i4"), ("line", "<u4")])
POSE_RECORD = np.dtype(_MESSAGE_HEAD + [("g", "<f8", (3,)), ("n", "<f8", (3,)), ("block", "<i4")])
SETPOINT_VALUES = np.dtype({"names": ["values"], "formats": [("<f8", (24,))],
                            "offsets": [SETPOINT_RECORD.fields["position"][1]],
                            "itemsize": SETPOINT_RECORD.itemsize})
"""View of a setpoint row's 24 contiguous doubles: position | velocity | acceleration | jerk."""
RECORD_HEAD_BYTES = 9  # opcode + length
assert SETPOINT_RECORD.itemsize == 235 and POSE_RECORD.itemsize == 87
MESSAGE_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


@dataclass(frozen=True)
class StreamMeta:
    """What a stream was compiled with; stored in the MCAP Metadata record ``"tiarapost"``.

    Attributes
    ----------
    sample_period_s : float
        Setpoint period T_s (s); sample k is at exactly ``k * round(T_s * 1e9)`` ns.
    jerk_mm_s3, accel_mm_s2, vel_mm_s : float
        Peak |jerk|, |acceleration|, |velocity| per slide the samples were planned within.
    interpolation : str
        Interpolation mode (e.g. ``"joint"``).
    machine_hash, program_hash, program_name : str
        Hash of the machine parameters, hash and name of the source program.
    extra : dict
        JSON-serialisable summary the compiler attaches (e.g. path deviation).
    position_range_mm : tuple of 6 (min, max) pairs, optional
        Slide travel limits (mm from home) the samples must stay within, if known.
    tiarapost_version : str
        Version of the writer (filled in by :func:`write_stream` if empty).
    """

    sample_period_s: float
    jerk_mm_s3: float
    accel_mm_s2: float
    vel_mm_s: float
    interpolation: str
    machine_hash: str
    program_hash: str
    program_name: str
    extra: dict = field(default_factory=dict)
    position_range_mm: tuple | None = None
    tiarapost_version: str = ""

    @property
    def period_ns(self) -> int:
        return int(round(self.sample_period_s * 1e9))


def _json_default(obj):
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


_OLD_FORMATS = {1: "full-precision values", 2: "interleaved /preview and /tool_pose"}
"""Formats this tiarapost refuses by name (compile again)."""
_FLOAT_KEYS = ("sample_period_s", "jerk_mm_s3", "accel_mm_s2", "vel_mm_s")
_STR_KEYS = ("interpolation", "machine_hash", "program_hash", "program_name", "tiarapost_version")


def quantize(x: np.ndarray, field: str) -> np.ndarray:
    """``x`` on the grid :data:`QUANTUM` of ``field`` (round half to even)."""
    q = QUANTUM[field]
    return np.round(np.asarray(x, dtype=float) / q) * q


JSON_SLICE_ITEMS = 1 << 16
"""List items per piece of a lazily encoded per-block value (:class:`JsonPieces`): ≈ 0.5–1 MB of
text at a time instead of a column's (or the record's) whole text."""


def _json_list_pieces(v):
    """``json.dumps(v, default=_json_default)`` in pieces: a list, tuple or other sequence (a
    :class:`~collections.abc.Sequence` whose slices are lists, such as
    ``interp.deviation_report.PerBlockMax`` or the per-block feed columns) encoded
    :data:`JSON_SLICE_ITEMS` items at a time (a numpy array sliced before its ``tolist()``, a
    sequence sliced from its arrays, so not even a column's whole list is made); the pieces
    joined are exactly the whole ``json.dumps`` (default separators)."""
    sliced = isinstance(v, np.ndarray) and v.ndim > 0
    listy = isinstance(v, (list, tuple)) or (isinstance(v, Sequence) and not isinstance(v, str))
    if not sliced and not listy and hasattr(v, "tolist"):
        v = v.tolist()
        listy = isinstance(v, list)
    if not (sliced or listy) or not len(v):
        yield json.dumps(v if not listy or isinstance(v, (list, tuple)) else list(v),
                         default=_json_default)
        return
    yield "["
    for i in range(0, len(v), JSON_SLICE_ITEMS):
        part = v[i:i + JSON_SLICE_ITEMS]
        text = json.dumps(part.tolist() if sliced else part, default=_json_default)
        yield (", " if i else "") + text[1:-1]
    yield "]"


def _columns_pieces(rows):
    """The pieces of :func:`_columns_json` (``rows`` as there, re-iterable)."""
    if hasattr(rows, "columns"):
        cols = rows.columns()
    else:
        names = list(dict.fromkeys(k for r in rows for k in r))
        cols = ((k, [r.get(k) for r in rows]) for k in names)
    yield "{"
    for i, (k, v) in enumerate(cols):
        yield (", " if i else "") + json.dumps(k) + ": "
        yield from _json_list_pieces(v)
        del v
    yield "}"


def _columns_json(rows) -> str:
    """Per-block rows (dicts; or an object whose ``columns()`` yields ``(name, list)`` pairs)
    as one JSON object of columns, ``{"index": [...], "line": [...], ...}``, built a column at
    a time (no million dicts). The stream writer does not build this text: it writes the
    pieces (:class:`JsonPieces`) straight into the file."""
    return "".join(_columns_pieces(list(rows) if not hasattr(rows, "columns") else rows))


JSON_KEEP_BYTES = 1 << 23
"""Text of a :class:`JsonPieces` value kept from ``nbytes()`` for ``pieces()`` when it is no
longer than this (8 MiB, ≈ 100k blocks): encoded once instead of twice; a longer one (the
≈ 80 MB of a 1M-block program) is encoded again rather than held."""


class JsonPieces:
    """A per-block value of the :data:`BLOCKS_NAME` record kept unencoded: ``pieces()`` yields
    its JSON text (ASCII, ``json.dumps``'s) a slice at a time, ``nbytes()`` its encoded length
    (one pass of encoding), ``str()`` the whole text (tests). The writer sizes the record with
    ``nbytes()`` and then writes ``pieces()``: the text of that pass is handed to the next
    ``pieces()`` if it is at most :data:`JSON_KEEP_BYTES` long, otherwise encoded again, so
    the ≈ 80 MB text of a 1M-block program is never held whole, nor twice (issue 14)."""

    def __init__(self, make):
        self._make = make            # () -> iterator of str pieces, callable more than once
        self._kept = None            # the pieces of the last nbytes(), for the next pieces()

    def pieces(self):
        kept, self._kept = self._kept, None
        return iter(kept) if kept is not None else self._make()

    def nbytes(self) -> int:
        kept, n = [], 0
        for p in self._make():
            n += len(p)              # ASCII (json.dumps escapes the rest): one byte a character
            if kept is not None:
                kept.append(p)
                if n > JSON_KEEP_BYTES:
                    kept = None
        self._kept = kept
        return n

    def __str__(self) -> str:
        return "".join(self._make())


def rows_from_columns(doc: dict) -> list[dict]:
    """Inverse of :func:`_columns_json` (after ``json.loads``): the list of row dicts."""
    names = list(doc)
    return [dict(zip(names, vals)) for vals in zip(*(doc[k] for k in names))]


def split_per_block(extra: dict) -> tuple[dict, dict[str, JsonPieces]]:
    """(``extra`` without its per-block lists, those lists as the :data:`BLOCKS_NAME` record's
    string map: key → JSON (a :class:`JsonPieces`, encoded only when written),
    ``deviation.`` prefixed for the deviation's)."""
    extra = dict(extra)
    out = {}
    for k in PER_BLOCK_KEYS:
        if k in extra:
            rows = extra.pop(k)
            if not hasattr(rows, "columns"):
                rows = list(rows)    # dict rows: encoded twice (nbytes, pieces)
            out[k] = JsonPieces(lambda rows=rows: _columns_pieces(rows))
    dev = extra.get("deviation")
    if isinstance(dev, dict):
        dev = dict(dev)
        for k in PER_BLOCK_DEVIATION_KEYS:
            if k in dev:
                v = dev.pop(k)
                out[f"deviation.{k}"] = JsonPieces(lambda v=v: _json_list_pieces(v))
        extra["deviation"] = dev
    return extra, out


def meta_to_record(meta: StreamMeta, samples: int) -> dict[str, str]:
    """The Metadata record's string map: numbers as ``repr``, strings as they are, the travel
    range, the quantisation grid and the compiler's ``summary`` (without its per-block lists,
    :func:`split_per_block`) as JSON, plus format version, period (ns), samples."""
    out = {"format_version": str(FORMAT_VERSION), "sample_period_ns": str(meta.period_ns),
           "samples": str(int(samples)), "quantization": json.dumps(QUANTUM)}
    out.update({k: repr(float(getattr(meta, k))) for k in _FLOAT_KEYS})
    out.update({k: str(getattr(meta, k)) for k in _STR_KEYS})
    rng = None if meta.position_range_mm is None else [
        [float(lo), float(hi)] for lo, hi in meta.position_range_mm]
    out["position_range_mm"] = json.dumps(rng)
    out["summary"] = json.dumps(split_per_block(meta.extra)[0], default=_json_default)
    return out


def meta_from_record(data: dict[str, str]) -> tuple[StreamMeta, int]:
    """Inverse of :func:`meta_to_record`; returns ``(meta, samples)``. Raises StreamError."""
    try:
        version = int(data["format_version"])
        if version in _OLD_FORMATS:
            raise StreamError(f"stream format version {version} ({_OLD_FORMATS[version]}) is "
                              f"no longer read (this tiarapost reads {FORMAT_VERSION}): "
                              "compile the program again with this tiarapost")
        if version != FORMAT_VERSION:
            raise StreamError(f"unsupported stream format version {version} "
                              f"(this tiarapost reads {FORMAT_VERSION})")
        if json.loads(data["quantization"]) != QUANTUM:
            raise StreamError("metadata quantization is not this format's grid "
                              f"({json.dumps(QUANTUM)})")
        kw = {k: float(data[k]) for k in _FLOAT_KEYS}
        kw.update({k: data[k] for k in _STR_KEYS})
        kw["extra"] = json.loads(data["summary"])
        if not isinstance(kw["extra"], dict):
            raise ValueError("summary is not a JSON object")
        rng = json.loads(data["position_range_mm"])
        kw["position_range_mm"] = None if rng is None else tuple(
            (float(lo), float(hi)) for lo, hi in rng)
        meta = StreamMeta(**kw)
        samples = int(data["samples"])
        if int(data["sample_period_ns"]) != meta.period_ns or meta.period_ns <= 0:
            raise StreamError("metadata: sample_period_ns does not match sample_period_s")
    except StreamError:
        raise
    except (KeyError, ValueError, TypeError) as exc:
        raise StreamError(f"metadata record {METADATA_NAME!r} is malformed: {exc!r}") from None
    return meta, samples
