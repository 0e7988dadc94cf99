"""Machine file (TOML): load, validate, and hold the design parameters.

A machine file holds *design* parameters (thesis chapter 3) plus dynamics, servo and program
defaults. :func:`load_machine` validates every field and raises :class:`MachineFileError` naming
the file and the field. The nominal model (Appendix A) is computed from :class:`Design` by
:mod:`tiarapost.machine.chain`.
"""
from __future__ import annotations

import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import MachineFileError

N_AXES = 6

# (section, key) -> shape: () scalar, (6,) per axis, (3,) vector, (6, 3) per-axis vectors
_DESIGN_FIELDS: dict[tuple[str, str], tuple[int, ...]] = {
    ("frame", "R_low"): (), ("frame", "actplth"): (), ("frame", "x_slide"): (),
    ("frame", "acth"): (), ("frame", "L_3"): (), ("frame", "W_off"): (),
    ("frame", "H_frame"): (), ("frame", "T1"): (), ("frame", "slide_axis"): (6, 3),
    ("frame", "H_L"): (6,), ("frame", "H_U"): (6,),
    ("slide_wedge", "joint_base"): (3,), ("slide_wedge", "vector1"): (3,),
    ("slide_wedge", "vector2"): (3,), ("slide_wedge", "joint_center"): (3,),
    ("platform", "R_plat"): (), ("platform", "L_spi"): (), ("platform", "aplatv"): (6,),
    ("platform", "aplatrot"): (6,), ("platform", "joint_base"): (3,),
    ("platform", "pvector1"): (3,), ("platform", "pvector2"): (3,),
    ("platform", "joint_center"): (3,),
    ("legs", "joint_offset"): (), ("legs", "Leg_Distance"): (6,), ("legs", "Leg_Gap"): (6,),
}
_OTHER_FIELDS: dict[tuple[str, str], tuple[int, ...]] = {
    ("legs", "strut_diameter"): (),
    ("joints", "pivot_max_deg"): (), ("joints", "min_strut_clearance"): (),
    ("joints", "singularity_min_rcond"): (),
    ("dynamics", "jerk_peak"): (), ("dynamics", "accel_peak"): (), ("dynamics", "vel_peak"): (),
    ("dynamics", "rapid_feed"): (),
    ("servo", "sample_period"): (), ("servo", "encoder_lines"): (), ("servo", "quadrature"): (),
    ("servo", "screw_lead"): (), ("servo", "dac_bits"): (), ("servo", "dac_volts"): (),
    ("servo", "Kp"): (6,), ("servo", "Kd"): (6,), ("servo", "Ki"): (6,),
    ("program", "start_G"): (3,), ("program", "start_n"): (3,),
    ("program", "chordal_tolerance"): (), ("program", "path_tolerance"): (),
}
# must be strictly positive
_POSITIVE = {
    ("frame", "R_low"), ("frame", "H_frame"), ("platform", "R_plat"), ("legs", "strut_diameter"),
    ("dynamics", "jerk_peak"), ("dynamics", "accel_peak"), ("dynamics", "vel_peak"),
    ("dynamics", "rapid_feed"), ("servo", "sample_period"), ("servo", "encoder_lines"),
    ("servo", "quadrature"), ("servo", "screw_lead"), ("servo", "dac_bits"),
    ("servo", "dac_volts"), ("program", "chordal_tolerance"), ("program", "path_tolerance"),
    ("joints", "pivot_max_deg"), ("joints", "singularity_min_rcond"),
}
WORK_OFFSETS = ("G54", "G55", "G56", "G57", "G58", "G59")


@dataclass(frozen=True)
class Dynamics:
    """Machine dynamic limits per slide (thesis §5.2.4) and the rapid tool-tip feed."""

    jerk_mm_s3: float
    accel_mm_s2: float
    vel_mm_s: float
    rapid_feed_mm_s: float


@dataclass(frozen=True)
class Servo:
    """Servo hardware and the Table 4.1 PID gains (eq 4.1), arrays of shape (6,)."""

    sample_period_s: float
    encoder_lines: int
    quadrature: int
    screw_lead_mm: float
    dac_bits: int
    dac_volts: float
    Kp: np.ndarray
    Kd: np.ndarray
    Ki: np.ndarray

    @property
    def counts_per_mm(self) -> float:
        """Encoder counts per mm of slide travel (2048 × 4 / 20 = 409.6)."""
        return self.encoder_lines * self.quadrature / self.screw_lead_mm

    @property
    def blu_mm(self) -> float:
        """Basic length unit: one encoder count in mm (20 / 8192 ≈ 2.44 µm)."""
        return 1.0 / self.counts_per_mm


@dataclass(frozen=True)
class Limits:
    """Feasibility limits: platform pivot angles, strut clearance, singularity."""

    pivot_max_deg: float
    strut_diameter_mm: float
    min_strut_clearance_mm: float
    singularity_min_rcond: float


@dataclass(frozen=True)
class ProgramDefaults:
    """Start pose and tolerances used when compiling programs."""

    start_G: np.ndarray
    start_n: np.ndarray
    chordal_tolerance_mm: float
    path_tolerance_mm: float
    work_offsets: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class MachineConfig:
    """Everything a machine file says, validated. ``design`` maps ``"section.key"`` to arrays."""

    path: str
    name: str
    design: dict[str, np.ndarray]
    dynamics: Dynamics
    servo: Servo
    limits: Limits
    program: ProgramDefaults
    raw: dict

    @property
    def hash(self) -> str:
        """SHA-256 over the canonical JSON of every parameter (streams record it)."""
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True).encode()).hexdigest()


def bundled_machine_path() -> Path:
    """Path of the bundled Tiara machine file."""
    return Path(str(resources.files("tiarapost.machine").joinpath("data/tiara.toml")))


def _value(doc: dict, path: str, section: str, key: str, shape: tuple[int, ...]) -> np.ndarray:
    name = f"{section}.{key}"
    sec = doc.get(section)
    if not isinstance(sec, dict):
        raise MachineFileError(path, f"[{section}]", "missing section")
    if key not in sec:
        raise MachineFileError(path, name, "missing field")
    raw = sec[key]
    try:
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise MachineFileError(path, name, f"expected numbers, got {raw!r}") from None
    if arr.shape != shape:
        want = "a number" if shape == () else f"an array of shape {list(shape)}"
        raise MachineFileError(path, name, f"expected {want}, got {raw!r}")
    if not np.all(np.isfinite(arr)):
        raise MachineFileError(path, name, "must be finite")
    if (section, key) in _POSITIVE and np.any(arr <= 0):
        raise MachineFileError(path, name, "must be > 0")
    return arr


def load_machine_config(path: str | Path | None = None) -> MachineConfig:
    """Read and validate a machine file (default: the bundled Tiara machine)."""
    p = Path(path) if path is not None else bundled_machine_path()
    shown = str(path) if path is not None else "tiara.toml (bundled)"
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise MachineFileError(shown, None, f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise MachineFileError(shown, None, "not a UTF-8 text file") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MachineFileError(shown, None, f"not valid TOML: {exc}") from None
    if doc.get("format") != 1:
        raise MachineFileError(shown, "format", "expected format = 1")
    v = {(s, k): _value(doc, shown, s, k, shape)
         for (s, k), shape in {**_DESIGN_FIELDS, **_OTHER_FIELDS}.items()}
    design = {f"{s}.{k}": v[(s, k)] for (s, k) in _DESIGN_FIELDS}
    axis = design["frame.slide_axis"]
    if np.any(np.abs(np.linalg.norm(axis, axis=1) - 1.0) > 1e-6):
        raise MachineFileError(shown, "frame.slide_axis", "each slide axis must be a unit vector")
    n0 = v[("program", "start_n")]
    if abs(np.linalg.norm(n0) - 1.0) > 1e-6:
        raise MachineFileError(shown, "program.start_n", "must be a unit vector")
    offsets = {}
    for code, val in (doc.get("work_offsets") or {}).items():
        if code not in WORK_OFFSETS:
            raise MachineFileError(shown, f"work_offsets.{code}", f"expected one of {WORK_OFFSETS}")
        offsets[code] = _value(doc, shown, "work_offsets", code, (3,))
    g = lambda s, k: float(v[(s, k)])  # noqa: E731
    return MachineConfig(
        path=shown,
        name=str(doc.get("name", p.stem)),
        design=design,
        dynamics=Dynamics(g("dynamics", "jerk_peak"), g("dynamics", "accel_peak"),
                          g("dynamics", "vel_peak"), g("dynamics", "rapid_feed")),
        servo=Servo(g("servo", "sample_period"), int(g("servo", "encoder_lines")),
                    int(g("servo", "quadrature")), g("servo", "screw_lead"),
                    int(g("servo", "dac_bits")), g("servo", "dac_volts"),
                    v[("servo", "Kp")], v[("servo", "Kd")], v[("servo", "Ki")]),
        limits=Limits(g("joints", "pivot_max_deg"), g("legs", "strut_diameter"),
                      g("joints", "min_strut_clearance"), g("joints", "singularity_min_rcond")),
        program=ProgramDefaults(v[("program", "start_G")], n0 / np.linalg.norm(n0),
                                g("program", "chordal_tolerance"), g("program", "path_tolerance"),
                                offsets),
        raw=doc,
    )
