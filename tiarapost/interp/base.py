"""What every interpolation mode shares: limits, the summary it produces, and its Protocol."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, Protocol, runtime_checkable

import numpy as np

from ..blocks import Block
from ..errors import UsageError
from ..samples import SampleChunk

#: ``ik(G (N,3) mm, n (N,3)) -> (N,6)`` slide displacements from home, mm (thesis eq 3.33)
IKFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class InterpLimits:
    """Per-slide dynamic limits (§5.2.4) and the servo sampling used by an interpolator.

    Attributes
    ----------
    jerk_mm_s3, accel_mm_s2, vel_mm_s : float
        ``J_peak``, ``a_peak``, ``v_peak`` of every slide.
    sample_period_s : float
        ``T_s`` (0.3 ms on the Tiara, §5.5).
    blu_mm : float
        Basic length unit, one encoder count (20/8192 mm); the §5.4 loop stops below it.
    """

    jerk_mm_s3: float
    accel_mm_s2: float
    vel_mm_s: float
    sample_period_s: float
    blu_mm: float

    def __post_init__(self) -> None:
        for name in ("jerk_mm_s3", "accel_mm_s2", "vel_mm_s", "sample_period_s", "blu_mm"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise UsageError(f"interpolation limit {name} must be a positive number, "
                                 f"got {value!r}")

    @classmethod
    def from_machine(cls, cfg) -> "InterpLimits":
        """Limits of a :class:`tiarapost.machine.config.MachineConfig`."""
        return cls(jerk_mm_s3=float(cfg.dynamics.jerk_mm_s3),
                   accel_mm_s2=float(cfg.dynamics.accel_mm_s2),
                   vel_mm_s=float(cfg.dynamics.vel_mm_s),
                   sample_period_s=float(cfg.servo.sample_period_s),
                   blu_mm=float(cfg.servo.blu_mm))


#: what can limit a block's feed (cartesian mode, ``BlockTimings.limiter``): the programmed
#: feed; a slide's velocity, acceleration (ramps to and from slower points) or jerk (the jerk
#: filter and slow-down zones) limit; the path's curvature; a corner blend sized by the path
#: tolerance; the block too short to reach its speed between two stops
LIMITERS = ("feed", "velocity", "acceleration", "jerk", "curvature", "tolerance", "block length")


@dataclass(frozen=True)
class BlockTimings:
    """Per-block timing actually used, arrays of shape (B,) over every input block.

    ``t_m_s`` is the move time after any limit stretching (0 for dwells and null blocks),
    ``feed_mm_s`` the programmed and ``feed_achieved_mm_s`` = ``|ΔG| / t_m`` the achieved tool-tip
    feed, ``t_start_s`` the block's start on the program clock, ``iterations`` the passes through
    the §5.4 loop. ``limiter`` (cartesian mode; ``None`` in joint mode): per block, what limited
    its peak speed, as an index into :data:`LIMITERS` (−1: no motion).
    """

    index: np.ndarray
    line: np.ndarray
    t_start_s: np.ndarray
    t_m_s: np.ndarray
    t_s_s: np.ndarray
    t_l_s: np.ndarray
    t_c_s: np.ndarray
    feed_mm_s: np.ndarray
    feed_achieved_mm_s: np.ndarray
    iterations: np.ndarray
    limiter: np.ndarray | None = None

    @property
    def t_a_s(self) -> np.ndarray:
        """Acceleration time ``2 t_s + t_l`` (eq 5.1)."""
        return 2.0 * self.t_s_s + self.t_l_s


@dataclass(frozen=True)
class InterpSummary:
    """What an interpolation run produced.

    Attributes
    ----------
    mode : str
        ``"joint"`` (thesis) or ``"cartesian"``.
    samples : int
        Number of samples emitted; sample ``k`` is at ``k * sample_period_s``.
    duration_s : float
        End of motion on the program clock (the last sample is at or just after it).
    peak_jerk_mm_s3, peak_accel_mm_s2, peak_vel_mm_s : ndarray, shape (6,)
        Largest ``|j|``, ``|a|``, ``|v|`` per axis over the whole motion, computed exactly from
        the polynomial phases (so ≥ the value at every emitted sample).
    end_error_mm : float
        ``max_i |p_i(end) − λ_i(G_end, n_end)|`` of the last block (≤ 1 BLU).
    blocks : BlockTimings
    limits : InterpLimits
    """

    mode: str
    samples: int
    duration_s: float
    peak_jerk_mm_s3: np.ndarray
    peak_accel_mm_s2: np.ndarray
    peak_vel_mm_s: np.ndarray
    end_error_mm: float
    blocks: BlockTimings
    limits: InterpLimits


@runtime_checkable
class Interpolator(Protocol):
    """An interpolation mode: blocks in, 0.3 ms sample chunks out (bounded memory).

    ``summary`` is ``None`` until :meth:`generate`'s iterator is exhausted.
    """

    mode: str
    summary: InterpSummary | None

    def generate(self, blocks: Iterable[Block]) -> Iterator[SampleChunk]:
        ...
