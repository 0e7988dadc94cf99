"""The nominal kinematic model: what inverse/forward kinematics and the checker need.

:class:`Machine` = a validated :class:`~.config.MachineConfig` plus the parameters computed from it
by the transform chain (:func:`~.chain.compute_tables`), optionally replaced by the measured or
calibrated values of the machine file's ``[overrides]`` section.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .config import MachineConfig
from .schema import BY_SECTION
from .validate import model_arrays

# [overrides] key -> (model attribute, shape); the schema validates them
OVERRIDES = {k: (fd.attr, fd.shape) for k, fd in BY_SECTION["overrides"].items()}


@dataclass(frozen=True)
class Machine:
    """Kinematic parameters of one machine (all in mm, frame B unless noted).

    Attributes
    ----------
    F_l : ndarray (6, 3)
        Slide joint centres at home (Table A.8, eq 3.16).
    U : ndarray (6, 3)
        Slide axis unit vectors (eq 3.30; nominal (0, 0, 1)).
    P_G : ndarray (6, 3)
        Platform joint centres in the platform frame G (Table A.16, eq 3.26).
    joint_vector_G : ndarray (6, 3)
        Platform joint vectors in G, joint base → centre (Table A.15, eq 3.27).
    axis1_G : ndarray (6, 3)
        Platform Cardan axis 1 unit vectors in G (Table A.20), used by eqs 3.34–3.37.
    L : ndarray (6,)
        Leg lengths, joint centre to joint centre (Table A.19, eq 3.29).
    stroke : ndarray (6,)
        Slide strokes Lact (Table A.10, eq 3.18): λ_i ∈ [0, stroke_i].
    tables : dict
        Every Appendix A table as computed by the chain (before overrides).
    """

    config: MachineConfig
    F_l: np.ndarray
    U: np.ndarray
    P_G: np.ndarray
    joint_vector_G: np.ndarray
    axis1_G: np.ndarray
    L: np.ndarray
    stroke: np.ndarray
    tables: dict = field(repr=False)
    overridden: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, cfg: MachineConfig) -> "Machine":
        a = model_arrays(cfg.design, cfg.overrides)
        t = a["tables"]
        return cls(config=cfg, F_l=a["F_l"], U=a["U"], P_G=a["P_G"], joint_vector_G=t["A.15"],
                   axis1_G=a["axis1_G"], L=a["L"], stroke=a["stroke"], tables=t,
                   overridden=tuple(sorted(cfg.overrides)))

    # convenient views of the configuration
    @property
    def dynamics(self):
        return self.config.dynamics

    @property
    def servo(self):
        return self.config.servo

    @property
    def limits(self):
        return self.config.limits

    @property
    def program(self):
        return self.config.program

    @property
    def hash(self) -> str:
        return self.config.hash

    @property
    def F_u(self) -> np.ndarray:
        """Slide joint centres at the upper end of the stroke (Table A.11, eq 3.19)."""
        return self.F_l + self.stroke[:, None] * self.U

    def with_params(self, **changes) -> "Machine":
        """A copy with some kinematic arrays replaced (calibration, sensitivity analysis)."""
        return replace(self, **changes)
