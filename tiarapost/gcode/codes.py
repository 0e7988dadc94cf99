"""The codes and words of the dialect: LinuxCNC's modal groups, and every G/M code with its
status here — supported, recorded (kept in the blocks or reported, no motion), not yet
supported, or refused with the reason (what a 5-DOF hexapod, offline, cannot do).

Wording of the errors follows LinuxCNC's (``rs274ngc_errors.cc``) where it has one.
"""
from __future__ import annotations


class LineError(Exception):
    """An interpretation error in one line; ``letter`` is the word to point the caret at."""

    def __init__(self, message: str, letter: str | None = None, nth: int = 0):
        super().__init__(message)
        self.message = message
        self.letter = letter
        self.nth = nth
        """Which occurrence of ``letter`` in the line (0-based) the caret points at."""


def _g(group: str, *codes: str) -> dict[str, str]:
    return {c: group for c in codes}


# code -> LinuxCNC modal group (interp_internal.hh / the G-code overview of the manual)
G_GROUP = {
    **_g("non-modal", "G4", "G10", "G28", "G28.1", "G30", "G30.1", "G52", "G53", "G92",
         "G92.1", "G92.2", "G92.3"),
    **_g("motion", "G0", "G1", "G2", "G3", "G5", "G5.1", "G5.2", "G5.3", "G33", "G33.1",
         "G38.2", "G38.3", "G38.4", "G38.5", "G70", "G71", "G71.1", "G71.2", "G72", "G72.1",
         "G72.2", "G73", "G74", "G76", "G80", "G81", "G82", "G83", "G84", "G85", "G86", "G87",
         "G88", "G89"),
    **_g("plane", "G17", "G18", "G19", "G17.1", "G18.1", "G19.1"),
    **_g("distance mode", "G90", "G91"),
    **_g("arc distance mode", "G90.1", "G91.1"),
    **_g("feed rate mode", "G93", "G94", "G95"),
    **_g("units", "G20", "G21"),
    **_g("cutter compensation", "G40", "G41", "G42", "G41.1", "G42.1"),
    **_g("tool length offset", "G43", "G43.1", "G43.2", "G49"),
    **_g("return mode", "G98", "G99"),
    **_g("coordinate system", "G54", "G55", "G56", "G57", "G58", "G59", "G59.1", "G59.2",
         "G59.3"),
    **_g("path control", "G61", "G61.1", "G64"),
    **_g("spindle speed mode", "G96", "G97"),
    **_g("lathe diameter mode", "G7", "G8"),
}
M_GROUP = {
    **_g("stopping", "M0", "M1", "M2", "M30", "M60"),
    **_g("tool change", "M6", "M61"),
    **_g("spindle", "M3", "M4", "M5", "M19"),
    **_g("coolant", "M7", "M8", "M9"),
    **_g("override", "M48", "M49", "M50", "M51", "M52", "M53"),
    **_g("i/o", "M62", "M63", "M64", "M65", "M66", "M67", "M68"),
    **_g("modal state", "M70", "M71", "M72", "M73"),
    **_g("subprogram", "M98", "M99"),
    **{f"M{k}": "user" for k in range(100, 200)},
}

_HEXAPOD = "this machine is a 5-DOF hexapod mill"
REFUSED = {
    "G7": f"lathe diameter mode: {_HEXAPOD}, not a lathe",
    "G8": f"lathe radius mode: {_HEXAPOD}, not a lathe",
    "G33": "spindle-synchronized motion (threading): the offline stream has no spindle "
           "position feedback to synchronize with",
    "G33.1": "rigid tapping: the offline stream has no spindle position feedback to "
             "synchronize with",
    "G76": "lathe threading cycle: the offline stream has no spindle position feedback",
    "G70": f"lathe finishing cycle: {_HEXAPOD}, not a lathe",
    "G71": f"lathe roughing cycle: {_HEXAPOD}, not a lathe",
    "G71.1": f"lathe roughing cycle: {_HEXAPOD}, not a lathe",
    "G71.2": f"lathe roughing cycle: {_HEXAPOD}, not a lathe",
    "G72": f"lathe facing cycle: {_HEXAPOD}, not a lathe",
    "G72.1": f"lathe facing cycle: {_HEXAPOD}, not a lathe",
    "G72.2": f"lathe facing cycle: {_HEXAPOD}, not a lathe",
    **{c: "probing: an offline trajectory cannot stop on a probe signal"
       for c in ("G38.2", "G38.3", "G38.4", "G38.5")},
    "G95": "feed per revolution: the offline stream has no spindle speed feedback",
    **{c: "UVW planes: the machine has no U, V, W axes" for c in ("G17.1", "G18.1", "G19.1")},
    "M19": "spindle orientation: the spindle is not driven by the stream",
    "M60": "pallet change: the machine has no pallet shuttle",
    **{c: "digital/analog I/O: no outputs or inputs are driven by the stream"
       for c in ("M62", "M63", "M64", "M65", "M66", "M67", "M68")},
}
"""Codes a hexapod (offline, 5 DOF) cannot run: the reason, after "<code> refused: "."""

NOT_YET = {c: "Fanuc-style subprograms" for c in ("M98", "M99")}
"""LinuxCNC codes that are not (yet) run here: "<code> not supported (<what>)". The modules
that add them (cycles, splines, cutter compensation, the language layer) remove their entry."""

OTHER_DIALECTS = {
    "6.2": "G6.2 is Fanuc's NURBS interpolation, not a LinuxCNC code (LinuxCNC: G5.2/G5.3)",
    "28.2": "G28.2 is the homing cycle of grbl/RepRap controllers, not a LinuxCNC code: the "
            "machine is homed before a program runs (G28 moves to the stored G28 position)",
}
"""Codes of other controllers that users meet, with a message saying what they are."""

SUPPORTED_LETTERS = frozenset("ABCDFGHIJKLMNPQRSTXYZ@^")
"""Word letters the interpreter takes (``@`` ``^``: LinuxCNC's polar distance and angle)."""
SPINDLE = {"M3": "cw", "M4": "ccw", "M5": "off"}
G_TOLERANCE = 0.001
"""A G number times 10 within this of an integer is that code (LinuxCNC ``read_g``): G1.0001
is G1, G1.04 is "G-code out of range"."""

_known_g: dict[str, str] = {}
_known_m: dict[str, str] = {}


def _name(letter: str, tenths: int) -> str:
    return f"{letter}{tenths // 10}" if tenths % 10 == 0 else f"{letter}{tenths // 10}.{tenths % 10}"


def _gcode(text) -> str:
    code = _known_g.get(text)
    if code is not None:
        return code
    v = float(text) * 10.0
    tenths = round(v)
    if abs(v - tenths) > G_TOLERANCE or tenths < 0:
        raise LineError(f"G-code out of range: G{text} (G codes have at most one decimal "
                        f"digit)", "G")
    code = _name("G", tenths)
    if code not in G_GROUP:
        key = code[1:]
        if key in OTHER_DIALECTS:
            raise LineError(OTHER_DIALECTS[key], "G")
        raise LineError(f"unknown g code used: G{text}", "G")
    if len(_known_g) < 4096:
        _known_g[text] = code
    return code


def _mcode(text) -> str:
    code = _known_m.get(text)
    if code is not None:
        return code
    v = float(text)
    if v != int(v) or v < 0:
        raise LineError(f"non integer value for integer: M{text} (M codes are integers)", "M")
    code = f"M{int(v)}"
    if code not in M_GROUP:
        raise LineError(f"unknown m code used: M{text}", "M")
    if len(_known_m) < 4096:
        _known_m[text] = code
    return code


def status(code: str) -> str | None:
    """``None`` if ``code`` runs here, else the error message for it."""
    if code in REFUSED:
        return f"{code} refused: {REFUSED[code]}"
    if code in NOT_YET:
        return f"{code} not supported ({NOT_YET[code]})"
    return None


def _codes(letter, values, parse, groups) -> dict[str, str]:
    codes: dict[str, str] = {}
    for k, v in enumerate(values):
        try:
            code = parse(v)
        except LineError as exc:
            exc.nth = k
            raise
        bad = status(code)
        if bad is not None:
            raise LineError(bad, letter, k)
        group = groups[code]
        if group in codes and not (group == "coolant" and {codes[group], code} == {"M7", "M8"}):
            raise LineError(f"two {letter} codes used from the same modal group ({group}): "
                            f"{codes[group]} and {code}", letter, k)
        codes[group] = "M7 M8" if group in codes else code
    return codes


def gcodes(gs) -> dict[str, str]:
    """The G codes of a line by modal group; raises :class:`LineError`."""
    return _codes("G", gs, _gcode, G_GROUP)


def mcodes(ms) -> dict[str, str]:
    """The M codes of a line by modal group (M7 with M8: ``"M7 M8"``); raises
    :class:`LineError`."""
    return _codes("M", ms, _mcode, M_GROUP)
