"""Settings of the G-code front end: start pose, rapid feed, chordal tolerance, work offsets."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MachineFileError
from .arcs import MM_PER_INCH

WORK_OFFSET_CODES = ("G54", "G55", "G56", "G57", "G58", "G59")
#: a tool table's units (``GcodeSettings.tool_table_units``) → mm per unit
TOOL_TABLE_UNITS_MM = {"mm": 1.0, "inch": MM_PER_INCH}


def _vec3(value, what: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be 3 finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class GcodeSettings:
    """What the interpreter needs from the machine file and the command line.

    Attributes
    ----------
    start_G : tuple (3,)
        Tool-tip position the program starts from, mm, frame B (default: the pre-home pose
        of thesis §4.7.2, (0, 0, 1990)).
    start_n : tuple (3,)
        Unit tool axis at the start (normalised here).
    rapid_feed_mm_s : float
        Tool-tip feed of G0 moves, mm/s.
    chordal_tolerance_mm : float
        Largest distance between an arc and its chords, mm.
    work_offsets : dict[str, tuple (3,)]
        ``"G54"`` … ``"G59"`` → origin of that work coordinate system in frame B, mm. A code not
        given has offset zero (program coordinates = machine coordinates), as in LinuxCNC.
    path_tolerance_mm : float
        Path tolerance of ``G64`` written without P, mm (the machine file's
        ``[program] path_tolerance``; issue 12: G64 alone = the machine's default bound).
    subroutine_path : tuple[str, ...]
        Directories searched, in order, for ``o<name> call`` subroutine files ``name.ngc``
        (LinuxCNC's ``[RS274NGC] SUBROUTINE_PATH``; ``--subroutine-path``). The program's own
        directory is searched first.
    tool_table : str or None
        A LinuxCNC ``tool.tbl`` file for G43/M6/M61 (``--tool-table``); ``None`` = no table.
    tool_table_units : str
        The units of its lengths and diameters: ``"mm"`` (the machine's), or ``"inch"`` for a
        table from an inch LinuxCNC configuration (``[TRAJ] LINEAR_UNITS = inch``: LinuxCNC
        keeps the table in machine units; ``--tool-table-units``).
    """

    start_G: tuple = (0.0, 0.0, 1990.0)
    start_n: tuple = (0.0, 0.0, 1.0)
    rapid_feed_mm_s: float = 200.0
    chordal_tolerance_mm: float = 0.001
    work_offsets: dict = field(default_factory=dict)
    path_tolerance_mm: float = 0.01
    subroutine_path: tuple = ()
    tool_table: str | None = None
    tool_table_units: str = "mm"

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "start_G", _vec3(self.start_G, "start_G"))
        n = np.asarray(_vec3(self.start_n, "start_n"))
        norm = float(np.linalg.norm(n))
        if not norm > 1e-9:
            raise ValueError("start_n must not be the zero vector")
        set_(self, "start_n", tuple(float(c) for c in n / norm))
        if not (self.rapid_feed_mm_s > 0 and np.isfinite(self.rapid_feed_mm_s)):
            raise ValueError("rapid_feed_mm_s must be > 0")
        if not (self.chordal_tolerance_mm > 0 and np.isfinite(self.chordal_tolerance_mm)):
            raise ValueError("chordal_tolerance_mm must be > 0")
        offsets = {}
        for code, value in dict(self.work_offsets).items():
            if code not in WORK_OFFSET_CODES:
                raise ValueError(f"work offset {code!r}: expected one of {WORK_OFFSET_CODES}")
            offsets[code] = _vec3(value, f"work offset {code}")
        set_(self, "work_offsets", offsets)
        if not (self.path_tolerance_mm > 0 and np.isfinite(self.path_tolerance_mm)):
            raise ValueError("path_tolerance_mm must be > 0")
        set_(self, "subroutine_path", tuple(str(d) for d in self.subroutine_path))
        if self.tool_table_units not in TOOL_TABLE_UNITS_MM:
            raise ValueError(f"tool table units {self.tool_table_units!r}: expected one of "
                             f"{', '.join(TOOL_TABLE_UNITS_MM)}")

    @classmethod
    def from_machine(cls, cfg, **overrides) -> "GcodeSettings":
        """Settings from a :class:`tiarapost.machine.config.MachineConfig`; keyword arguments
        (``start_G``, ``start_n``, ``chordal_tolerance_mm``, ``work_offsets`` …) override it."""
        p = cfg.program
        kw = dict(start_G=p.start_G, start_n=p.start_n,
                  rapid_feed_mm_s=cfg.dynamics.rapid_feed_mm_s,
                  chordal_tolerance_mm=p.chordal_tolerance_mm,
                  work_offsets=dict(p.work_offsets),
                  path_tolerance_mm=p.path_tolerance_mm)
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**kw)


def load_setup_file(path) -> dict[str, tuple]:
    """Work offsets from a setup file (TOML, a ``[work_offsets]`` table ``G54 = [x, y, z]``).

    Raises :class:`MachineFileError` naming the file and the field.
    """
    import tomllib

    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except OSError as exc:
        raise MachineFileError(path, None, f"cannot read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MachineFileError(path, None, f"not valid TOML: {exc}") from None
    table = doc.get("work_offsets")
    if not isinstance(table, dict):
        raise MachineFileError(path, "[work_offsets]", "missing section")
    out = {}
    for code, value in table.items():
        if code not in WORK_OFFSET_CODES:
            raise MachineFileError(path, f"work_offsets.{code}", f"expected one of {WORK_OFFSET_CODES}")
        try:
            out[code] = _vec3(value, code)
        except (TypeError, ValueError):
            raise MachineFileError(path, f"work_offsets.{code}",
                                   f"expected 3 numbers, got {value!r}") from None
    return out
