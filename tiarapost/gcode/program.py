"""Programs: stream a G-code file line by line into blocks, collect every error."""
from __future__ import annotations

import codecs
import gc
import hashlib
import os
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Iterable, Iterator

from ..blocks import Block
from ..errors import ProgramError, ProgramErrors
from .interpreter import FAST_LETTERS, Interpreter, LineError
from .settings import GcodeSettings
from .syntax import WRAPPER, LineSyntaxError, other_words, split_regexes, word_columns

MAX_ERRORS = 100
"""Stop reading a file after this many errors (they are all reported)."""
READ_CHUNK_BYTES = 1 << 20
PROGRAM_END = ("M2", "M30")


@dataclass(frozen=True)
class Program:
    """A parsed part program: its blocks, a name (the file) and the SHA-256 of its text."""

    blocks: tuple[Block, ...]
    name: str
    source_sha256: str

    @property
    def length_mm(self) -> float:
        """Total tool-tip path length, mm."""
        return float(sum(b.length_mm for b in self.blocks))


def _error(name: str, lineno: int, text: str, exc: Exception) -> ProgramError:
    if isinstance(exc, LineSyntaxError):
        return ProgramError(name, lineno, exc.column, exc.message, text)
    col = len(text) - len(text.lstrip()) + 1
    letter = getattr(exc, "letter", None)
    if letter is not None:
        try:
            hits = [c for (l, _, c) in word_columns(text) if l == letter]
        except Exception:  # noqa: BLE001 - the caret is a courtesy; never fail on it
            hits = []
        if hits:
            col = hits[min(getattr(exc, "nth", 0), len(hits) - 1)]
    return ProgramError(name, lineno, col, exc.message, text)


def iter_blocks(lines: Iterable[str], settings: GcodeSettings | None = None,
                name: str = "<program>") -> Iterator[Block]:
    """Stream the blocks of a G-code program, one source line at a time.

    Memory does not grow with the program: one line and one block of look-ahead are held
    (a stop code M0/M1/M2/M30 marks the last block before it, ``Block.stop``). Lines after M2,
    M30 or a closing ``%`` are not read (LinuxCNC). After the last block, raises
    :class:`ProgramErrors` with every error found (syntax errors of every line; the
    interpreter skips a line it cannot execute and goes on). Consumers must not act on the
    blocks before the iterator is exhausted.
    """
    settings = settings if settings is not None else GcodeSettings()
    interp = Interpreter(settings)
    execute = interp.execute
    fast, fast_letters = interp.fast, FAST_LETTERS
    split_re, ws_re = split_regexes()
    split, ws_full = split_re.split, ws_re.fullmatch
    errors: list[ProgramError] = []
    pending = None
    wrappers = 0
    lineno = 0
    for raw in lines:
        lineno += 1
        text = raw.rstrip("\r\n")
        if not text:
            continue
        try:
            up = text.upper()
            parts = split(up)
            c = text[0]
            column = 1 if c != " " and c != "\t" else len(text) - len(text.lstrip()) + 1
            if ws_full("".join(parts[::3])) is not None:
                # route 1 (the bulk): only words and blanks
                letters = parts[1::3]
                if not letters:
                    continue
                vals = dict(zip(letters, parts[2::3]))
                if len(vals) == len(letters) and vals.keys() <= fast_letters and \
                        (interp.motion == "G1" or interp.motion == "G0"):
                    blk = fast(vals, lineno, column)
                    if blk is not None:
                        if pending is not None:
                            yield pending
                        pending = blk
                    continue
                blocks, stop = execute(list(zip(letters, parts[2::3])), lineno, column)
            else:
                # routes 2 and 3: comments / block delete, else the LALR parser
                words = other_words(text, up)
                if words is None:
                    continue
                if words is WRAPPER:
                    wrappers += 1
                    if wrappers == 2:
                        break
                    continue
                if not words:
                    continue
                blocks, stop = execute(words, lineno, column)
        except (LineSyntaxError, LineError) as exc:
            errors.append(_error(name, lineno, text, exc))
            if len(errors) >= MAX_ERRORS:
                break
            continue
        if blocks:
            if pending is not None:
                yield pending
            if len(blocks) > 1:
                yield from blocks[:-1]
            pending = blocks[-1]
        if stop is not None:
            if pending is not None:
                pending = replace(pending, stop=stop)
            if stop in PROGRAM_END:
                break
    if pending is not None:
        yield pending
    if errors:
        raise ProgramErrors(errors)


def _read_lines(path: Path, digest) -> Iterator[str]:
    """Lines of a file read in chunks (undecodable bytes become U+FFFD, then a syntax error)."""
    decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
    rest = ""
    with open(path, "rb") as fh:
        while True:
            chunk = fh.read(READ_CHUNK_BYTES)
            final = not chunk
            digest.update(chunk)
            parts = (rest + decoder.decode(chunk, final=final)).split("\n")
            rest = parts.pop()
            yield from parts
            if final:
                break
    if rest:
        yield rest


@contextmanager
def _gc_paused():
    """Pause the cyclic garbage collector while a block list is built.

    Blocks, poses and their tuples form no reference cycles, but a growing list of a million
    of them makes every full collection traverse it: parse + interpret runs at ~2/3 speed with
    the collector on (measured in benchmarks/parse.py). The previous state is restored.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _is_path(obj) -> bool:
    if isinstance(obj, os.PathLike):
        return True
    return isinstance(obj, str) and "\n" not in obj and os.path.isfile(obj)


def parse_program(path_or_text, settings: GcodeSettings | None = None, *,
                  name: str | None = None) -> Program:
    """Parse and interpret a whole G-code program (a path, or the program text itself).

    A ``str`` is read as a file name when it has no newline and names an existing file;
    otherwise it is the program text. Raises :class:`ProgramErrors`.
    """
    digest = hashlib.sha256()
    if _is_path(path_or_text):
        path = Path(path_or_text)
        shown = name or str(path_or_text)
        try:
            with _gc_paused():
                blocks = tuple(iter_blocks(_read_lines(path, digest), settings, shown))
        except OSError as exc:
            raise ProgramErrors([ProgramError(shown, 0, 0, f"cannot read: {exc.strerror or exc}")]) from None
    else:
        text = str(path_or_text)
        shown = name or "<program>"
        digest.update(text.encode("utf-8", errors="replace"))
        with _gc_paused():
            blocks = tuple(iter_blocks(text.split("\n"), settings, shown))
    return Program(blocks, shown, digest.hexdigest())


def load_program(path, settings: GcodeSettings | None = None) -> Program:
    """A program file by its extension: ``.csv`` → thesis block CSV, anything else → G-code."""
    if str(path).lower().endswith(".csv"):
        from .thesis_csv import read_thesis_csv

        return read_thesis_csv(path, settings)
    if not os.path.isfile(path):
        raise ProgramErrors([ProgramError(str(path), 0, 0, "cannot read: no such file")])
    return parse_program(Path(path), settings, name=str(path))
