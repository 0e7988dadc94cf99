"""The recorded modal codes: spindle speed mode (G96/G97) and S, spindle (M3/M4/M5),
coolant (M7/M8/M9), override switches (M48–M53), user M codes (M100–M199, reported) and
the tool change codes (tools.py). None of them moves the machine; the blocks carry their
state (``Block.spindle``, ``spindle_rpm``, ``css_m_min``, ``coolant``, ``overrides``).
"""
from __future__ import annotations

from . import offsets, tools
from .codes import SPINDLE, LineError

M_PER_FOOT = 0.3048
OVERRIDES = ("feed", "spindle", "feed_hold", "adaptive")
"""The switches of M48–M53 in ``Block.overrides`` order; LinuxCNC starts with feed and
spindle override and feed hold enabled, adaptive feed disabled."""
_SWITCH = {"M50": ("feed",), "M51": ("spindle",), "M52": ("adaptive",), "M53": ("feed_hold",),
           "M48": ("feed", "spindle"), "M49": ("feed", "spindle")}


def spindle_speed(it, code, vals) -> None:
    """G96 [D] (constant surface speed; S in m/min, ft/min under G20) / G97 (S in rpm),
    then S (LinuxCNC sets the mode before the speed)."""
    if code == "G96":
        it.css_mode = True
        if "D" in vals:
            d = float(vals.pop("D"))
            if d < 0:
                raise LineError("negative D word used with G96 (maximum spindle speed)", "D")
            it.note(f"G96 D{d:g}: maximum spindle speed recorded only (the spindle is not "
                    f"driven by the stream)")
    elif code == "G97":
        it.css_mode = False
        it.css = 0.0
    if "S" in vals:
        s = float(vals.pop("S"))
        if s < 0:
            raise LineError("negative spindle speed used (S)", "S")
        if it.css_mode:
            it.css = s * (M_PER_FOOT if it.unit != 1.0 else 1.0)
        else:
            it.rpm = s


def _p_flag(vals, code: str) -> bool:
    """P of M50–M53: absent or 1 = enable, 0 = disable."""
    if "P" not in vals:
        return True
    p = float(vals.pop("P"))
    if p not in (0.0, 1.0):
        raise LineError(f"P word of {code} must be 0 (disable) or 1 (enable)", "P")
    return p == 1.0


def m_codes(it, mc, vals) -> None:
    """The M codes of one line, in LinuxCNC's order (the stop codes are the caller's)."""
    c = mc.get("tool change")
    if c:
        tools.change_tool(it, c, vals)
    c = mc.get("spindle")
    if c:
        it.spindle = SPINDLE[c]
    c = mc.get("modal state")
    if c:
        modal_state(it, c)
    c = mc.get("coolant")
    if c:
        on = set() if c == "M9" or it.coolant == "off" else set(it.coolant.split("+"))
        if "M7" in c:
            on.add("mist")
        if "M8" in c:
            on.add("flood")
        it.coolant = "+".join(k for k in ("mist", "flood") if k in on) or "off"
    c = mc.get("override")
    if c:
        on = set(it.overrides.split())
        enable = c == "M48" or (c != "M49" and _p_flag(vals, c))
        for k in _SWITCH[c]:
            (on.add if enable else on.discard)(k)
        it.overrides = " ".join(k for k in OVERRIDES if k in on)
    c = mc.get("user")
    if c:
        args = " ".join(f"{w}{float(vals.pop(w)):g}" for w in ("P", "Q") if w in vals)
        it.note(f"{c}{' ' + args if args else ''}: user M-code reported, not run")


SAVED = ("unit", "plane", "absolute", "ijk_absolute", "cs", "blend", "tolerance", "feed",
         "rpm", "css", "css_mode", "spindle", "coolant", "overrides")
"""The modal state M70 (M73) saves and M72 (the subroutine's return) restores (LinuxCNC:
units, plane, distance modes, feed mode, coordinate system, path control, spindle speed mode,
spindle, coolant, F and S; not the motion mode, not the position)."""


def modal_state(it, code: str) -> None:
    """M70 save, M71 invalidate, M72 restore; M73 save for the return of the subroutine
    running (:func:`autorestore`; in the main program it has nothing to restore on)."""
    if code == "M70":
        it.saved_state = {k: getattr(it, k) for k in SAVED}
    elif code == "M71":
        it.saved_state = None
    elif code == "M73":
        it.autorestore[it.params.level] = {k: getattr(it, k) for k in SAVED}
    else:
        if it.saved_state is None:
            raise LineError("cannot restore context from invalid stack frame - missing M70?",
                            "M")
        _restore(it, it.saved_state)


def autorestore(it, level: int) -> None:
    """A subroutine of call level ``level`` returns (endsub, return, or left by an error):
    the state its M73 saved comes back (LinuxCNC)."""
    state = it.autorestore.pop(level, None)
    if state is not None:
        _restore(it, state)


def _restore(it, state: dict) -> None:
    for k, v in state.items():
        if k == "cs":
            offsets.select(it, v)
        else:
            setattr(it, k, v)


def _tenths(code: str) -> float:
    """``"G59.3"`` → 593.0, ``"G1"`` → 10.0 (LinuxCNC's encoding of a code in #<_…>)."""
    v = float(code[1:])
    return float(round(v * 10))


_BOOL = {
    "_metric": lambda it: it.unit == 1.0,
    "_imperial": lambda it: it.unit != 1.0,
    "_absolute": lambda it: it.absolute,
    "_incremental": lambda it: not it.absolute,
    "_ijk_absolute_mode": lambda it: it.ijk_absolute,
    "_inverse_time": lambda it: getattr(it, "feed_mode", "G94") == "G93",
    "_units_per_minute": lambda it: getattr(it, "feed_mode", "G94") == "G94",
    "_units_per_rev": lambda it: False,
    "_tool_offset": lambda it: it.tlo_mode != "G49",
    "_retract_r_plane": lambda it: getattr(it, "retract_r", True),       # G99
    "_retract_old_z": lambda it: not getattr(it, "retract_r", True),     # G98
    "_spindle_rpm_mode": lambda it: not it.css_mode,
    "_spindle_css_mode": lambda it: it.css_mode,
    "_lathe_diameter_mode": lambda it: False,
    "_lathe_radius_mode": lambda it: True,
    "_spindle_on": lambda it: it.spindle != "off",
    "_spindle_cw": lambda it: it.spindle == "cw",
    "_mist": lambda it: "mist" in it.coolant,
    "_flood": lambda it: "flood" in it.coolant,
    "_feed_override": lambda it: "feed" in it.overrides.split(),
    "_speed_override": lambda it: "spindle" in it.overrides.split(),
    "_adaptive_feed": lambda it: "adaptive" in it.overrides.split(),
    "_feed_hold": lambda it: "feed_hold" in it.overrides.split(),
}


def named_state(it, name: str) -> float | None:
    """LinuxCNC's predefined read-only globals of the modal state (``#<_metric>``,
    ``#<_coord_system>`` = 540 … 593, ``#<_motion_mode>`` = 10 for G1, ``#<_plane>``,
    ``#<_ccomp>``, ``#<_feed>``, ``#<_rpm>``, ``#<_current_tool>``, ``#<_x>`` … in program
    units), or ``None`` for a name that is not one of them (for the language layer, whose
    ``Parameters.live_named`` may ask here first)."""
    f = _BOOL.get(name)
    if f is not None:
        return 1.0 if f(it) else 0.0
    if name in ("_x", "_y", "_z", "_a", "_b", "_c", "_u", "_v", "_w"):
        return it.params.get(5420 + "xyzabcuvw".index(name[1]))
    if name == "_motion_mode":
        return _tenths(it.motion)
    if name == "_plane":
        return _tenths(it.plane)
    if name == "_coord_system":
        return _tenths(offsets.CS_CODES[it.cs - 1])
    if name == "_ccomp":
        comp = getattr(it, "comp", None)
        side = getattr(comp, "side", None)
        return {"left": 410.0, "right": 420.0}.get(side, 400.0)
    if name == "_feed":          # (LinuxCNC: the F number as written, also after G20/G21)
        return it.feed * 60.0 / it.unit
    if name == "_rpm":
        return it.css if it.css_mode else it.rpm
    if name in ("_current_tool", "_current_pocket"):
        return float(it.tool)
    if name in ("_selected_tool", "_selected_pocket"):
        return float(it.selected_tool)
    if name == "_vmajor":
        return 2.0
    if name == "_vminor":
        return 9.0
    return None
