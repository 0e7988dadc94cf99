"""Interpolators: blocks in, fixed-period six-slide setpoint chunks out (thesis chapter 5).

``JointInterpolator`` is the thesis' mode (``--interpolation joint``): straight joint-space moves
between the inverse kinematics of the block ends with the S-curve timing law of
:mod:`tiarapost.interp.scurve`. Every mode implements :class:`Interpolator`.
"""
from __future__ import annotations

from .base import BlockTimings, IKFunction, Interpolator, InterpLimits, InterpSummary
from .joint import JointInterpolator
from .cartesian import CartesianInterpolator

__all__ = ["BlockTimings", "IKFunction", "Interpolator", "InterpLimits", "InterpSummary",
           "JointInterpolator", "CartesianInterpolator"]
