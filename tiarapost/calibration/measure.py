"""Synthetic experiments: a perturbed "true" machine and simulated laser-tracker measurements."""
from __future__ import annotations

import numpy as np

from ..errors import NumericalError
from ..kinematics import forward, inverse
from ..machine.model import Machine
from . import params as P
from .io import Measurements

# Table 6.1 magnitudes (§6.6.3): 0.05 mm joint coordinates, 1 mm leg length, 1° slide axis
TABLE61_JOINT_MM = 0.05
TABLE61_LEG_MM = 1.0
TABLE61_SLIDE_DEG = 1.0
FK_CONVERGED_MM = 1e-6


def perturbation(rng: np.random.Generator, joint_mm: float = TABLE61_JOINT_MM,
                 leg_mm: float = TABLE61_LEG_MM, slide_deg: float = TABLE61_SLIDE_DEG) -> np.ndarray:
    """θ (54,) at the given magnitudes on every leg with random signs.

    Every slide- and platform-joint coordinate is off by ±joint_mm, every leg length by ±leg_mm,
    and every slide axis tilted by exactly slide_deg in a random direction.
    """
    t = np.zeros((P.N_LEGS, P.PER_LEG))
    sign = lambda *shape: rng.choice([-1.0, 1.0], size=shape)  # noqa: E731
    t[:, 0:3] = joint_mm * sign(6, 3)
    t[:, 5:8] = joint_mm * sign(6, 3)
    t[:, 8] = leg_mm * sign(6)
    phi = rng.uniform(0.0, 2 * np.pi, 6)
    t[:, 3], t[:, 4] = np.radians(slide_deg) * np.cos(phi), np.radians(slide_deg) * np.sin(phi)
    return t.ravel()


def perturbed_machine(m: Machine, rng: np.random.Generator, **magnitudes) -> Machine:
    """``m`` with :func:`perturbation` applied (a synthetic "true" machine)."""
    return P.apply(m, perturbation(rng, **magnitudes))


def simulate(m_nominal: Machine, m_true: Machine, G, n, noise_mm: float,
             rng: np.random.Generator, slides=None, axis: bool = True) -> Measurements:
    """Measurements of planned poses on the true machine.

    The nominal machine commands the slides for each planned pose (or ``slides`` as planned); the
    true machine's forward kinematics gives the actual pose; Gaussian noise σ = noise_mm is added
    to each tip coordinate and σ = noise_mm / AXIS_LEVER_MM to each axis component (then
    renormalised). ``axis=False`` makes 3-D measurements.
    """
    G = np.atleast_2d(np.asarray(G, dtype=float))
    n = np.atleast_2d(np.asarray(n, dtype=float))
    lam = inverse(m_nominal, G, n).slides if slides is None else np.asarray(slides, dtype=float)
    fk = forward(m_true, lam, G, n)
    if not np.all(fk.residual_mm < FK_CONVERGED_MM):
        raise NumericalError("forward kinematics of the true machine did not converge for "
                             f"{int(np.sum(fk.residual_mm >= FK_CONVERGED_MM))} pose(s)")
    Gm = fk.G + rng.normal(0.0, noise_mm, fk.G.shape)
    nm = None
    if axis:
        nm = fk.n + rng.normal(0.0, noise_mm / P.AXIS_LEVER_MM, fk.n.shape)
        nm /= np.linalg.norm(nm, axis=1, keepdims=True)
    return Measurements(slides=lam, G=Gm, n=nm)
