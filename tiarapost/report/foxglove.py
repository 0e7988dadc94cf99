"""The machine in Foxglove's 3-D panel: ``foxglove.SceneUpdate`` and ``foxglove.FrameTransform``
messages (JSON, with Foxglove's own JSON schemas, vendored in ``foxglove_schemas.json``) that
show the hexapod moving along the program.

Frames: ``world`` (Z up, as the 3-D panel draws it) → ``base`` (frame B, whose Z points at the
floor, §3.3: a half turn about X) → ``platform`` (origin at the tool tip G, rotation ^B R_G of
eq 3.20). Entities:

* ``machine`` (in ``base``, once, for ever): the six slide rails, home to full stroke;
* ``platform`` (in ``platform``, once, for ever): the platform's joint hexagon and the tool;
* ``struts`` (in ``base``, at ``SCENE_RATE_HZ``): each leg from its carriage S_i = F_l,i + λ_i U_i
  to its platform joint P_i (eq 3.28), and the carriages as cubes.

:func:`static_messages` and :func:`moving_messages` return ``(topic, log_time_ns, data)`` for
the stream writer (and the run log); :data:`TOPICS` names the channels and their schemas.
"""
from __future__ import annotations

import json
import re
from functools import lru_cache
from importlib import resources

import numpy as np

SCENE_TOPIC = "/scene"
TF_TOPIC = "/tf"
TOPICS = {SCENE_TOPIC: "foxglove.SceneUpdate", TF_TOPIC: "foxglove.FrameTransform"}
SCENE_RATE_HZ = 20.0
"""Moving parts are sent 20 times a second (≈ 1 KB each: a few bytes per 0.3 ms sample)."""
TOOL_LENGTH_MM = 120.0
"""Length of the tool drawn from the tip along n (a picture, not the machine's tool)."""
CUBE_MM = 60.0
DIGITS = 3
"""Coordinates are rounded to µm in the JSON (smaller messages; the stream keeps full precision)."""

_RAIL = {"r": 0.45, "g": 0.45, "b": 0.5, "a": 1.0}
_LEG = {"r": 0.95, "g": 0.55, "b": 0.1, "a": 1.0}
_PLATFORM = {"r": 0.2, "g": 0.45, "b": 0.85, "a": 1.0}
_TOOL = {"r": 0.85, "g": 0.1, "b": 0.1, "a": 1.0}
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}
_FOREVER = {"sec": 0, "nsec": 0}


@lru_cache(maxsize=1)
def schemas() -> dict[str, bytes]:
    """Schema name → JSON schema bytes (Foxglove's, from ``@foxglove/schemas``)."""
    doc = json.loads(resources.files("tiarapost.report").joinpath(
        "foxglove_schemas.json").read_text(encoding="utf-8"))
    return {name: json.dumps(doc[name]).encode() for name in TOPICS.values()}


def _time(t_ns: int) -> dict:
    return {"sec": int(t_ns // 1_000_000_000), "nsec": int(t_ns % 1_000_000_000)}


def _pt(p) -> dict:
    return {"x": round(float(p[0]), DIGITS), "y": round(float(p[1]), DIGITS),
            "z": round(float(p[2]), DIGITS)}


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w) of rotation matrices R (N, 3, 3) → (N, 4) (Shepperd)."""
    R = np.asarray(R, dtype=float).reshape(-1, 3, 3)
    tr = np.trace(R, axis1=1, axis2=2)
    q = np.empty((len(R), 4))
    d = np.stack([R[:, 0, 0], R[:, 1, 1], R[:, 2, 2], tr], axis=1)
    k = np.argmax(d, axis=1)
    for i in range(4):        # four branches, each vectorized over its rows
        s = k == i
        if not s.any():
            continue
        r = R[s]
        if i == 3:
            w = np.sqrt(1.0 + tr[s]) * 2.0
            q[s] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / w, (r[:, 0, 2] - r[:, 2, 0]) / w,
                             (r[:, 1, 0] - r[:, 0, 1]) / w, w / 4.0], axis=1)
            continue
        j, l = (i + 1) % 3, (i + 2) % 3
        w = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, l, l]) * 2.0
        out = np.empty((int(s.sum()), 4))
        out[:, i] = w / 4.0
        out[:, j] = (r[:, j, i] + r[:, i, j]) / w
        out[:, l] = (r[:, l, i] + r[:, i, l]) / w
        out[:, 3] = (r[:, l, j] - r[:, j, l]) / w
        q[s] = out
    return q


def _entity(t_ns, frame, ident, lines=(), cubes=(), cylinders=(), lifetime=_FOREVER) -> dict:
    return {"timestamp": _time(t_ns), "frame_id": frame, "id": ident, "lifetime": lifetime,
            "frame_locked": True, "metadata": [], "arrows": [], "cubes": list(cubes),
            "spheres": [], "cylinders": list(cylinders), "lines": list(lines), "triangles": [],
            "texts": [], "models": []}


def _line(points, color, thickness_mm, kind=2) -> dict:
    return {"type": kind, "pose": _IDENTITY, "thickness": thickness_mm, "scale_invariant": False,
            "points": [_pt(p) for p in points], "color": color, "colors": [], "indices": []}


def _tf(t_ns, parent, child, xyz, quat) -> bytes:
    return json.dumps({"timestamp": _time(t_ns), "parent_frame_id": parent,
                       "child_frame_id": child, "translation": _pt(xyz),
                       "rotation": {"x": float(quat[0]), "y": float(quat[1]),
                                    "z": float(quat[2]), "w": float(quat[3])}}).encode()


def static_messages(machine, t_ns: int = 0) -> list[tuple[str, int, bytes]]:
    """The frames ``world → base`` and the parts that do not move (or move rigidly with the
    platform frame): sent once at the start."""
    m = machine
    rails = np.stack([m.F_l, m.F_l + m.stroke[:, None] * m.U], axis=1).reshape(-1, 3)
    hexagon = m.P_G
    tool = [{"pose": {"position": {"x": 0.0, "y": 0.0, "z": TOOL_LENGTH_MM / 2},
                      "orientation": _IDENTITY["orientation"]},
             "size": {"x": 12.0, "y": 12.0, "z": TOOL_LENGTH_MM}, "bottom_scale": 0.4,
             "top_scale": 1.0, "color": _TOOL}]
    scene = {"deletions": [], "entities": [
        _entity(t_ns, "base", "machine", lines=[_line(rails, _RAIL, 15.0)]),
        _entity(t_ns, "platform", "platform", lines=[_line(hexagon, _PLATFORM, 20.0, kind=1)],
                cylinders=tool)]}
    half_turn_x = (1.0, 0.0, 0.0, 0.0)
    return [(TF_TOPIC, t_ns, _tf(t_ns, "world", "base", (0.0, 0.0, 0.0), half_turn_x)),
            (SCENE_TOPIC, t_ns, json.dumps(scene).encode())]


_NUM = {"d": 0, "f": DIGITS, "q": 9}
"""Decimals of each kind of number in the moving messages: ``d`` integers (time stamps),
``f`` coordinates (mm, µm steps), ``q`` quaternion components."""
_WIDTH = {"d": 10, "f": 11, "q": 12}
"""Characters of each kind in the fixed-width messages: seconds below 10¹⁰, coordinates
within ±10⁶ mm (sign and point included), quaternion components within ±1."""


def _marked_templates(n_legs: int = 6) -> tuple[str, str]:
    """JSON text of the two moving messages (``json.dumps`` order) with each number a marker
    ``"~~<kind><i>~~"`` (kind as in :data:`_NUM`)."""
    marks = iter(range(10_000))

    def ph(kind="f"):
        return f"~~{kind}{next(marks)}~~"

    def pt():
        return {"x": ph(), "y": ph(), "z": ph()}

    stamp = {"sec": ph("d"), "nsec": ph("d")}
    tf = {"timestamp": stamp, "parent_frame_id": "base", "child_frame_id": "platform",
          "translation": pt(), "rotation": {"x": ph("q"), "y": ph("q"), "z": ph("q"),
                                            "w": ph("q")}}
    marks = iter(range(10_000))
    stamp = {"sec": ph("d"), "nsec": ph("d")}
    legs = [pt() for _ in range(2 * n_legs)]
    line = {"type": 2, "pose": _IDENTITY, "thickness": 25.0, "scale_invariant": False,
            "points": legs, "color": _LEG, "colors": [], "indices": []}
    cubes = [{"pose": {"position": pt(), "orientation": _IDENTITY["orientation"]},
              "size": {"x": CUBE_MM, "y": CUBE_MM, "z": CUBE_MM}, "color": _RAIL}
             for _ in range(n_legs)]
    ent = {"timestamp": stamp, "frame_id": "base", "id": "struts", "lifetime": _FOREVER,
           "frame_locked": True, "metadata": [], "arrows": [], "cubes": cubes, "spheres": [],
           "cylinders": [], "lines": [line], "triangles": [], "texts": [], "models": []}
    return json.dumps(tf), json.dumps({"deletions": [], "entities": [ent]})


_MARK = re.compile(r'"~~([dfq])\d+~~"')


def _percent(text: str) -> str:
    """A marked template as a ``%``-format string (the fallback of :func:`moving_rows`)."""
    fmt = {"d": "%d", "f": "%.{}f".format(DIGITS), "q": "%.9f"}
    return _MARK.sub(lambda m: fmt[m.group(1)], text.replace("%", "%%"))


_PLACES = 12
"""Decimal places a slot's number is written in (three words of four ASCII bytes), sign included."""
_DIGITS4 = (np.arange(10_000)[:, None] // 10 ** np.arange(4) % 10 + 48).astype(np.uint8)
_DIGITS4 = _DIGITS4.view("<u4").ravel()
"""The ASCII digits of 0 … 9999, units first, one little-endian word each."""


def _masks() -> tuple[np.ndarray, np.ndarray]:
    """(keep, fill) words, (2 · _PLACES, 3): for ``j`` places shown (``+ _PLACES`` if
    negative) the digit bytes kept and the spaces, or the "-" at place ``j``, put over the rest."""
    keep = np.zeros((2, _PLACES, _PLACES), np.uint8)
    fill = np.full((2, _PLACES, _PLACES), 32, np.uint8)
    for j in range(_PLACES):
        keep[:, j, :j] = 255
        fill[:, j, :j] = 0
    fill[1, np.arange(_PLACES), np.arange(_PLACES)] = 45
    return tuple(x.reshape(2 * _PLACES, _PLACES).view("<u4") for x in (keep, fill))


_KEEP, _FILL = _masks()


class FixedTemplate:
    """A moving message as fixed-width JSON: the text with every number's slot blank, and
    the slots (start, width, decimals). A number is written right-aligned in its slot after
    leading spaces (JSON whitespace), so every message of a kind has the same length and a
    batch of them is one numpy array filled at once (no Python per message or number)."""

    def __init__(self, text: str):
        out, starts, widths, decs, i = [], [], [], [], 0
        for m in _MARK.finditer(text):
            out.append(text[i:m.start()])
            kind = m.group(1)
            starts.append(sum(map(len, out)))
            widths.append(_WIDTH[kind])
            decs.append(_NUM[kind])
            blank = [" "] * _WIDTH[kind]
            if _NUM[kind]:
                blank[-1 - _NUM[kind]] = "."
            out.append("".join(blank))
            i = m.end()
        out.append(text[i:])
        self.text = np.frombuffer("".join(out).encode(), np.uint8)
        self.size = self.text.size
        w, d, start = np.array(widths), np.array(decs), np.array(starts)
        self.scale = 10.0 ** d
        places = w - 1 - (d > 0)                       # digits a slot holds (one for the sign)
        self.limit = 10.0 ** places                    # |value| · 10^d below this fits
        assert places.max() < _PLACES and np.all(places > d)   # room for the sign
        self._thresholds = 10.0 ** np.arange(_PLACES)  # a ≥ 10^i: place i holds a digit
        self._always = d + 1                           # the decimals and the units are shown
        # byte of place i (units of 10^-d) of slot s, (slots, places): the point sits between
        # places d-1 and d; the last place of a slot (places[s]) is the sign's
        i = np.arange(_PLACES)[None]
        pos = start[:, None] + w[:, None] - 1 - i - ((d[:, None] > 0) & (i >= d[:, None]))
        # the byte of every cell of a row of the (slots, places) grid, those outside their
        # slot (above its sign's place) all to one spare byte after the message
        self._dst = np.where(i <= places[:, None], pos, self.size).ravel()

    def fill(self, values: np.ndarray) -> np.ndarray | None:
        """``(K, size)`` uint8: the messages of the rows of ``values`` (K, slots), or ``None``
        if a value is not finite or does not fit its slot."""
        v = np.rint(values * self.scale)
        a = np.abs(v)
        if not np.all(a < self.limit):                 # False for NaN too
            return None
        K = len(v)
        # four places at a time, units first: exact in float64 for a < 2^53 (the distance of
        # a/10^4k to the next integer, >= 10^-4k, exceeds its rounding error)
        hi = np.floor(a / 1e8)
        mid = np.floor(a / 1e4)
        groups = np.empty(a.shape + (3,), np.intp)
        groups[..., 0] = a - 1e4 * mid
        groups[..., 1] = mid - 1e4 * hi
        groups[..., 2] = hi
        words = _DIGITS4.take(groups)                  # (K, slots, 3) words of ASCII digits
        # places shown: the digits up to the highest non-zero one, at least the always-shown;
        # above them spaces, and "-" at the place just above for a negative number
        shown = np.maximum(np.searchsorted(self._thresholds, a, side="right"), self._always)
        shown += _PLACES * (v < 0)
        words &= _KEEP.take(shown, axis=0)
        words |= _FILL.take(shown, axis=0)
        out = np.empty((K, self.size + 1), np.uint8)
        out[:, :-1] = self.text
        out[:, self._dst] = words.view(np.uint8).reshape(K, -1)
        return out[:, :-1]


@lru_cache(maxsize=1)
def fixed_template() -> tuple[FixedTemplate, int, str, str]:
    """The ``/tf`` and ``/scene`` moving messages of one update as one :class:`FixedTemplate`
    (filled once per batch), the length of the ``/tf`` part, and the two ``%`` templates
    (the fallback for numbers too wide for their slots)."""
    tf, scene = _marked_templates()
    return FixedTemplate(tf + scene), FixedTemplate(tf).size, _percent(tf), _percent(scene)


def _commanded_quaternions(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quaternions (x, y, z, w) of eq 3.20's rotations (the shortest turn of Z onto n):
    (Z × n, 1 + Z·n) normalised; and the rows near n = −Z, whose quaternion is not this one
    (:func:`quaternions` of the rotation there instead). Row by row: a row's quaternion does
    not depend on the other rows of the batch."""
    z = n / np.linalg.norm(n, axis=1, keepdims=True)
    w = 1.0 + z[:, 2]
    near = ~(w > _ANTIPODE)
    q = np.empty((len(z), 4))
    q[:, 0], q[:, 1], q[:, 2], q[:, 3] = -z[:, 1], z[:, 0], 0.0, w
    q /= np.sqrt(2.0 * np.where(near, 1.0, w))[:, None]
    return q, near


_ANTIPODE = 1e-6
"""1 + n_z below which the closed-form quaternion is not used (n almost −Z)."""


def moving_rows(machine, t_ns: np.ndarray, slides_mm: np.ndarray, G: np.ndarray,
                n: np.ndarray, spin_deg: np.ndarray | None = None) -> np.ndarray:
    """The numbers of one update's ``/tf`` and ``/scene`` moving messages at the given
    samples, in :func:`fixed_template` order: (K, 65) (arguments as :func:`moving_messages`)."""
    from ..kinematics import platform_rotation

    m = machine
    G = np.asarray(G, float).reshape(-1, 3)
    n = np.asarray(n, float).reshape(-1, 3)
    R = platform_rotation(n)
    q = None
    if spin_deg is not None:       # R = R0(n) · Rz(spin) (kinematics.forward)
        a = np.radians(np.asarray(spin_deg, float))
        Rz = np.zeros((len(a), 3, 3))
        Rz[:, 0, 0] = Rz[:, 1, 1] = np.cos(a)
        Rz[:, 1, 0], Rz[:, 0, 1] = np.sin(a), -np.sin(a)
        Rz[:, 2, 2] = 1.0
        R = R @ Rz
        q = quaternions(R)
    else:
        q, near = _commanded_quaternions(n)
        if near.any():
            q[near] = quaternions(R[near])
    P = G[:, None, :] + m.P_G[None] @ np.swapaxes(R, -1, -2)     # eq 3.28, (K, 6, 3)
    S = m.F_l[None] + np.asarray(slides_mm, float)[:, :, None] * m.U[None]
    t = np.asarray(t_ns, dtype=np.int64)
    sec, nsec = t // 1_000_000_000, t % 1_000_000_000
    K = len(G)
    legs = np.stack([S, P], axis=2).reshape(K, -1)               # S0 P0 S1 P1 …
    # in the templates' (json.dumps) order: /tf's stamp, G, q; /scene's stamp, the cubes,
    # then the lines
    return np.column_stack([sec, nsec, G, q, sec, nsec, S.reshape(K, -1), legs])


def moving_arrays(machine, t_ns, slides_mm, G, n, spin_deg=None) -> np.ndarray | None:
    """The moving messages as one ``(K, length)`` uint8 array of fixed-width JSON, each row
    the ``/tf`` message (its first ``fixed_template()[1]`` bytes) then the ``/scene`` one; or
    ``None`` where a number does not fit (then use :func:`moving_messages`)."""
    return fixed_template()[0].fill(moving_rows(machine, t_ns, slides_mm, G, n, spin_deg))


def moving_messages(machine, t_ns: np.ndarray, slides_mm: np.ndarray, G: np.ndarray,
                    n: np.ndarray, spin_deg: np.ndarray | None = None) -> list[tuple[str, int, bytes]]:
    """The platform frame and the legs at the given samples.

    Parameters
    ----------
    t_ns : ndarray (K,)        sample times, ns
    slides_mm : ndarray (K, 6) slide displacements λ
    G, n : ndarray (K, 3)      tool tip and axis (commanded, or from FK of actual slides)
    spin_deg : ndarray (K,)    platform spin about n from FK (``FKResult.spin_deg``); none for
                               commanded poses, whose rotation is eq 3.20's
    """
    if len(np.asarray(G).reshape(-1, 3)) == 0:
        return []
    t = np.asarray(t_ns, dtype=np.int64).tolist()
    values = moving_rows(machine, t_ns, slides_mm, G, n, spin_deg)
    template, tf_len, tf_pc, sc_pc = fixed_template()
    arrays = template.fill(values)
    if arrays is not None:
        tf = [r.tobytes() for r in arrays[:, :tf_len]]
        sc = [r.tobytes() for r in arrays[:, tf_len:]]
    else:
        rows = [[int(x) for x in r[:2]] + r[2:9] + [int(x) for x in r[9:11]] + r[11:]
                for r in values.tolist()]
        tf = [(tf_pc % tuple(r[:9])).encode() for r in rows]
        sc = [(sc_pc % tuple(r[9:])).encode() for r in rows]
    out = []
    for tk, a, b in zip(t, tf, sc):
        out += [(TF_TOPIC, tk, a), (SCENE_TOPIC, tk, b)]
    return out


def scene_every(period_s: float) -> int:
    """Samples between two scene updates at :data:`SCENE_RATE_HZ`."""
    return max(1, int(round(1.0 / (SCENE_RATE_HZ * period_s))))
