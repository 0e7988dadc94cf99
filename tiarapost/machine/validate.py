"""Validating a machine file against the schema (:mod:`.schema`) and the cross-field rules.

:func:`validate` checks a parsed TOML document against :data:`.schema.FIELDS` in three passes and reports *every* problem it finds in one
:class:`~tiarapost.errors.MachineFileError` (one line per problem, each naming the field as
``section.key`` or ``section.key[i]`` with the value, the expected type and range, and the unit):

1. **fields** — unknown sections and keys (with a did-you-mean), missing fields, types (a boolean
   or a string is never a number; hardware counts are TOML integers), shapes, finiteness, ranges;
2. **cross-field rules** on fields that passed 1 — the stroke of each slide (eq 3.18) is
   positive, the two vectors spanning each joint surface (eqs 3.12, 3.24) are not parallel,
   the plates sit inside their circle, the G0 feed is within the slide velocity limit;
3. **the model** (only when 1–2 found nothing) — the transform chain of
   :mod:`tiarapost.machine.chain` with the ``[overrides]`` applied gives finite values, positive
   leg lengths and strokes, and the start pose is reachable inside every stroke.

The table is rendered in docs/machine-model.md ("Machine file schema").
"""
from __future__ import annotations

import difflib
import math
from types import SimpleNamespace

import numpy as np

from ..errors import MachineFileError
from .chain import compute_tables
from .schema import (BY_SECTION, NONPARALLEL_SIN_MIN, OPTIONAL_SECTIONS, SECTIONS, SUGGESTIONS,
                     TOP_KEYS, UNIT_NORM_TOL, Field)


def _did_you_mean(name: str, candidates) -> str:
    candidates = list(candidates)
    close = [c for c in candidates if c.lower() == name.lower()]     # a case slip first
    close += [c for c in difflib.get_close_matches(name, candidates, n=SUGGESTIONS)
              if c not in close]
    close = close[:SUGGESTIONS]
    return f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""


def _kind_of(x) -> str:
    if isinstance(x, bool):
        return "a boolean"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, dict):
        return "a table"
    if isinstance(x, list):
        return "an array"
    if isinstance(x, (int, float)):
        return "a number"
    return f"a {type(x).__name__}"


def _show(x) -> str:
    """A value as the file writes it (TOML-ish), cut to a readable width."""
    if isinstance(x, bool):
        s = "true" if x else "false"
    elif isinstance(x, float):
        s = repr(x) if math.isfinite(x) else {math.inf: "inf", -math.inf: "-inf"}.get(x, "nan")
    elif isinstance(x, list):
        s = "[" + ", ".join(_show(i) for i in x) + "]"
    elif isinstance(x, str):
        s = '"' + x.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    else:
        s = repr(x)
    return s if len(s) <= 60 else s[:57] + "..."


class _Problems(list):
    def add(self, field: str | None, message: str) -> None:
        self.append((field, message))


def _check_field(fd: Field, raw, out: _Problems):
    """The field as a float array (``fd.shape``), or None after recording its problems."""
    exp = fd.expected()

    def bad(where: str, x, why: str) -> None:
        out.add(where, f"got {_show(x)} ({why}); expected {exp}")

    def leaf(where: str, x) -> float | None:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            bad(where, x, _kind_of(x))
            return None
        if fd.kind == "int" and not isinstance(x, int):
            bad(where, x, "not an integer")
            return None
        v = float(x)
        if not math.isfinite(v):
            bad(where, x, "not finite")
            return None
        if not fd.range.contains(x if fd.kind == "int" else v):
            bad(where, x, "out of range")
            return None
        return v

    def walk(where: str, x, shape) -> list | float | None:
        if not shape:
            return leaf(where, x)
        if not isinstance(x, list) or len(x) != shape[0]:
            n = f"{len(x)} values" if isinstance(x, list) else _kind_of(x)
            out.add(where, f"got {_show(x)} ({n}); expected {exp}")
            return None
        vals = [walk(f"{where}[{i}]", item, shape[1:]) for i, item in enumerate(x)]
        return None if any(v is None for v in vals) else vals

    vals = walk(fd.name, raw, fd.shape)
    if vals is None:
        return None
    arr = np.asarray(vals, dtype=float)
    if fd.unit_vector:
        norms = np.linalg.norm(arr.reshape(-1, 3), axis=1)
        for i in np.flatnonzero(np.abs(norms - 1.0) > UNIT_NORM_TOL):
            where = fd.name + (f"[{i}]" if arr.ndim == 2 else "")
            out.add(where, f"|{_show(arr.reshape(-1, 3)[i].tolist())}| = {norms[i]:.9g}; "
                           f"expected a unit vector (norm 1 ± {UNIT_NORM_TOL:g})")
        if np.any(np.abs(norms - 1.0) > UNIT_NORM_TOL):
            return None
        arr = arr / (norms if arr.ndim == 1 else norms[:, None])   # exactly unit
    return arr


def _check_fields(doc: dict, out: _Problems) -> dict[tuple[str, str], np.ndarray]:
    values: dict[tuple[str, str], np.ndarray] = {}
    for key, raw in doc.items():
        if key in TOP_KEYS or key in BY_SECTION:
            continue
        hint = _did_you_mean(key, list(TOP_KEYS) + list(SECTIONS))
        owner = [s for s in SECTIONS if key in BY_SECTION[s]]
        if owner and not hint:
            hint = f"; it belongs in [{owner[0]}]"
        what = "section" if isinstance(raw, dict) else "key"
        out.add(f"[{key}]" if isinstance(raw, dict) else key, f"unknown {what}{hint}")
    if "name" in doc and not (isinstance(doc["name"], str) and doc["name"].strip()):
        out.add("name", f"got {_show(doc['name'])}; expected a non-empty string")
    for section in ("", *SECTIONS):
        fields = BY_SECTION[section]
        if section == "":
            table = doc
        elif section not in doc:
            if section not in OPTIONAL_SECTIONS:
                out.add(f"[{section}]", "missing section")
            continue
        else:
            table = doc[section]
            if not isinstance(table, dict):
                out.add(f"[{section}]", f"got {_show(table)} ({_kind_of(table)}); expected a table")
                continue
            for key in table:
                if key not in fields:
                    hint = _did_you_mean(key, fields)
                    owner = [s for s in SECTIONS if s != section and key in BY_SECTION[s]]
                    if owner and not hint:
                        hint = f"; it belongs in [{owner[0]}]"
                    out.add(f"{section}.{key}", f"unknown key in [{section}]{hint}")
        for key, fd in fields.items():
            if key not in table:
                if fd.required:
                    out.add(fd.name, f"missing field; expected {fd.expected()}")
                continue
            arr = _check_field(fd, table[key], out)
            if arr is not None:
                values[(section, key)] = arr
    return values


def _check_rules(v: dict, out: _Problems) -> None:
    """Cross-field rules on the fields that passed on their own."""
    def have(*keys):
        return all(k in v for k in keys)

    f = lambda k: float(v[("frame", k)])  # noqa: E731
    if have(("frame", "R_low"), ("frame", "actplth")) and f("R_low") <= f("actplth"):
        out.add("frame.actplth", f"plate thickness {f('actplth'):g} mm must be < frame.R_low = "
                                 f"{f('R_low'):g} mm (the plates lie inside their circle, eq 3.5)")
    keys = [("frame", k) for k in ("H_frame", "L_3", "T1", "H_L", "H_U")]
    if have(*keys):
        H_L, H_U = v[keys[3]], v[keys[4]]
        stroke = f("H_frame") - 2 * f("L_3") - f("T1") - H_L - H_U
        for i in np.flatnonzero(stroke <= 0):
            out.add(f"frame.stroke[{i}]",
                    f"slide stroke H_frame − 2·L_3 − T1 − H_L[{i}] − H_U[{i}] = "
                    f"{f('H_frame'):g} − 2·{f('L_3'):g} − {f('T1'):g} − {H_L[i]:g} − {H_U[i]:g} "
                    f"= {stroke[i]:.6g} mm; expected > 0 mm (eq 3.18)")
    for sec, a, b, eq in (("slide_wedge", "vector1", "vector2", "3.12"),
                          ("platform", "pvector1", "pvector2", "3.24")):
        if have((sec, a), (sec, b)):
            va, vb = v[(sec, a)], v[(sec, b)]
            norms = max(np.linalg.norm(va) * np.linalg.norm(vb), np.finfo(float).tiny)
            sin = np.linalg.norm(np.cross(va, vb)) / norms
            if not sin >= NONPARALLEL_SIN_MIN:
                out.add(f"{sec}.{b}", f"{_show(vb.tolist())} is (nearly) parallel to {sec}.{a} "
                                      f"= {_show(va.tolist())} or zero: they must span the joint "
                                      f"surface (eq {eq}; sin of their angle ≥ "
                                      f"{NONPARALLEL_SIN_MIN:g})")
    if have(("dynamics", "rapid_feed"), ("dynamics", "vel_peak")):
        rapid, vel = float(v[("dynamics", "rapid_feed")]), float(v[("dynamics", "vel_peak")])
        if rapid > vel:
            out.add("dynamics.rapid_feed", f"{rapid:g} mm/s must be ≤ dynamics.vel_peak = "
                                           f"{vel:g} mm/s (a G0 along the slides moves every "
                                           "slide at the tool-tip feed)")


def model_arrays(design: dict, overrides: dict) -> dict:
    """The chain's tables for ``design`` (``"section.key"`` → array) and the effective model
    arrays (``F_l``, ``U``, ``P_G``, ``axis1_G``, ``L``, ``stroke``) after ``overrides``
    (``attr`` → array)."""
    with np.errstate(all="ignore"):
        t = compute_tables(design)
    eff = {"F_l": t["A.8"], "U": t["U"], "P_G": t["A.16"], "axis1_G": t["A.20"], "L": t["A.19"],
           "stroke": t["A.10"]}
    eff.update(overrides)
    return {"tables": t, **eff}


def _check_model(v: dict, out: _Problems) -> None:
    """The model computed from the file: finite, positive, and the start pose reachable."""
    design = {f"{s}.{k}": a for (s, k), a in v.items() if BY_SECTION[s][k].design}
    overrides = {BY_SECTION["overrides"][k].attr: a for (s, k), a in v.items() if s == "overrides"}
    m = model_arrays(design, overrides)
    for name, arr in m["tables"].items():
        if not np.all(np.isfinite(arr)):
            out.add(None, f"the model computed from the file is not finite (table {name})")
            return
    for attr, what in (("L", "overrides.leg_length"), ("stroke", "overrides.stroke")):
        for i in np.flatnonzero(~(m[attr] > 0)):
            out.add(f"{what}[{i}]", f"{attr} = {m[attr][i]:g} mm; expected > 0 mm")
    if out:
        return
    from ..kinematics import OK, REASONS, inverse    # eq 3.33 (kinematics imports this package)

    G, n = v.get(("program", "start_G")), v.get(("program", "start_n"))
    if G is None or n is None:
        return
    ik = inverse(SimpleNamespace(**{k: m[k] for k in ("F_l", "U", "P_G", "L", "stroke")}),
                 G[None, :], n[None, :])
    bad = [f"axis {i} {_REASON[REASONS[int(ik.reason[0, i])]]} by {ik.by_mm[0, i]:.6g} mm"
           for i in np.flatnonzero(ik.reason[0] != OK)]
    if bad:
        out.add("program.start_G", f"start pose G = {_show(G.tolist())} mm, n = "
                                   f"{_show(n.tolist())} is unreachable (eq 3.33): "
                                   + ", ".join(bad))


_REASON = {"unreachable": "the leg is too short", "below_home": "below home",
           "stroke": "beyond the stroke"}


def validate(doc: dict, path: str) -> dict[tuple[str, str], np.ndarray]:
    """Check a parsed machine file; ``(section, key)`` → float array of every field present
    (the top-level ``format`` under ``("", "format")``).

    Raises
    ------
    MachineFileError
        Naming ``path`` and, one line each, every problem found (see the module docstring).
    """
    out = _Problems()
    values = _check_fields(doc, out)
    _check_rules(values, out)
    if not out:
        _check_model(values, out)
    if out:
        raise MachineFileError.collected(path, out)
    return values
