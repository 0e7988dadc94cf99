"""The machine file schema: every field's type, shape, unit and range, and the cross-field rules.

One table (:data:`FIELDS`) says what a machine file may contain; :func:`validate` checks a parsed
TOML document against it in three passes and reports *every* problem it finds in one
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
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..errors import MachineFileError
from .chain import compute_tables

#: |length| bound of every length in the file: a machine of the Tiara's size is ≈ 2.6 m tall
LENGTH_MAX_MM = 10_000.0
#: |angle| bound of the design angles, degrees
ANGLE_MAX_DEG = 360.0
#: a unit vector's |norm − 1| must be within this
UNIT_NORM_TOL = 1e-6
#: two vectors spanning a joint surface must be at least this far from parallel: |a × b| ≥
#: this · |a| |b| (the sine of the angle between them; 1e-3 ≈ 0.06°)
NONPARALLEL_SIN_MIN = 1e-3
#: dynamic limits: 10 m/s, ≈ 100 g, 1e9 mm/s³ — far beyond any machine tool, still finite
VEL_MAX_MM_S = 1e4
ACCEL_MAX_MM_S2 = 1e6
JERK_MAX_MM_S3 = 1e9
#: PID gains (V per count and its per-sample variants): 1 V per count is ±10 V at 24 µm of error
GAIN_MAX = 1.0
#: program tolerances, mm: 1 nm … 10 mm
TOLERANCE_MIN_MM, TOLERANCE_MAX_MM = 1e-6, 10.0
#: at most this many "did you mean" suggestions per unknown name
SUGGESTIONS = 3

FORMAT_VERSION = 1
WORK_OFFSETS = ("G54", "G55", "G56", "G57", "G58", "G59")


@dataclass(frozen=True)
class Range:
    """A closed or open interval, or a set of allowed values (``choices``)."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None

    def contains(self, v: float) -> bool:
        if self.choices is not None:
            return v in self.choices
        return ((v > self.lo) if self.lo_open else (v >= self.lo)) and \
            ((v < self.hi) if self.hi_open else (v <= self.hi))

    def __str__(self) -> str:
        if self.choices is not None:
            return "one of {" + ", ".join(str(c) for c in self.choices) + "}"
        left, right = "([" [not self.lo_open], ")]" [not self.hi_open]
        return f"{left}{self.lo:g}, {self.hi:g}{right}"


@dataclass(frozen=True)
class Field:
    """One machine-file value: ``section.key``, its shape, type, unit, range and source."""

    section: str
    key: str
    shape: tuple[int, ...]
    unit: str
    range: Range
    doc: str
    kind: str = "float"            # "float" (TOML float or integer) or "int" (TOML integer)
    unit_vector: bool = False      # each row (or the vector) has norm 1 ± UNIT_NORM_TOL
    design: bool = False           # an input of the transform chain (MachineConfig.design)
    required: bool = True
    attr: str | None = None        # [overrides]: the Machine attribute it replaces

    @property
    def name(self) -> str:
        return f"{self.section}.{self.key}" if self.section else self.key

    def expected(self) -> str:
        what = "an integer" if self.kind == "int" else "a number"
        if self.shape == (6,):
            what = f"6 {what[what.index(' ') + 1:]}s (one per axis), each"
        elif self.shape == (3,):
            what = f"3 {what[what.index(' ') + 1:]}s [x, y, z], each"
        elif self.shape == (6, 3):
            what = f"6 rows (one per axis) of 3 {what[what.index(' ') + 1:]}s, each"
        unit = f" {self.unit}" if self.unit else ""
        return f"{what} in {self.range}{unit}" + (", unit vectors" if self.unit_vector else "")


def _pos(hi: float) -> Range:
    return Range(0.0, hi, lo_open=True)


def _nonneg(hi: float) -> Range:
    return Range(0.0, hi)


def _sym(bound: float) -> Range:
    return Range(-bound, bound)


L_POS, L_NONNEG, L_ANY = _pos(LENGTH_MAX_MM), _nonneg(LENGTH_MAX_MM), _sym(LENGTH_MAX_MM)
A_ANY, UNIT = _sym(ANGLE_MAX_DEG), _sym(1.0)
TOL = Range(TOLERANCE_MIN_MM, TOLERANCE_MAX_MM)
S, V, R6, V6 = (), (3,), (6,), (6, 3)


def _f(section, key, shape, unit, rng, doc, **kw) -> Field:
    return Field(section, key, shape, unit, rng, doc, **kw)


def _d(section, key, shape, unit, rng, doc, **kw) -> Field:
    return Field(section, key, shape, unit, rng, doc, design=True, **kw)


#: Every field of a machine file. Sections [work_offsets] and [overrides] are optional, as is
#: each of their keys; every other field is required.
FIELDS: tuple[Field, ...] = (
    _f("", "format", S, "", Range(0, 0, choices=(FORMAT_VERSION,)), "file format version",
       kind="int"),
    _d("frame", "R_low", S, "mm", L_POS, "radius the slide plates are tangent to, §3.3"),
    _d("frame", "actplth", S, "mm", L_POS, "plate thickness, §3.3"),
    _d("frame", "x_slide", S, "mm", L_POS, "slide offset from the plate centre, eq 3.6 (D1)"),
    _d("frame", "acth", S, "mm", L_POS, "slide height, §3.4.1"),
    _d("frame", "L_3", S, "mm", L_POS, "slide block thickness, §3.4.2"),
    _d("frame", "W_off", S, "mm", L_ANY, "wedge installation offset, §3.4.2"),
    _d("frame", "H_frame", S, "mm", L_POS, "slide length, eq 3.18"),
    _d("frame", "T1", S, "mm", L_POS, "carriage length, eq 3.18"),
    _d("frame", "slide_axis", V6, "", UNIT, "slide axis U_i, §3.4.4", unit_vector=True),
    _d("frame", "H_L", R6, "mm", L_NONNEG, "measured homing distance, Table A.6"),
    _d("frame", "H_U", R6, "mm", L_NONNEG, "measured limit-switch distance, Table A.9"),
    _d("slide_wedge", "joint_base", V, "mm", L_ANY, "joint base J in the wedge frame, §3.4.3"),
    _d("slide_wedge", "vector1", V, "mm", L_ANY, "joint base surface vector, eq 3.12"),
    _d("slide_wedge", "vector2", V, "mm", L_ANY, "joint base surface vector, eq 3.12"),
    _d("slide_wedge", "joint_center", V, "mm", L_ANY, "joint centre in the joint frame"),
    _d("platform", "R_plat", S, "mm", L_POS, "pin-hole circle radius, §3.5.2"),
    _d("platform", "L_spi", S, "mm", L_POS, "platform surface to tool tip, §3.5.1"),
    _d("platform", "aplatv", R6, "deg", A_ANY, "pin-hole angles, eq 3.21"),
    _d("platform", "aplatrot", R6, "deg", A_ANY, "platform wedge rotations, eq 3.21"),
    _d("platform", "joint_base", V, "mm", L_ANY, "PJ in the platform wedge frame, §3.5.3"),
    _d("platform", "pvector1", V, "mm", L_ANY, "platform wedge surface vector, eq 3.24"),
    _d("platform", "pvector2", V, "mm", L_ANY, "platform wedge surface vector, eq 3.24"),
    _d("platform", "joint_center", V, "mm", L_ANY, "joint centre in the joint frame"),
    _d("legs", "joint_offset", S, "mm", L_POS, "joint centre to leg end, eq 3.29"),
    _d("legs", "Leg_Distance", R6, "mm", L_POS, "measured leg distance, Table A.17"),
    _d("legs", "Leg_Gap", R6, "mm", L_NONNEG, "measured leg gap, Table A.18"),
    _f("legs", "strut_diameter", S, "mm", L_POS, "strut outer diameter (clearance checks)"),
    _f("joints", "pivot_max_deg", S, "deg", Range(0.0, 90.0, lo_open=True),
       "platform Cardan pivot-angle limit (D7)"),
    _f("joints", "min_strut_clearance", S, "mm", L_NONNEG, "strut surface-to-surface minimum"),
    _f("joints", "singularity_min_rcond", S, "", Range(0.0, 1.0, lo_open=True),
       "minimum reciprocal condition number of the Jacobian"),
    _f("dynamics", "jerk_peak", S, "mm/s³", _pos(JERK_MAX_MM_S3), "slide jerk limit, §5.2.4"),
    _f("dynamics", "accel_peak", S, "mm/s²", _pos(ACCEL_MAX_MM_S2), "slide acceleration limit"),
    _f("dynamics", "vel_peak", S, "mm/s", _pos(VEL_MAX_MM_S), "slide velocity limit"),
    _f("dynamics", "rapid_feed", S, "mm/s", _pos(VEL_MAX_MM_S), "G0 tool-tip feed"),
    _f("servo", "sample_period", S, "s", Range(1e-5, 0.1), "servo sample period T_s, §5.5"),
    _f("servo", "encoder_lines", S, "lines/rev", Range(1, 1_000_000), "encoder lines, §4.3",
       kind="int"),
    _f("servo", "quadrature", S, "counts/line", Range(0, 0, choices=(1, 2, 4)),
       "encoder quadrature factor", kind="int"),
    _f("servo", "screw_lead", S, "mm/rev", _pos(1000.0), "ball screw lead, §4.3"),
    _f("servo", "dac_bits", S, "bits", Range(8, 24), "DAC resolution", kind="int"),
    _f("servo", "dac_volts", S, "V", _pos(100.0), "DAC full scale (±)"),
    _f("servo", "Kp", R6, "V/count", _pos(GAIN_MAX), "proportional gain, Table 4.1"),
    _f("servo", "Kd", R6, "V/(count/sample)", _nonneg(GAIN_MAX), "derivative gain, Table 4.1"),
    _f("servo", "Ki", R6, "V/(count·sample)", _nonneg(GAIN_MAX), "integral gain, Table 4.1"),
    _f("program", "start_G", V, "mm", L_ANY, "start tool tip in frame B, §4.7.2"),
    _f("program", "start_n", V, "", UNIT, "start tool axis", unit_vector=True),
    _f("program", "chordal_tolerance", S, "mm", TOL, "arc linearisation tolerance"),
    _f("program", "path_tolerance", S, "mm", TOL, "cartesian path deviation bound"),
    *(_f("work_offsets", code, V, "mm", L_ANY, f"{code} work offset in frame B", required=False)
      for code in WORK_OFFSETS),
    _f("overrides", "slide_joint_home", V6, "mm", L_ANY, "F_l, Table A.8", required=False,
       attr="F_l"),
    _f("overrides", "slide_axis", V6, "", UNIT, "U", required=False, unit_vector=True, attr="U"),
    _f("overrides", "platform_joint", V6, "mm", L_ANY, "P_G, Table A.16", required=False,
       attr="P_G"),
    _f("overrides", "platform_joint_axis1", V6, "", UNIT, "Cardan axis 1 in G, Table A.20",
       required=False, unit_vector=True, attr="axis1_G"),
    _f("overrides", "leg_length", R6, "mm", L_POS, "L, Table A.19", required=False, attr="L"),
    _f("overrides", "stroke", R6, "mm", L_POS, "Lact, Table A.10", required=False,
       attr="stroke"),
)
#: the top-level keys that are not sections
TOP_KEYS = {"format": "an integer", "name": "a string"}
OPTIONAL_SECTIONS = ("work_offsets", "overrides")
BY_SECTION: dict[str, dict[str, Field]] = {}
for _fd in FIELDS:
    BY_SECTION.setdefault(_fd.section, {})[_fd.key] = _fd
SECTIONS = tuple(s for s in BY_SECTION if s)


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
