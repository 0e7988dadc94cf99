"""Numbers out of range: a word whose value is at least ``10**MAX_INTEGER_DIGITS``.

The grammar's ``NUMBER`` has no exponent, so a value is absurdly large exactly when its integer
part has more than :data:`MAX_INTEGER_DIGITS` digits (leading zeros aside); 400 nines would
read as ``inf`` and break the arithmetic downstream (a math domain error for an A word, a
division by zero for R or I, an overflow for a G4 P dwell). Such a word is a
:class:`~tiarapost.errors.ProgramError` at its line and column, "number out of range".

:func:`screen_piece` runs before a piece of program text is split into rows: one C-level
regex search per piece finds no run of digits long enough in a normal program; only the lines
with such a run are looked at word by word (the grammar's word terminal after LinuxCNC's
deletion of blanks, so digits in a comment do not count and ``X1 234 567 890`` does), and a
line with an out-of-range word is blanked (reported, not run).
"""
from __future__ import annotations

import re

from ..errors import ProgramError
from .syntax import delete_blanks, word_columns

#: a word's value must be below 10**9 (mm, mm/min, s, degrees alike: 1000 km, 31 years)
MAX_INTEGER_DIGITS = 9
_LONG_RUN = re.compile(r"[0-9](?:[ \t]*+[0-9]){%d,}" % MAX_INTEGER_DIGITS)
"""A run of that many digits, blanks between them allowed (LinuxCNC deletes blanks)."""
_MAYBE_LONG_RUN = re.compile(r"[0-9][0-9 \t]{%d,}" % MAX_INTEGER_DIGITS)
"""A superset of :data:`_LONG_RUN` that a piece is searched for (≈ 3× cheaper: ``re`` runs a
character class repeat fast, a repeated group slowly); its lines are then searched for the
real one."""


def integer_digits(number_text: str) -> int:
    """Significant digits before the decimal point of a ``NUMBER`` text (``"-007.5"`` → 1)."""
    head = number_text.lstrip("+-").split(".", 1)[0].lstrip("0")
    return len(head)


def screen_piece(piece: str, base: int, name: str) -> tuple[str, list[ProgramError]]:
    """``piece`` (lines joined by ``"\\n"``; its first line is ``base + 1``) with every line
    holding an out-of-range word blanked, and one error per such line."""
    if _MAYBE_LONG_RUN.search(piece) is None:
        return piece, []
    lines = piece.split("\n")
    errors = []
    for k, text in enumerate(lines):
        if _LONG_RUN.search(text) is None:
            continue
        bare, cols = delete_blanks(text)
        bad = [(letter, num, col if cols is None else cols[col - 1] + 1)
               for letter, num, col in word_columns(bare)
               if integer_digits(num) > MAX_INTEGER_DIGITS]
        if bad:
            letter, num, col = bad[0]
            errors.append(ProgramError(
                name, base + k + 1, col,
                f"number out of range: {letter} word with {integer_digits(num)} integer digits "
                f"(|value| must be below 1e{MAX_INTEGER_DIGITS})", text.rstrip("\r")))
            lines[k] = ""
    return ("\n".join(lines), errors) if errors else (piece, [])
