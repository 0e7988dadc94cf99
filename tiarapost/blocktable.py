"""A long program's blocks packed in numpy arrays: a read-only sequence of :class:`Block`.

``check`` and ``compile`` keep the whole program; as a tuple of :class:`Block` objects that is
≈ 670 B a block (670 MB for 1M blocks, more than the whole stage may take, issue 14). A
:class:`BlockTable` holds one array per field (poses as (N, 3) arrays, strings as codes into
a table of their values), ≈ 172 B a block, and makes a :class:`Block` on access — equal,
field for field, to the one parsed (floats are stored as the same doubles).
:func:`load_program_compact` parses a G-code file straight into one, a batch of blocks at a
time, so the parsed objects never exist all at once.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np

from .blocks import Block, Pose

PACK_BLOCKS = 1 << 16
"""Blocks parsed, then packed into the arrays, at a time (bounds the Block objects alive)."""
_FIELDS = [f.name for f in dataclasses.fields(Block)]
_POSES = ("start", "end")
_NUMERIC = {f.name: (np.int64 if f.type == "int" else np.float64)
            for f in dataclasses.fields(Block) if f.type in ("int", "float")}
_CODED = [n for n in _FIELDS if n not in _NUMERIC and n not in _POSES]
"""Fields of any other type (strings, ``None``): a small table of the values met, and codes."""


def _new(cls, fields: dict):
    """An instance of the frozen dataclass ``cls`` (no ``__post_init__``) with every field
    given: its ``__dict__`` filled at once (≈ 4× faster than ``cls(**fields)``, whose frozen
    ``__init__`` sets each field through ``object.__setattr__``; a table is made into Blocks
    once per pass of check and compile)."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


class BlockTable(Sequence):
    """The blocks of a program in arrays; ``table[i]`` is a :class:`Block`, ``table[i:j]`` a
    tuple of them. Build with :meth:`from_blocks`."""

    def __init__(self, cols: dict[str, np.ndarray], values: dict[str, list]):
        self._cols = cols
        self._values = values
        self._n = int(cols["index"].shape[0])

    @classmethod
    def from_blocks(cls, blocks: Iterable[Block], batch: int = PACK_BLOCKS) -> "BlockTable":
        """Pack ``blocks`` (any iterable, consumed once), ``batch`` at a time."""
        parts: dict[str, list] = {k: [] for k in (*_NUMERIC, *_CODED, *(
            f"{p}.{a}" for p in _POSES for a in ("G", "n")))}
        values = {k: [] for k in _CODED}
        lookup: dict[str, dict] = {k: {} for k in _CODED}
        buf: list[Block] = []

        def flush():
            for k, dt in _NUMERIC.items():
                col = np.array([getattr(b, k) for b in buf], dt)
                if dt is np.int64 and col.size and -2**31 <= col.min() and col.max() < 2**31:
                    col = col.astype(np.int32)       # indices, lines, tools: 4 B is plenty
                parts[k].append(col)
            for p in _POSES:
                poses = [getattr(b, p) for b in buf]
                parts[f"{p}.G"].append(np.array([q.G for q in poses], float).reshape(-1, 3))
                parts[f"{p}.n"].append(np.array([q.n for q in poses], float).reshape(-1, 3))
            for k in _CODED:
                seen, vals = lookup[k], values[k]
                codes = np.empty(len(buf), np.int32)   # stored as uint16 (below)
                for j, b in enumerate(buf):
                    v = getattr(b, k)
                    c = seen.get(v)
                    if c is None:
                        c = seen[v] = len(vals)
                        vals.append(v)
                    codes[j] = c
                parts[k].append(codes.astype(np.uint16) if len(vals) <= 1 << 16 else codes)
            buf.clear()

        for b in blocks:
            buf.append(b)
            if len(buf) >= batch:
                flush()
        if buf:
            flush()
        cols = {}
        for k, p in parts.items():
            if p:
                cols[k] = np.concatenate(p)
            else:
                cols[k] = np.empty((0, 3) if "." in k else 0,
                                   _NUMERIC.get(k, np.float64 if "." in k else np.int32))
            p.clear()
        return cls(cols, values)

    def __len__(self) -> int:
        return self._n

    def column(self, name: str) -> np.ndarray:
        """One field of every block: a numeric field's array, ``"start.G"`` … ``"end.n"``
        (N, 3), or a coded field's values as an object array."""
        if name in self._values:
            return np.asarray(self._values[name], dtype=object)[self._cols[name]]
        return self._cols[name]

    def length_mm(self) -> np.ndarray:
        """Every block's tool-tip length (mm), as :attr:`Block.length_mm`."""
        d = self._cols["end.G"] - self._cols["start.G"]
        return np.sqrt(np.einsum("ij,ij->i", d, d))

    def _make(self, lo: int, hi: int) -> list[Block]:
        c = self._cols
        cols = {k: c[k][lo:hi].tolist() for k in _NUMERIC}
        for k in _CODED:
            vals = self._values[k]
            cols[k] = [vals[i] for i in c[k][lo:hi].tolist()]
        for p in _POSES:
            cols[p] = [_new(Pose, {"G": tuple(g), "n": tuple(n)})
                       for g, n in zip(c[f"{p}.G"][lo:hi].tolist(), c[f"{p}.n"][lo:hi].tolist())]
        names = list(cols)
        return [_new(Block, dict(zip(names, row))) for row in zip(*(cols[k] for k in names))]

    def __getitem__(self, i):
        if isinstance(i, slice):
            lo, hi, step = i.indices(self._n)
            if step != 1:
                return tuple(self[j] for j in range(lo, hi, step))
            return tuple(self._make(lo, hi)) if hi > lo else ()
        i = int(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError("block index out of range")
        return self._make(i, i + 1)[0]

    def __iter__(self):
        for lo in range(0, self._n, 4096):
            yield from self._make(lo, min(lo + 4096, self._n))


def columns(blocks, *names: str) -> list[np.ndarray]:
    """Fields of every block of ``blocks`` (a :class:`BlockTable`: its arrays, no Block
    made; any other sequence of Blocks: read from them), each an array: a numeric field,
    ``"start.G"`` … ``"end.n"`` (N, 3), ``"length_mm"``, or a string field (object array)."""
    if isinstance(blocks, BlockTable):
        return [blocks.length_mm() if k == "length_mm" else blocks.column(k) for k in names]
    out = []
    for k in names:
        if "." in k:
            p, a = k.split(".")
            out.append(np.array([getattr(getattr(b, p), a) for b in blocks],
                                float).reshape(-1, 3))
        elif k in _NUMERIC or k == "length_mm":
            out.append(np.array([getattr(b, k) for b in blocks], _NUMERIC.get(k, float)))
        else:
            out.append(np.array([getattr(b, k) for b in blocks], dtype=object))
    return out


def load_program_compact(path, settings=None):
    """:func:`tiarapost.gcode.load_program` with the blocks packed in a :class:`BlockTable`
    (``pack=BlockTable.from_blocks``: parsed and packed a batch at a time)."""
    from .gcode import load_program

    return load_program(path, settings, pack=BlockTable.from_blocks)
