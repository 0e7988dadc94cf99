import pytest

from tiarapost.gcode import GcodeSettings


@pytest.fixture
def settings():
    return GcodeSettings(start_G=(0.0, 0.0, 1990.0), start_n=(0.0, 0.0, 1.0), rapid_feed_mm_s=200.0,
                         chordal_tolerance_mm=0.001,
                         work_offsets={"G55": (10.0, 20.0, 2000.0)})
