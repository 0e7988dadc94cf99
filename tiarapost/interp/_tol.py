"""Tolerances shared by the interpolators' modules (:mod:`.path`, :mod:`.smooth`, :mod:`.joint`),
so that they decide "no length", "no tilt" and "joined" alike."""

#: a block moving the tool tip less than this (mm) is a pure reorientation (or nothing)
ZERO_LENGTH_MM = 1e-9
#: tool-axis change below this (rad, or unit-vector difference: the same to first order) counts
#: as none
ZERO_TILT_RAD = 1e-12
#: start and end poses of consecutive blocks further apart than this (mm) do not join: stop
CONTINUITY_MM = 1e-6
