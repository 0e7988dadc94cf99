"""Closed-loop homing, one axis at a time, from the pre-home zone (thesis §4.7, Fig 4.6).

For each axis in turn, the other five hold their positions under the PID (the brakes are
released, so an axis that let go would fall — which is why open-loop homing, H_OL, and
H_TO_CENTER are refused, §4.7.1):

1. move toward home (−) at ``home_speed_mm_s`` until the debounced home (min) switch trips;
   travel is limited to the pre-home zone (40 mm, §4.7.2) plus the switch offset — a switch
   not found there stops the machine (the axis was not in its pre-home zone);
2. reverse (+) at a quarter of the speed until the switch releases;
3. continue (+) until the encoder index pulse: that count is home;
4. hold home while the next axis homes.

On the simulator the index pulse is the plant's flag; on the STG-II it is the card's index
latch (``StgBackend.index_seen``), so the same code homes the card (tested end to end against
the card emulator with simulated axes behind it). With ``keep_armed=True`` the machine stays
armed, holding home, and :attr:`HomeResult.core` is the running :class:`ServoCore` (``play
--backend stg`` continues from it without letting the brakes take the load).

The min switch of the axis being homed is the only limit input allowed during homing.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import RuntimeFault
from .config import RuntimeConfig
from .servo import ServoCore

HOMING_MODES = ("closed_loop", "open_loop", "to_center")
#: Travel allowed beyond the pre-home zone while looking for the switch (mm): the switch sits
#: a few mm before home.
SWITCH_SEARCH_MARGIN_MM = 10.0


@dataclass
class HomeResult:
    completed: bool
    stopped_by: str | None
    home_offset_counts: list
    positions_mm: list
    events: list = field(default_factory=list)
    #: the armed core holding home (``keep_armed=True`` and completed), else None
    core: ServoCore | None = field(default=None, repr=False)
    #: servo cycles run (arming included), as :class:`~tiarapost.runtime.play.RunResult`
    cycles: int = 0
    #: per axis, the largest |setpoint − actual| seen while homing (counts)
    max_following_error_counts: list = field(default_factory=lambda: [0.0] * 6)

    def to_json(self) -> dict:
        return {"completed": self.completed, "stopped_by": self.stopped_by,
                "cycles": self.cycles,
                "max_following_error_counts": [round(float(e), 1)
                                               for e in self.max_following_error_counts],
                "home_offset_counts": self.home_offset_counts,
                "positions_mm": [round(p, 4) for p in self.positions_mm], "events": self.events}


def home(backend, servo, config: RuntimeConfig | None = None, *, mode: str = "closed_loop",
         order=range(6), faults=(), logger=None, keep_armed: bool = False,
         on_core=None) -> HomeResult:
    """Home the axes in ``order``; returns the home offsets (raw counts at home).

    ``on_core(core)`` is called with the :class:`ServoCore` before it moves (the CLI installs
    its Ctrl-C = E-stop handler there).
    """
    if mode != "closed_loop":
        raise RuntimeFault(f"{mode} homing refused: only closed-loop homing is safe on the "
                           "Tiara (§4.7.1: one brake line for all six axes — an axis whose "
                           "amplifier is off while the others move is free to fall)")
    rc = config or RuntimeConfig()
    backend.open()
    core = ServoCore(backend, servo, rc, faults=faults, logger=logger, homed=False)
    if on_core is not None:
        on_core(core)
    counts, _ = backend.read()
    core.home_offset = list(counts)           # until homed: counts from the start position
    stop = core.arm()
    sp = [float(a) for a in core.act]
    T, cpm = core.T, core.cpm
    n = core.debounce.n
    for axis in (order if stop is None else ()):
        stop = _home_axis(core, sp, axis, rc, T, cpm, n)
        if stop:
            break
        core.homed[axis] = True
    armed = keep_armed and stop is None
    if stop is None and not armed:
        stop = core.finish(sp)
    pos = [a / cpm for a in core.act]
    return HomeResult(stop is None, stop, list(core.home_offset), pos, core.events,
                      core if armed else None, cycles=core.k,
                      max_following_error_counts=list(core.max_fe))


def _home_axis(core: ServoCore, sp, i, rc, T, cpm, n) -> str | None:
    v = rc.home_speed_mm_s * cpm * T           # counts per cycle
    limit = (rc.pre_home_zone_mm + SWITCH_SEARCH_MARGIN_MM) * cpm
    start = sp[i]
    core.event("homing", axis=i, phase="seek_switch")
    while core.debounce.cmin[i] < n:           # 1: toward the switch
        sp[i] -= v
        if start - sp[i] > limit:
            return core.inhibit("homing", axis=i,
                                detail="home switch not found: axis outside its pre-home zone")
        r = core.cycle(sp, homing_axis=i)
        if r:
            return r
    core.event("homing", axis=i, phase="leave_switch")
    while core.debounce.cmin[i] > 0:           # 2: back off until it releases
        sp[i] += v / 4
        r = core.cycle(sp, homing_axis=i)
        if r:
            return r
    core.b.index_seen(i)                       # 3: forget older index pulses
    core.event("homing", axis=i, phase="seek_index")
    travel = 0.0
    while True:
        sp[i] += v / 4
        travel += v / 4
        if travel > rc.pre_home_zone_mm * cpm:
            return core.inhibit("homing", axis=i, detail="no encoder index after the switch")
        r = core.cycle(sp, homing_axis=i)
        if r:
            return r
        if core.b.index_seen(i):
            break
    here = core.act[i]
    core.home_offset[i] += int(here)           # 4: this count is home
    sp[i] -= int(here)
    core.act[i] -= int(here)
    sp[i] = 0.0                                # hold home
    core.pid.e_prev[i] = sp[i] - core.act[i]
    core.event("homed", axis=i, home_count=core.home_offset[i])
    return None
