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


def _templates(n_legs: int = 6) -> tuple[str, str]:
    """``%``-format templates of the two moving messages (one C-level formatting per update
    instead of building and dumping dicts: ≈ 25× faster, the compile path's budget)."""
    num = "%.{}f".format(DIGITS)
    mark = "~~{}~~"
    marks = iter(range(10_000))

    def ph(kind="f"):
        return mark.format(f"{kind}{next(marks)}")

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
    scene = {"deletions": [], "entities": [ent]}

    def fmt(doc):
        text = json.dumps(doc).replace("%", "%%")
        out, i = [], 0
        while True:
            j = text.find('"~~', i)
            if j < 0:
                out.append(text[i:])
                break
            k = text.index('~~"', j + 3)
            kind = text[j + 3]
            out.append(text[i:j])
            out.append("%d" if kind == "d" else "%.9f" if kind == "q" else num)
            i = k + 3
        return "".join(out)
    return fmt(tf), fmt(scene)


@lru_cache(maxsize=1)
def _cached_templates():
    return _templates()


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
    from ..kinematics import platform_rotation

    m = machine
    G = np.asarray(G, float).reshape(-1, 3)
    n = np.asarray(n, float).reshape(-1, 3)
    if len(G) == 0:
        return []
    R = platform_rotation(n)
    if spin_deg is not None:       # R = R0(n) · Rz(spin) (kinematics.forward)
        a = np.radians(np.asarray(spin_deg, float))
        Rz = np.zeros((len(a), 3, 3))
        Rz[:, 0, 0] = Rz[:, 1, 1] = np.cos(a)
        Rz[:, 1, 0], Rz[:, 0, 1] = np.sin(a), -np.sin(a)
        Rz[:, 2, 2] = 1.0
        R = R @ Rz
    q = quaternions(R)
    P = G[:, None, :] + m.P_G[None] @ np.swapaxes(R, -1, -2)     # eq 3.28, (K, 6, 3)
    S = m.F_l[None] + np.asarray(slides_mm, float)[:, :, None] * m.U[None]
    t = np.asarray(t_ns, dtype=np.int64)
    sec, nsec = t // 1_000_000_000, t % 1_000_000_000
    K = len(G)
    legs = np.stack([S, P], axis=2).reshape(K, -1)               # S0 P0 S1 P1 …
    tf_rows = np.column_stack([sec, nsec, G, q]).tolist()
    # in the template's (json.dumps) order: the stamp, the cubes, then the lines
    sc_rows = np.column_stack([sec, nsec, S.reshape(K, -1), legs]).tolist()
    tf_t, sc_t = _cached_templates()
    out = []
    for k in range(K):
        tk = int(t[k])
        r = tf_rows[k]
        r[0], r[1] = int(r[0]), int(r[1])
        out.append((TF_TOPIC, tk, (tf_t % tuple(r)).encode()))
        r = sc_rows[k]
        r[0], r[1] = int(r[0]), int(r[1])
        out.append((SCENE_TOPIC, tk, (sc_t % tuple(r)).encode()))
    return out


def scene_every(period_s: float) -> int:
    """Samples between two scene updates at :data:`SCENE_RATE_HZ`."""
    return max(1, int(round(1.0 / (SCENE_RATE_HZ * period_s))))
