"""Tools: the LinuxCNC ``tool.tbl`` file, T/M6/M61 tool changes, G43/G43.1/G43.2/G49 tool
length offsets and G10 L1/L10/L11 tool table entries.

Convention (thesis §3.5.1, kinematics.py). The kinematics' point G is the tip of the tool the
machine file describes (``[platform] L_spi``, platform surface to tool tip); its unit tool
axis n points from the platform (spindle) to the tip (Z_G "points to the tool tip"; the
platform joints are at z = −L_spi in frame G). With a tool length offset L in force the
program coordinates are the tip of the current tool, L further out along n, so the pose the
blocks carry (the controlled point, what the kinematics, the checker and the stream see) is

    G_controlled = G_programmed − L · n

i.e. the programmed tip plus L along the unit axis from the tip toward the spindle (−n).
A change of L does not move the machine: the controlled point stays and the programmed tip
moves by ΔL·n (LinuxCNC likewise shifts its current point, ``current_z += old − new``; its
tools point along −Z, so its shift has the opposite sign in Z).

Only the length (the table's Z) is a tool offset here: a tool with X/Y/A/B offsets (lathe
tools, G43.1 X…) is refused. Tool table lengths and diameters are in the machine's units, mm,
or inches for a table from an inch LinuxCNC configuration (``unit_mm`` = 25.4).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import MachineFileError
from .codes import LineError

_FIELDS = "PXYZABCUVWDIJQ"


@dataclass(frozen=True)
class Tool:
    """One tool table entry: number, pocket, length (Z offset, mm), diameter (mm), the other
    offsets (X Y A B C U V W; must be 0 to be used here) and the comment."""

    number: int
    pocket: int = 0
    length_mm: float = 0.0
    diameter_mm: float = 0.0
    other: tuple = ()
    comment: str = ""


def load_tool_table(path, unit_mm: float = 1.0) -> dict[int, Tool]:
    """A LinuxCNC tool table: lines ``T1 P1 Z25.4 D6.35 ;comment`` (words in any order,
    ``;`` starts the comment, blank lines skipped), its lengths and diameters in units of
    ``unit_mm`` mm (the X Y offsets are not converted: any non-zero one refuses the tool).
    Raises :class:`MachineFileError` naming the file and line."""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError as exc:
        raise MachineFileError(path, None, f"cannot read: {exc.strerror or exc}") from None
    tools: dict[int, Tool] = {}
    for k, raw in enumerate(lines, start=1):
        text, _, comment = raw.partition(";")
        words = text.split()
        if not words:
            continue
        got: dict[str, float] = {}
        for w in words:
            letter, num = w[0].upper(), w[1:]
            if letter != "T" and letter not in _FIELDS:
                raise MachineFileError(path, f"line {k}", f"unknown word {w!r} (expected T P "
                                       f"X Y Z A B C U V W D I J Q)")
            try:
                v = float(num)
            except ValueError:
                raise MachineFileError(path, f"line {k}", f"bad number in {w!r}") from None
            if v != v or abs(v) > 1e9:
                raise MachineFileError(path, f"line {k}", f"number out of range in {w!r}")
            if letter in got:
                raise MachineFileError(path, f"line {k}", f"two {letter} words")
            got[letter] = v
        t = got.get("T")
        if t is None or t != int(t) or t < 0:
            raise MachineFileError(path, f"line {k}", "missing or bad T word (tool number)")
        if int(t) in tools:
            raise MachineFileError(path, f"line {k}", f"tool {int(t)} listed twice")
        other = tuple(got.get(c, 0.0) for c in "XYABCUVW")
        tools[int(t)] = Tool(int(t), int(got.get("P", 0)), got.get("Z", 0.0) * unit_mm,
                             got.get("D", 0.0) * unit_mm, other, comment.strip())
    return tools


def _tool_number(v, letter: str) -> int:
    f = float(v)
    if f < 0 or f != int(f):
        raise LineError(f"{letter} word must be a non-negative integer tool number", letter)
    return int(f)


def lookup(it, number: int, letter: str, length_wanted: bool = True) -> Tool:
    """The table entry of tool ``number`` (tool 0 = no tool: length 0). Without a table any
    tool has length 0 (a note says so once, when a length is wanted: G43, M6 under G43)."""
    if number == 0:
        return Tool(0)
    tool = it.tools.get(number) if it.tools else None
    if tool is None:
        if it.settings.tool_table is not None:
            raise LineError(f"requested tool {number} not found in the tool table", letter)
        if length_wanted and not it.warned_no_table:
            it.note(f"tool {number}: no tool table given (--tool-table), tool lengths are 0")
            it.warned_no_table = True
        return Tool(number)
    return tool


def _usable(tool: Tool, letter: str) -> float:
    if any(tool.other):
        raise LineError(f"tool {tool.number} has X/Y/A/B/C/U/V/W offsets: only a length (Z) "
                        f"offset along the tool axis is supported", letter)
    return tool.length_mm


def select_tool(it, vals) -> None:
    """T: prepare a tool (it must be in the table when there is one)."""
    n = _tool_number(vals.pop("T"), "T")
    lookup(it, n, "T", False)
    it.selected_tool = n


def change_tool(it, code: str, vals) -> None:
    """M6 (the selected tool into the spindle; the spindle stops, as LinuxCNC's M6) / M61 Q
    (set the tool number, no change). With G43 in force (not G43.1/G43.2), the length
    follows the new tool (issue 11; LinuxCNC keeps the old offset until the next G43)."""
    if code == "M61":
        if "Q" not in vals:
            raise LineError("Q word missing with M61", "M")
        n = _tool_number(vals.pop("Q"), "Q")
        lookup(it, n, "Q", False)
    else:
        n = it.selected_tool
        it.spindle = "off"
    it.tool = n
    if it.tlo_mode == "G43":
        it.set_tool_length(_usable(lookup(it, n, "M"), "M"))


def length_offset(it, code: str, vals) -> None:
    """G43 [H] (the table length of tool H, default the tool in the spindle), G43.1 Z
    (dynamic, program units), G43.2 H (add tool H's length to the offset in force), G49."""
    if code == "G49":
        it.tlo_mode = "G49"
        it.set_tool_length(0.0)
        return
    if code == "G43.1":
        for letter in "XYAB":
            if letter in vals and float(vals[letter]) != 0.0:
                raise LineError(f"G43.1 {letter}: only a length (Z) offset along the tool "
                                f"axis is supported", letter)
            vals.pop(letter, None)
        z = float(vals.pop("Z", 0.0)) * it.unit
        it.tlo_mode = code
        it.set_tool_length(z)
        return
    if "H" in vals:
        h = _tool_number(vals.pop("H"), "H")
    elif code == "G43.2":
        raise LineError("H word missing with G43.2", "G")
    else:
        h = it.tool
    length = _usable(lookup(it, h, "H"), "H")
    if code == "G43.2":
        it.tlo_mode = "G43.2"
        it.set_tool_length(it.tool_length + length)
    else:
        it.tlo_mode = "G43"
        it.set_tool_length(length)


def g10_tool(it, vals, l_word: int) -> None:
    """G10 L1 P Z R (table entry: length, radius), L10 / L11 P Z (the length such that the
    current point has Z in the current system / in G59.3). The offset in force does not
    change until the next G43 (LinuxCNC)."""
    if "P" not in vals:
        raise LineError(f"P word missing with G10 L{l_word} (tool number)", "G")
    n = _tool_number(vals.pop("P"), "P")
    if n == 0:
        raise LineError("G10 L1/L10/L11 P0: tool 0 is no tool", "P")
    if it.tools is None:
        it.tools = {}
    old = it.tools.get(n, Tool(n))
    for letter in "XYAB":
        if letter in vals:
            if float(vals.pop(letter)) != 0.0:
                raise LineError(f"G10 L{l_word} {letter}: only a length (Z) offset along the "
                                f"tool axis is supported", letter)
    length, diameter = old.length_mm, old.diameter_mm
    if "Z" in vals:
        z = float(vals.pop("Z")) * it.unit
        if l_word == 1:
            length = z
        else:
            length = _touch_off_length(it, z, l_word)
    if "R" in vals:
        diameter = 2.0 * float(vals.pop("R")) * it.unit
    vals.pop("Q", None)   # orientation (lathe tools): recorded nowhere
    vals.pop("I", None)
    vals.pop("J", None)
    it.tools[n] = Tool(n, old.pocket, length, diameter, old.other, old.comment)


def _touch_off_length(it, z_mm: float, l_word: int) -> float:
    """L10/L11: the length L such that the current controlled point, with L, has program
    Z = z (L10: in the current system; L11: in G59.3), along the current tool axis."""
    from .offsets import cs_base

    n = it.n
    if abs(n[2]) < 1e-6:
        raise LineError(f"G10 L{l_word}: the tool axis is horizontal, no length gives this Z",
                        "Z")
    c = it.controlled()
    if l_word == 10:
        origin_z = it.g5x[2] + it.g92[2]
    else:
        origin_z = it.params.get(cs_base(9) + 2)
    return (z_mm + origin_z - c[2]) / n[2]
