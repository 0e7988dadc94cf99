"""Where an out-of-workspace program would fit: a work-offset hint for an infeasible report.

A program written for a Cartesian mill (LinuxCNC's samples, most CAM output) has its zero on
the part, Z near 0, while the Tiara's workspace lies 2 m down frame B's Z axis (§3.3, §3.8: Z
from about 1960 mm with the tool vertical). Checked as it is, every block is `below_home` on
every slide, and a wall of violations says nothing about the cause. When most of a program's
checked poses are unreachable, :func:`suggest_placement` looks for the translation (frame B,
mm) that makes the most of them reachable — by the workspace's test (strokes and pivot angles,
:func:`tiarapost.workspace.reachable`; the check proves the rest once the program is moved) —
so the report can say "shift it by (0, 0, +2037) mm: a work offset". A hint, not a check:
nothing is moved, and the report's verdict is the same.

The search: the program's poses (the report's trace, at most ``SAMPLE_POSES`` of them, evenly
spaced) shifted along Z in ``STEP_MM`` steps over every height that keeps the program inside
the workspace search box (``workspace.BOX_MM``), with the program's XY as it is and centred on
Z_B; the offset is the middle of the longest run of the best share (the most room on both
sides), rounded to whole mm, then re-evaluated on every sampled pose.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..machine.model import Machine
from ..workspace import BOX_MM, CHUNK_POSES, lowest_z, reachable

#: a hint is offered when at most this share of the program's sampled poses is reachable
MAX_SHARE_FOR_HINT = 0.5
#: ... and the offset found reaches at least this much more of them
MIN_GAIN = 0.25
#: poses of the program the search evaluates at each candidate offset (evenly spaced)
SEARCH_POSES = 256
#: poses the chosen offset is re-evaluated on (the share reported)
SAMPLE_POSES = 4096
#: spacing of the candidate heights, mm
STEP_MM = 10.0
#: an XY centre closer than this to Z_B is not worth a candidate of its own, mm
CENTRE_TOL_MM = 1.0
#: shares that differ by less than this are equal (one pose in SAMPLE_POSES is 2.4e-4)
SHARE_TOL = 1e-9


@dataclass(frozen=True)
class Placement:
    """A translation that brings a program into the workspace (a hint).

    ``offset_mm`` (3,): added to every programmed position (frame B), as a G54–G59 work offset
    does; ``share_before`` / ``share_after``: the fraction of the ``poses`` sampled program poses
    reachable (strokes, pivots) as programmed and shifted; ``lo_mm`` / ``hi_mm`` (3,): the
    program's extents as programmed (frame B); ``workspace_z0_mm``: the lowest reachable point
    on Z_B with the tool vertical (:func:`tiarapost.workspace.lowest_z`, §3.8)."""

    offset_mm: tuple[float, float, float]
    share_before: float
    share_after: float
    poses: int
    lo_mm: tuple[float, float, float]
    hi_mm: tuple[float, float, float]
    workspace_z0_mm: float

    def to_dict(self) -> dict:
        return {"offset_mm": list(self.offset_mm), "share_before": self.share_before,
                "share_after": self.share_after, "poses": self.poses,
                "extents_mm": {"lo": list(self.lo_mm), "hi": list(self.hi_mm)},
                "workspace_z0_mm": self.workspace_z0_mm}

    def text(self) -> str:
        """The note the terminal report prints (two lines)."""
        lo, hi = self.lo_mm, self.hi_mm
        ext = ", ".join(f"{a} {lo[i]:.1f}…{hi[i]:.1f}" for i, a in enumerate("XYZ"))
        dx, dy, dz = (_num(v) for v in self.offset_mm)
        return (f"note: {self.share_before:.0%} of the program's poses are reachable as "
                f"programmed ({ext} mm in frame B; with the tool vertical the workspace "
                f"starts at Z {self.workspace_z0_mm:.0f} on Z_B).\n"
                f"      Shifted by ({dx}, {dy}, {dz}) mm, {self.share_after:.0%} of them are "
                f"(strokes and pivots): a work offset does it, e.g. G54 = [{dx}, {dy}, {dz}] "
                f"under [work_offsets] in a --setup file (added to any offset the program "
                f"already uses).")


def _num(v: float) -> str:
    return f"{v:.0f}" if float(v).is_integer() else f"{v:g}"


def _share(machine: Machine, G: np.ndarray, n: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(K,) share of the poses (G, n) (S, 3) reachable shifted by each of ``offsets`` (K, 3)."""
    S = len(G)
    per = max(1, CHUNK_POSES // max(S, 1))
    out = np.empty(len(offsets))
    for k0 in range(0, len(offsets), per):
        off = offsets[k0:k0 + per]
        P = (G[None, :, :] + off[:, None, :]).reshape(-1, 3)
        ok = reachable(machine, P, np.tile(n, (len(off), 1)))
        out[k0:k0 + len(off)] = ok.reshape(len(off), S).mean(axis=1)
    return out


def _spaced(a: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` rows of ``a``, evenly spaced, the first and last among them."""
    if len(a) <= count:
        return a
    return a[np.unique(np.linspace(0, len(a) - 1, count).round().astype(int))]


def _best_run(shares: np.ndarray, values: np.ndarray) -> tuple[float, float]:
    """(best share, the middle value of the longest run of candidates at the best share)."""
    best = shares.max()
    at = shares >= best - SHARE_TOL
    edges = np.flatnonzero(np.diff(np.r_[0, at.astype(np.int8), 0]))
    starts, ends = edges[::2], edges[1::2]          # runs [start, end)
    k = int(np.argmax(ends - starts))
    return float(best), float(0.5 * (values[starts[k]] + values[ends[k] - 1]))


def suggest_placement(machine: Machine, trace) -> Placement | None:
    """The :class:`Placement` of the program poses of a report's
    :class:`~tiarapost.check.report.Trace`, or None when most of them are reachable already
    (more than ``MAX_SHARE_FOR_HINT``), when none is finite, or when no shift reaches
    ``MIN_GAIN`` more of them. The first block's poses before its end are left out: it starts
    at the machine's start pose, which a work offset does not move."""
    G = np.asarray(trace.G, dtype=float).reshape(-1, 3)
    n = np.asarray(trace.n, dtype=float).reshape(-1, 3)
    first = (np.asarray(trace.block) == 0) & (np.asarray(trace.u) < 1.0)
    keep = np.all(np.isfinite(G), axis=1) & np.all(np.isfinite(n), axis=1) & ~first
    G, n = G[keep], n[keep]
    if not len(G):
        return None
    n = n / np.linalg.norm(n, axis=1, keepdims=True).clip(min=np.finfo(float).tiny)
    Gs, ns = _spaced(G, SAMPLE_POSES), _spaced(n, SAMPLE_POSES)
    zero = np.zeros((1, 3))
    before = float(_share(machine, Gs, ns, zero)[0])
    if before > MAX_SHARE_FOR_HINT:
        return None
    lo, hi = G.min(axis=0), G.max(axis=0)
    dz = np.arange(np.ceil((BOX_MM[2][0] - lo[2]) / STEP_MM) * STEP_MM,
                   BOX_MM[2][1] - hi[2] + STEP_MM / 2, STEP_MM)
    if not len(dz):
        return None                                  # taller than the search box
    centre = 0.5 * (lo[:2] + hi[:2])
    xys = [np.zeros(2)] + ([-centre] if np.hypot(*centre) > CENTRE_TOL_MM else [])
    Gq, nq = _spaced(G, SEARCH_POSES), _spaced(n, SEARCH_POSES)
    found = []
    for xy in xys:
        offs = np.c_[np.tile(xy, (len(dz), 1)), dz]
        found.append((*_best_run(_share(machine, Gq, nq, offs), dz), xy))
    share, z, xy = max(found, key=lambda f: f[0] + SHARE_TOL * (f[2] is xys[0]))
    offset = np.round(np.r_[xy, z])
    after = float(_share(machine, Gs, ns, offset[None])[0])
    if after < before + MIN_GAIN:
        return None
    return Placement(offset_mm=tuple(float(v) + 0.0 for v in offset), share_before=before,
                     share_after=after, poses=len(Gs), lo_mm=tuple(map(float, lo)),
                     hi_mm=tuple(map(float, hi)), workspace_z0_mm=lowest_z(machine))


def placement_of(machine: Machine, report) -> Placement | None:
    """:func:`suggest_placement` of an infeasible report's trace; None for a feasible one."""
    return None if report.feasible else suggest_placement(machine, report.trace)
