"""The codes and words of the dialect: modal groups, supported and unsupported codes
(LinuxCNC's modal groups; wording of LinuxCNC's and grbl's errors)."""
from __future__ import annotations


class LineError(Exception):
    """An interpretation error in one line; ``letter`` is the word to point the caret at."""

    def __init__(self, message: str, letter: str | None = None, nth: int = 0):
        super().__init__(message)
        self.message = message
        self.letter = letter
        self.nth = nth
        """Which occurrence of ``letter`` in the line (0-based) the caret points at."""


def _canonical(value: str) -> str:
    """'01' -> '1', '61.10' -> '61.1', '0.0' -> '0' (the spelling of a G/M number)."""
    f = float(value)
    r = round(f, 1)
    return str(int(r)) if r == int(r) else f"{r:g}"


# number as written -> code; code -> modal group. G40/G49/G80 select the states this machine is always in
# (no cutter compensation, no tool length offset, no canned cycle) and are accepted.
_G = {"0": "G0", "1": "G1", "2": "G2", "3": "G3", "4": "G4", "17": "G17", "18": "G18",
      "19": "G19", "20": "G20", "21": "G21", "40": "G40", "49": "G49", "54": "G54", "55": "G55",
      "56": "G56", "57": "G57", "58": "G58", "59": "G59", "61": "G61", "61.1": "G61.1",
      "64": "G64", "80": "G80", "90": "G90", "91": "G91", "90.1": "G90.1", "91.1": "G91.1",
      "94": "G94"}
G_GROUP = {"G0": "motion", "G1": "motion", "G2": "motion", "G3": "motion", "G80": "motion",
           "G4": "non-modal", "G17": "plane", "G18": "plane", "G19": "plane",
           "G20": "units", "G21": "units", "G40": "cutter compensation",
           "G49": "tool length offset", "G90": "distance mode", "G91": "distance mode",
           "G90.1": "arc distance mode", "G91.1": "arc distance mode", "G94": "feed rate mode",
           "G61": "path control", "G61.1": "path control", "G64": "path control",
           **{f"G{c}": "coordinate system" for c in range(54, 60)}}
G_UNSUPPORTED = {"5", "5.1", "5.2", "5.3", "7", "8", "10", "17.1", "18.1", "19.1", "28", "28.1",
                 "30", "30.1", "33", "33.1", "38.2", "38.3", "38.4", "38.5", "41", "41.1", "42",
                 "42.1", "43", "43.1", "43.2", "52", "53", "59.1", "59.2", "59.3", "73", "76",
                 "81", "82", "83", "84", "85", "86", "87", "88", "89", "92", "92.1", "92.2",
                 "92.3", "93", "95", "96", "97", "98", "99"}
_M = {"0": "M0", "1": "M1", "2": "M2", "30": "M30", "3": "M3", "4": "M4", "5": "M5", "6": "M6",
      "9": "M9"}
M_GROUP = {"M0": "stopping", "M1": "stopping", "M2": "stopping", "M30": "stopping",
           "M3": "spindle", "M4": "spindle", "M5": "spindle", "M6": "tool change",
           "M9": "coolant"}
M_UNSUPPORTED = {"7", "8", "48", "49", "50", "51", "52", "53", "60", "61", "62", "63", "64",
                 "65", "66", "67", "68", "70", "71", "72", "73", "98", "99"}
SUPPORTED_LETTERS = frozenset("ABCFGIJKMNPRSTXYZ")
SPINDLE = {"M3": "cw", "M4": "ccw", "M5": "off"}


def _codes(letter: str, values, known: dict, groups: dict, unsupported: set) -> dict[str, str]:
    """The ``letter`` codes of a line by modal group; raises :class:`LineError`."""
    codes = {}
    for k, v in enumerate(values):
        code = known.get(v)
        if code is None:
            key = _canonical(v)
            code = known.get(key)
            if code is None:
                if key in unsupported:
                    raise LineError(f"{letter}{key} not supported", letter, k)
                raise LineError(f"unknown {letter.lower()} code used: {letter}{v}", letter, k)
        group = groups[code]
        if group in codes:
            raise LineError(f"two {letter} codes used from the same modal group ({group}): "
                            f"{codes[group]} and {code}", letter, k)
        codes[group] = code
    return codes


def gcodes(gs) -> dict[str, str]:
    """The G codes of a line by modal group; raises :class:`LineError`."""
    return _codes("G", gs, _G, G_GROUP, G_UNSUPPORTED)


def mcodes(ms) -> dict[str, str]:
    """The M codes of a line by modal group; raises :class:`LineError`."""
    return _codes("M", ms, _M, M_GROUP, M_UNSUPPORTED)
