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
        self._n = int(cols["index"].shape[0])
        self._values = values
        self._dtype = {k: c.dtype for k, c in cols.items()}     # as given; stored narrower
        self._cols = {k: _narrow(c) for k, c in cols.items() if not k.startswith("start.")}
        # a block starts where the one before it ends, but for a few: those are stored alone
        G, n = cols["start.G"], cols["start.n"]
        eG, en = self._cols["end.G"], self._cols["end.n"]
        same = np.zeros(self._n, bool)
        if self._n > 1:
            same[1:] = (float_bits(G[1:]) == float_bits(eG[:-1])).all(1) & \
                (float_bits(n[1:]) == float_bits(en[:-1])).all(1)
        self._own_start = np.nonzero(~same)[0]
        self._start = {"start.G": G[self._own_start].copy(), "start.n": n[self._own_start].copy()}

    def nbytes(self) -> int:
        """Bytes of the arrays (the program's share of a stage's memory)."""
        return int(sum(c.nbytes for c in self._cols.values()) + self._own_start.nbytes
                   + sum(c.nbytes for c in self._start.values()))

    def _starts(self, name: str, lo: int, hi: int) -> np.ndarray:
        """``"start.G"`` or ``"start.n"`` of blocks ``lo`` … ``hi − 1`` (hi > lo), (hi − lo, 3)."""
        end = self._cols["end." + name[-1]]
        out = np.empty((hi - lo, 3))
        out[1:] = end[lo:hi - 1]
        if lo > 0:
            out[0] = end[lo - 1]
        a, b = np.searchsorted(self._own_start, [lo, hi])
        out[self._own_start[a:b] - lo] = self._start[name][a:b]
        return out

    def _numeric(self, name: str, lo: int, hi: int) -> np.ndarray:
        if name.startswith("start."):
            return self._starts(name, lo, hi) if hi > lo else np.empty((0, 3))
        c = self._cols[name][lo:hi]
        return c.astype(self._dtype[name]) if c.dtype != self._dtype[name] else c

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
        """One field of every block: a numeric field's array (float64; int32 or int64),
        ``"start.G"`` … ``"end.n"`` (N, 3), or a coded field's values as an object array.
        A field stored narrower (losslessly: float32, int8/16, the start poses that are the
        previous block's end) is a new array; read it once per pass, not block by block.
        ``"end.G"`` and ``"end.n"`` are never narrowed: they are views of the table's own
        arrays (the deviation meter reads them in place)."""
        if name in self._values:
            return np.asarray(self._values[name], dtype=object)[self._cols[name]]
        return self._numeric(name, 0, self._n)

    def column_slice(self, name: str, lo: int, hi: int) -> np.ndarray:
        """A numeric column (or ``"start.G"`` …) of blocks ``lo`` … ``hi − 1``, as the table
        stores it (its narrow integer type), with no :class:`Block` made."""
        return self._numeric(name, lo, hi)

    def codes(self, name: str) -> tuple[np.ndarray, list]:
        """A string field as (codes (N,), the values they index): no object per block."""
        return self._cols[name], self._values[name]

    def length_mm(self) -> np.ndarray:
        """Every block's tool-tip length (mm), as :attr:`Block.length_mm`."""
        d = self._cols["end.G"] - self._numeric("start.G", 0, self._n)
        return np.sqrt(np.einsum("ij,ij->i", d, d))

    def _make(self, lo: int, hi: int) -> list[Block]:
        c = self._cols
        cols = {k: c[k][lo:hi].tolist() for k in _NUMERIC}   # narrowed: the same values
        for k in _CODED:
            vals = self._values[k]
            cols[k] = [vals[i] for i in c[k][lo:hi].tolist()]
        for p in _POSES:
            G, n = (self._numeric(f"{p}.{a}", lo, hi).tolist() for a in ("G", "n"))
            cols[p] = [_new(Pose, {"G": tuple(g), "n": tuple(q)}) for g, q in zip(G, n)]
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


def float_bits(a: np.ndarray) -> np.ndarray:
    """The bit patterns of ``a`` as float64 (equal bits: the same double, −0.0 and NaN too)."""
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def _narrow(col: np.ndarray) -> np.ndarray:
    """``col`` in the narrowest dtype that holds every value exactly: float32 for a float
    column whose values all are float32 values (feeds, dwells, rpm, offsets: ≈ 4 B a block
    each), int8/int16 for small integers, uint8 codes; ``col`` itself otherwise."""
    if col.dtype == np.float64 and col.ndim == 1:
        c32 = col.astype(np.float32)
        with np.errstate(invalid="ignore", over="ignore"):
            if np.array_equal(float_bits(c32.astype(np.float64)), float_bits(col)):
                return c32
        return col
    if col.dtype.kind in "iu" and col.size:
        lo, hi = int(col.min()), int(col.max())
        for dt in (np.uint8, np.int8, np.int16, np.uint16, np.int32):
            if np.iinfo(dt).min <= lo and hi <= np.iinfo(dt).max:
                return col.astype(dt) if np.dtype(dt).itemsize < col.dtype.itemsize else col
    return col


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
    import gc

    from .gcode import load_program

    program = load_program(path, settings, pack=BlockTable.from_blocks)
    # the parser leaves reference cycles, grown with the program and collected only by a
    # full collection (the parse runs with the collector paused): ≈ 25 MB at 100k blocks
    # that a check would otherwise carry. With the blocks in arrays there are few objects
    # to traverse: cheap.
    gc.collect()
    return program
