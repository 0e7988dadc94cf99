"""Machine file (TOML): load, validate, and hold the design parameters.

A machine file holds *design* parameters (thesis chapter 3) plus dynamics, servo and program
defaults. :func:`load_machine_config` validates it (:mod:`tiarapost.machine.validate`) against
:mod:`tiarapost.machine.schema` (types, units, ranges, cross-field rules, the model it gives) and raises one
:class:`MachineFileError` naming the file and every bad field. The nominal model (Appendix A) is
computed from ``MachineConfig.design`` by :mod:`tiarapost.machine.chain`.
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
from . import schema
from .validate import validate

N_AXES = 6
WORK_OFFSETS = schema.WORK_OFFSETS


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
    #: validated ``[overrides]``: Machine attribute (``"F_l"``, ``"L"`` …) -> array
    overrides: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def hash(self) -> str:
        """SHA-256 over the canonical JSON of every parameter (streams record it)."""
        return hashlib.sha256(json.dumps(self.raw, sort_keys=True).encode()).hexdigest()


def bundled_machine_path() -> Path:
    """Path of the bundled Tiara machine file."""
    return Path(str(resources.files("tiarapost.machine").joinpath("data/tiara.toml")))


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
    v = validate(doc, shown)
    design = {f"{s}.{k}": a for (s, k), a in v.items() if schema.BY_SECTION[s][k].design}
    offsets = {k: a for (s, k), a in v.items() if s == "work_offsets"}
    overrides = {schema.BY_SECTION[s][k].attr: a for (s, k), a in v.items() if s == "overrides"}
    n0 = v[("program", "start_n")]
    g = lambda s, k: float(v[(s, k)])  # noqa: E731
    c = lambda s, k: int(v[(s, k)])  # noqa: E731   hardware counts (TOML integers)
    return MachineConfig(
        path=shown,
        name=str(doc.get("name", p.stem)),
        design=design,
        dynamics=Dynamics(g("dynamics", "jerk_peak"), g("dynamics", "accel_peak"),
                          g("dynamics", "vel_peak"), g("dynamics", "rapid_feed")),
        servo=Servo(g("servo", "sample_period"), c("servo", "encoder_lines"),
                    c("servo", "quadrature"), g("servo", "screw_lead"),
                    c("servo", "dac_bits"), g("servo", "dac_volts"),
                    v[("servo", "Kp")], v[("servo", "Kd")], v[("servo", "Ki")]),
        limits=Limits(g("joints", "pivot_max_deg"), g("legs", "strut_diameter"),
                      g("joints", "min_strut_clearance"), g("joints", "singularity_min_rcond")),
        program=ProgramDefaults(v[("program", "start_G")], n0 / np.linalg.norm(n0),
                                g("program", "chordal_tolerance"), g("program", "path_tolerance"),
                                offsets),
        raw=doc,
        overrides=overrides,
    )
