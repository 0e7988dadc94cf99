"""Programs: stream a G-code file line by line into blocks, collect every error."""
from __future__ import annotations

import codecs
import gc
import hashlib
import os
from collections import deque
from contextlib import contextmanager
from itertools import islice
from operator import methodcaller
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

from ..blocks import Block
from ..errors import ProgramError, ProgramErrors, UnreadableProgram, UsageError
from . import expand
from .codes import LineError
from .interpreter import Interpreter
from .ngc import MAX_ERRORS, Executor, ProgramEnd
from .numbers import screen_piece
from .settings import GcodeSettings
from .syntax import WRAPPER, g1_row_regex, row_regex

READ_CHUNK_BYTES = 1 << 20
LINES_PER_PIECE = 64
"""Lines that :func:`iter_blocks` joins into one piece for the row regex: few, because a
piece's blocks are held until it is done and, while the collector runs (streaming), blocks
held across young collections are traversed again as they age (measured: 4096 lines a
piece ≈ 1.5× slower than 64, 32 no faster)."""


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


G1_ROWS_SHARE = 20
"""A piece goes through ``ROW_G1_RE`` when it has "G1" more than once in this many lines (a
cheap count: either regex is sound, this only picks the faster)."""
_NOT_FAST_TEXT = "\n"
"""``other`` of a row that is a fast row only in the G1 motion mode (no line contains it)."""
_NOT_FAST = ("",) * 7 + (_NOT_FAST_TEXT,)


def _blocks_of_texts(texts: Iterable[str], settings: GcodeSettings | None, name: str,
                     path=None, sink=None) -> Iterator[Block]:
    """The blocks of a program given as consecutive pieces of text, each a run of whole lines
    joined by ``"\n"`` (no newline at its end). See :func:`iter_blocks`.

    Per piece, ``ROW_RE.findall`` (syntax.row_regex) splits *all* its lines in one C-level
    call (``ROW_G1_RE``, syntax.g1_row_regex, when the piece has lines that start with G1:
    two row lists, in one of which those lines are fast rows, used while the motion mode is
    G1); :meth:`Interpreter.fast_rows` runs the fast rows, the others go line by line
    through :meth:`tiarapost.gcode.ngc.Executor.top_line` (parameters, expressions, O-words;
    while an O-word block is being collected, every line goes there)."""
    settings = settings if settings is not None else GcodeSettings()
    interp = Interpreter(settings)
    errors: list[ProgramError] = []
    ngc = Executor(interp, settings, name, errors, path, sink)
    findall = row_regex().findall
    g1_findall = g1_row_regex().findall
    fast_rows = interp.fast_rows
    top_line = ngc.top_line
    pending = None
    wrappers = 0
    base = 0                      # line number of the line before the piece
    done = False
    source = iter(texts)
    ahead: deque[str] = deque()   # pieces read ahead for a forward call (flow.py)
    running = ["", 0]             # the piece being run and the line number before it
    if path is None:
        def lines_ahead():
            """The program's (number, text) lines after the one running: the rest of its
            piece, then the pieces read ahead, then more of ``source`` (kept in ``ahead``,
            to be run in their turn) — for a forward call's search."""
            first = ngc.top_lineno + 1
            yield from enumerate(running[0].split("\n")[first - running[1] - 1:], first)
            first = running[1] + running[0].count("\n") + 2
            k = 0
            while True:
                if k == len(ahead):
                    more = next(source, None)
                    if more is None:
                        return
                    ahead.append(more)
                lines = ahead[k].split("\n")
                yield from enumerate(lines, first)
                first += len(lines)
                k += 1

        ngc.lines_ahead = lines_ahead
    while True:
        if ahead:
            piece = ahead.popleft()
        else:
            piece = next(source, None)
            if piece is None:
                break
        piece, bad = screen_piece(piece, base, name)
        if bad:
            errors.extend(bad)
            if len(errors) >= MAX_ERRORS:
                break
        g1_rows = None            # rows with "G1" rows fast, for the G1 motion mode
        if (piece.count("G1") + piece.count("g1")) * G1_ROWS_SHARE <= piece.count("\n"):
            rows = findall(piece)
        else:
            rows9 = g1_findall(piece)
            g1_rows = [r[:1] + r[2:] for r in rows9]
            rows = [r if not g else _NOT_FAST for r, (_, g, *_) in zip(g1_rows, rows9)]
        n_rows = len(rows)
        running[0], running[1] = piece, base
        out = [pending] if pending is not None else []
        lines = None              # piece.split("\n"), made when needed
        i = 0
        try:
            while i < n_rows:
                cur = rows
                if ngc.collector is None:
                    if g1_rows is not None and interp.motion == "G1":
                        cur = g1_rows
                    try:
                        i = fast_rows(cur, i, base, out)
                    except LineError as exc:
                        if lines is None:
                            lines = piece.split("\n")
                        i = exc.row + 1
                        if cur is g1_rows and rows[i - 1] is _NOT_FAST:
                            top_line(lines[i - 1].rstrip("\r\n"), base + i, out)  # G's caret
                        else:
                            ngc.report(name, base + i, lines[i - 1].rstrip("\r\n"), exc)
                        continue
                    if i >= n_rows:
                        break
                text = cur[i][-1]
                if not text or text is _NOT_FAST_TEXT:   # a fast row in another state, ...
                    if lines is None:
                        lines = piece.split("\n")
                    text = lines[i]
                text = text.rstrip("\r\n")
                i += 1
                if not text:
                    continue
                if top_line(text, base + i, out) is WRAPPER:
                    wrappers += 1
                    if wrappers == 2:
                        done = True
                        break
        except ProgramEnd:
            done = True
        base += n_rows
        pending = out.pop() if out else None
        yield from out
        if done:
            break
    if not done:
        ngc.finish()
        for blk in expand.end_of_program(interp):   # waiting cutter-compensated moves
            if pending is not None:
                yield pending
            pending = blk
    if pending is not None:
        yield pending
    if errors:
        raise ProgramErrors(sorted(errors, key=lambda e: (e.line, e.column))[:MAX_ERRORS])


#: the UTF-8 byte-order mark some editors put first; dropped (files and text alike)
BOM = "\ufeff"

_strip_eol = methodcaller("rstrip", "\r\n")


def _joined(lines: Iterable[str], batch: int = LINES_PER_PIECE) -> Iterator[str]:
    """Pieces of ``batch`` lines (line ends stripped) joined by newlines."""
    it = iter(lines)
    while True:
        chunk = list(islice(it, batch))
        if not chunk:
            return
        yield "\n".join(map(_strip_eol, chunk))


def iter_blocks(lines: Iterable[str], settings: GcodeSettings | None = None,
                name: str = "<program>", *, path=None, sink=None) -> Iterator[Block]:
    """Stream the blocks of a G-code program given as lines (a file object, a list, ...).

    Memory does not grow with the program: lines are taken ``LINES_PER_PIECE`` at a time,
    with one block of look-ahead (a stop code M0/M1/M2/M30 marks the last block before it,
    ``Block.stop``). A line's trailing ``\r``/``\n`` are dropped (an element with a newline
    inside counts as several lines). Lines after M2, M30 or a closing ``%`` are not
    interpreted (LinuxCNC). After the last block, raises :class:`ProgramErrors` with every
    error found (syntax errors of every line; the interpreter skips a line it cannot execute
    and goes on). Consumers must not act on the blocks before the iterator is exhausted.

    ``path``: the program's file, if it is one (subroutines defined further on in it, and
    ``name.ngc`` files beside it, are found for ``o<name> call``). ``sink(file, line, kind,
    text)`` receives the messages — (DEBUG,…) (PRINT,…) (MSG,…) and the interpreter's notes
    (kind ``"note"``); default :func:`tiarapost.gcode.ngc.stderr_sink`.
    """
    return _blocks_of_texts(_joined(lines), settings, name, path, sink)


def _pieces(text: str, size: int = READ_CHUNK_BYTES) -> Iterator[str]:
    """``text`` cut at newlines into pieces of about ``size`` characters (newlines dropped)."""
    i, n = 0, len(text)
    while i < n:
        j = text.find("\n", i + size)
        if j < 0:
            yield text[i:]
            return
        yield text[i:j]
        i = j + 1


def _read_pieces(path: Path, digest) -> Iterator[str]:
    """A file as pieces of whole lines (undecodable bytes become U+FFFD, then a syntax error;
    a leading UTF-8 byte-order mark is dropped, columns count from the character after it)."""
    decoder = codecs.getincrementaldecoder("utf-8-sig")(errors="replace")
    rest = ""
    with open(path, "rb") as fh:
        while True:
            chunk = fh.read(READ_CHUNK_BYTES)
            final = not chunk
            digest.update(chunk)
            text = rest + decoder.decode(chunk, final=final)
            k = text.rfind("\n")
            if k >= 0:
                yield text[:k]
                rest = text[k + 1:]
            else:
                rest = text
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
    Re-enabling would leave the million new objects in the youngest generation, and the next
    allocation would traverse them all (≈ 3 µs a block); when nothing else is frozen,
    ``gc.freeze()`` + ``gc.unfreeze()`` first moves them to the oldest generation instead
    (two list splices, no traversal), as if they had survived the collections they skipped.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if gc.get_freeze_count() == 0:
            gc.freeze()
            gc.unfreeze()
        if was_enabled:
            gc.enable()


def _is_path(obj) -> bool:
    if isinstance(obj, os.PathLike):
        return True
    return isinstance(obj, str) and "\n" not in obj and os.path.isfile(obj)


def parse_program(path_or_text, settings: GcodeSettings | None = None, *,
                  name: str | None = None, sink=None, pack=tuple) -> Program:
    """Parse and interpret a whole G-code program (a path, or the program text itself).

    A ``str`` is read as a file name when it has no newline and names an existing file;
    otherwise it is the program text. Raises :class:`ProgramErrors`. ``sink``: see
    :func:`iter_blocks`. ``pack`` makes the program's block sequence from the stream of
    blocks, consumed once as they are parsed (default ``tuple``;
    :meth:`tiarapost.blocktable.BlockTable.from_blocks` packs them in arrays a batch at a
    time, so the parsed ``Block`` objects never exist all at once).
    """
    digest = hashlib.sha256()
    if _is_path(path_or_text):
        path = Path(path_or_text)
        shown = name or str(path_or_text)
        try:
            with _gc_paused():
                blocks = pack(_blocks_of_texts(_read_pieces(path, digest), settings, shown,
                                               path, sink))
        except OSError as exc:
            raise ProgramErrors([UnreadableProgram(shown, 0, 0, f"cannot read: {exc.strerror or exc}")]) from None
    else:
        text = str(path_or_text)
        shown = name or "<program>"
        digest.update(text.encode("utf-8", errors="replace"))
        text = text.removeprefix(BOM)
        with _gc_paused():
            blocks = pack(_blocks_of_texts(_pieces(text), settings, shown, None, sink))
    return Program(blocks, shown, digest.hexdigest())


def load_program(path, settings: GcodeSettings | None = None, *, pack=tuple) -> Program:
    """A program file by its extension: ``.csv`` → thesis block CSV, anything else → G-code.

    ``pack``: what the blocks are collected into (see :func:`parse_program`; a thesis CSV is
    small: read whole, then packed)."""
    if os.path.isdir(path):
        raise UsageError(f"{path}: is a directory, not a part program")
    if str(path).lower().endswith(".csv"):
        from .thesis_csv import read_thesis_csv

        prog = read_thesis_csv(path, settings)
        return prog if pack is tuple else Program(pack(prog.blocks), prog.name,
                                                  prog.source_sha256)
    if not os.path.isfile(path):
        raise ProgramErrors([UnreadableProgram(str(path), 0, 0, "cannot read: no such file")])
    return parse_program(Path(path), settings, name=str(path), pack=pack)
