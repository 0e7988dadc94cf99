"""Calibration files: measurement and pose CSVs, and the calibrated machine file (TOML text).

Measurement CSV (one row per measured pose; header required, column order free)::

    l0,l1,l2,l3,l4,l5,x,y,z[,nx,ny,nz]

``l*`` slide positions (mm from home, as commanded/read from the encoders), ``x,y,z`` the measured
tool tip in frame B (mm), optional ``nx,ny,nz`` the measured spindle axis (a 5-D measurement).
Pose CSV (``calibration-plan`` output): ``x,y,z,nx,ny,nz,l0..l5`` (the nominal slides).
"""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MachineFileError, UsageError
from ..machine.config import bundled_machine_path
from ..outputs import atomic_output
from ..machine.model import OVERRIDES, Machine

SLIDE_COLS = tuple(f"l{i}" for i in range(6))
POS_COLS = ("x", "y", "z")
AXIS_COLS = ("nx", "ny", "nz")
UNIT_TOLERANCE = 1e-2          # |n| of a measured axis must be within this of 1


@dataclass(frozen=True)
class Measurements:
    """Measured poses. slides (N, 6) mm; G (N, 3) mm in B; n (N, 3) unit or None (3-D)."""

    slides: np.ndarray
    G: np.ndarray
    n: np.ndarray | None

    @property
    def dofs(self) -> int:
        return 3 if self.n is None else 5


def _read_table(path, required, optional=()):
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise UsageError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not rows:
        raise UsageError(f"{path}: empty file (expected a header line)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise UsageError(f"{path}: missing column(s) {', '.join(missing)} (header: {','.join(header)})")
    present = [c for c in optional if c in header]
    if present and len(present) != len(optional):
        raise UsageError(f"{path}: give all of {', '.join(optional)} or none")
    cols = list(required) + present
    idx = [header.index(c) for c in cols]
    out = np.empty((len(rows) - 1, len(cols)))
    for k, row in enumerate(rows[1:]):
        try:
            out[k] = [float(row[j]) for j in idx]
        except (ValueError, IndexError):
            raise UsageError(f"{path}:{k + 2}: expected numbers in columns {','.join(cols)}") from None
    if not np.all(np.isfinite(out)):
        raise UsageError(f"{path}: non-finite value")
    if len(out) == 0:
        raise UsageError(f"{path}: no data rows")
    return {c: out[:, j] for j, c in enumerate(cols)}


def _unit_axes(path, t):
    n = np.stack([t[c] for c in AXIS_COLS], axis=1)
    norm = np.linalg.norm(n, axis=1)
    bad = np.nonzero(np.abs(norm - 1.0) > UNIT_TOLERANCE)[0]
    if len(bad):
        raise UsageError(f"{path}:{bad[0] + 2}: n is not a unit vector (|n| = {norm[bad[0]]:.6g})")
    return n / norm[:, None]


def read_measurements(path) -> Measurements:
    t = _read_table(path, SLIDE_COLS + POS_COLS, AXIS_COLS)
    n = _unit_axes(path, t) if "nx" in t else None
    return Measurements(slides=np.stack([t[c] for c in SLIDE_COLS], axis=1),
                        G=np.stack([t[c] for c in POS_COLS], axis=1), n=n)


def read_poses(path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Planned poses: G (N, 3), n (N, 3), slides (N, 6) or None when no l* columns."""
    t = _read_table(path, POS_COLS + AXIS_COLS, SLIDE_COLS)
    G = np.stack([t[c] for c in POS_COLS], axis=1)
    lam = np.stack([t[c] for c in SLIDE_COLS], axis=1) if "l0" in t else None
    return G, _unit_axes(path, t), lam


def _write_text(path, text: str, what: str) -> None:
    with atomic_output(path, "w", what=what, newline="") as fh:
        fh.write(text)


def _csv_text(cols, data) -> str:
    lines = [",".join(cols)]
    lines += [",".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(lines) + "\n"


def write_measurements(path, meas: Measurements) -> None:
    cols = SLIDE_COLS + POS_COLS + (() if meas.n is None else AXIS_COLS)
    parts = [meas.slides, meas.G] + ([] if meas.n is None else [meas.n])
    _write_text(path, _csv_text(cols, np.concatenate(parts, axis=1)), "measurements")


def write_poses(path, G, n, slides) -> None:
    _write_text(path, _csv_text(POS_COLS + AXIS_COLS + SLIDE_COLS,
                                np.concatenate([G, n, slides], axis=1)), "poses")


# ---- machine files ---------------------------------------------------------------------------

_SECTION = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")


def machine_source_path(machine_arg) -> Path:
    """The file a ``--machine`` option names (the bundled Tiara machine when None)."""
    return Path(machine_arg) if machine_arg is not None else bundled_machine_path()


def _strip_overrides(text: str) -> str:
    """The TOML text without its ``[overrides]`` table (section header to the next header)."""
    out, skipping = [], False
    for line in text.splitlines():
        m = _SECTION.match(line)
        if m:
            skipping = m.group(1) == "overrides"
        if not skipping:
            out.append(line)
    return "\n".join(out).rstrip() + "\n"


def _toml_array(a: np.ndarray) -> str:
    if a.ndim == 1:
        return "[" + ", ".join(repr(float(v)) for v in a) + "]"
    return "[\n" + ",\n".join("    " + _toml_array(row) for row in a) + ",\n]"


def machine_file_text(source_text: str, m: Machine, comment: str = "") -> str:
    """``source_text`` with its [overrides] replaced by the kinematic arrays of ``m``.

    Writes slide_joint_home, slide_axis, platform_joint and leg_length, plus any other override
    the source already had (stroke, platform_joint_axis1), so the file loads like the source.
    """
    keys = ["slide_joint_home", "slide_axis", "platform_joint", "leg_length"]
    keys += [k for k, (attr, _) in OVERRIDES.items() if k not in keys and attr in m.overridden]
    lines = ["", "[overrides]"]
    lines += [f"# {c}" for c in comment.splitlines()] if comment else []
    for k in keys:
        lines.append(f"{k} = {_toml_array(np.asarray(getattr(m, OVERRIDES[k][0]), dtype=float))}")
    return _strip_overrides(source_text) + "\n".join(lines) + "\n"


def write_machine_file(path, source_path, m: Machine, comment: str = "") -> None:
    """Write the machine file for ``m``: the source file's text with new [overrides] (atomic)."""
    try:
        text = Path(source_path).read_text()
    except OSError as exc:
        raise MachineFileError(str(source_path), None, f"cannot read: {exc.strerror or exc}") from None
    _write_text(path, machine_file_text(text, m, comment), "machine file")
