"""The machine file schema: every field's type, shape, unit and range (:data:`FIELDS`).

One table says what a machine file may contain; :mod:`.validate` checks a parsed TOML document
against it (and against the cross-field rules and the computed model) and reports every problem
in one :class:`~tiarapost.errors.MachineFileError`. The table is rendered in
docs/machine-model.md ("Machine file schema").
"""
from __future__ import annotations

from dataclasses import dataclass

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
