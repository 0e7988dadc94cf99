"""The thesis' interpolator ("joint" mode, chapter 5): straight joint-space moves between block ends.

Per block (§5.2.4): inverse kinematics at the start and end pose only, the common move time
``t_m = |ΔG| / F`` (eq 5.7), per-axis displacement (eq 5.8), and one set of S-curve time
parameters for all six slides from the largest velocity change (eqs 5.17–5.24). Exact-stop blocks
(G61) are the single moves of §5.3; consecutive blended blocks (G64) follow §5.4 with its
convergence loop (eqs 5.25–5.28). Rules where the thesis is silent are in docs/interpolation.md.

Blocks are read, converted by IK and planned in batches of :data:`BATCH_BLOCKS`: IK is one
vectorised call a batch, :mod:`.joint_plan` plans the chain of the batch's blocks in one call of
its C kernel, and :mod:`.timeline` integrates and samples them (docs/native.md).
"""
from __future__ import annotations

import threading
from itertools import chain, islice
from typing import Iterable, Iterator

import numpy as np

from ..blocks import Block
from ..blocktable import BlockTable
from ..errors import NumericalError, ProgramError
from ..samples import SampleChunk
from ._tol import ZERO_LENGTH_MM     # a pure reorientation's t_m comes from the slides
from .base import BlockTimings, IKFunction, InterpLimits, InterpSummary
from .joint_plan import BlockArrays, plan_blocks
from .scurve import PHASES_PER_BLOCK, block_phases
from .timeline import Timeline

#: default samples per emitted chunk (1.2 s at 0.3 ms; its 1 MB buffer stays in cache)
CHUNK_SAMPLES = 4096
#: blocks read, converted by inverse kinematics (one vectorised call) and planned together;
#: the first batch is smaller (the first samples come soon) and the size doubles up to this
BATCH_BLOCKS = 32768
FIRST_BATCH_BLOCKS = 4096
_chain = chain.from_iterable


class JointInterpolator:
    """Thesis-mode interpolator (implements :class:`~tiarapost.interp.Interpolator`).

    Parameters
    ----------
    ik : callable
        ``ik(G (N,3), n (N,3)) -> (N,6)`` slide displacements from home, mm.
    limits : InterpLimits
    chunk_samples : int
        Maximum samples per yielded :class:`SampleChunk`.
    thesis_short_moves : bool
        False (default): a block whose feed would break ``v_peak`` or need ``t_a > t_m`` has its
        move time stretched (the feed lowered) so every slide stays within ``J``, ``a``, ``v``.
        True: the thesis verbatim, short-move rules 5.22–5.24 and no velocity check (limits can be
        exceeded; used to reproduce the thesis).
    """

    mode = "joint"

    def __init__(self, ik: IKFunction, limits: InterpLimits, chunk_samples: int = CHUNK_SAMPLES,
                 thesis_short_moves: bool = False):
        if int(chunk_samples) < 1:
            raise ValueError("chunk_samples must be ≥ 1")
        self.ik = ik
        self.limits = limits
        self.chunk_samples = int(chunk_samples)
        self.thesis_short_moves = bool(thesis_short_moves)
        self.summary: InterpSummary | None = None
        #: chunk buffers the timelines of this interpolator reuse once released, by one run at
        #: a time (a run that finds another one going has its own)
        self._spare: list[np.ndarray] = []
        self._spare_lock = threading.Lock()

    # ------------------------------------------------------------------ public
    def generate(self, blocks: Iterable[Block]) -> Iterator[SampleChunk]:
        """Yield the program's samples in chunks; sets :attr:`summary` when exhausted."""
        self.summary = None
        if not self._spare_lock.acquire(blocking=False):
            yield from self._generate(blocks, [])
            return
        try:
            yield from self._generate(blocks, self._spare)
        finally:
            self._spare_lock.release()

    def _generate(self, blocks: Iterable[Block], spare: list) -> Iterator[SampleChunk]:
        lim = self.limits
        rec = _Recorder()
        tl = None
        t, p, v = 0.0, None, np.zeros(6)
        peaks = np.zeros((3, 6))                                # |j|, |a|, |v| per axis
        last = None                             # (index, line, IK end) of the last block
        held = None                                             # block whose successor is unread
        for batch in self._batches(blocks, rec):
            last = batch.last_block()
            if held is not None:
                batch = _Batch.concat(held, batch)
            if tl is None:
                tl = Timeline(lim.sample_period_s, self.chunk_samples, batch.G0[0],
                              batch.n_unit0[0], spare)
                p = batch.lam_start[0].copy()
            # a block blends into the next if it may and the next one is a motion block
            n_plan = len(batch) - 1
            plan_now, held = batch.take(slice(0, n_plan)), batch.take(slice(n_plan, None))
            plan_now.blend_out = plan_now.blendable & batch.motion[1:]
            t, p, v = self._plan(plan_now, t, p, v, tl, rec, peaks)
            yield from tl.chunks()
        if held is not None:
            held.blend_out = np.zeros(1, bool)
            t, p, v = self._plan(held, t, p, v, tl, rec, peaks)
        elif rec.first_null is not None:        # only null blocks: one sample at rest
            G0, n0, p, last = rec.first_null
            tl = Timeline(lim.sample_period_s, self.chunk_samples, G0, n0, spare)
        if tl is None:
            self.summary = rec.summary(self.mode, 0, 0.0, peaks, 0.0, lim)
            return
        # hold the final state from the end of motion on (the last sample may fall after it)
        durs = np.zeros((1, PHASES_PER_BLOCK))
        durs[0, 0] = lim.sample_period_s
        tl.add(np.array([t]), durs, np.zeros((1, PHASES_PER_BLOCK, 6)), p[None], v[None],
               np.array([[last[0]], [last[1]]]), np.zeros((4, 1)), np.zeros((1, 6)),
               np.ones(1, bool))
        tl.commit(t)
        yield from tl.chunks(final=True)
        end_err = float(np.max(np.abs(p - last[2])))
        self.summary = rec.summary(self.mode, tl.samples_emitted, t, peaks, end_err, lim)

    # ----------------------------------------------------------------- helpers
    def _plan(self, b: "_Batch", t: float, p, v, tl: Timeline, rec: "_Recorder", peaks):
        """Plan the blocks of ``b`` from the state ``(t, p, v)``, add them to the timeline and
        the record; return the state after them."""
        if not len(b):
            return t, p, v
        bad = b.motion & ~(np.isfinite(b.feed) & (b.feed > 0.0))
        if bad.any():
            blk = b.blocks[int(np.flatnonzero(bad)[0])]
            raise ProgramError("<program>", blk.line, blk.column,
                               f"{blk.kind} block {blk.index} has feed {blk.feed_mm_s!r} mm/s; "
                               f"it must be positive")
        length = np.where(b.dG >= ZERO_LENGTH_MM, b.dG,
                          np.abs(b.lam_end - b.lam_start).max(axis=1))
        t_m0 = np.divide(length, b.feed, out=np.zeros(len(b)), where=b.motion)  # eq 5.7, reo.
        arrays = BlockArrays(np.ascontiguousarray(b.lam_start.T),
                             np.ascontiguousarray(b.lam_end.T), t_m0, b.motion, b.blend_out,
                             b.index, b.line)
        pl = plan_blocks(arrays, p, v, self.limits, self.thesis_short_moves)
        stop = ~b.blend_out
        durs, jerk = block_phases(pl.v0, pl.v_c, pl.t_s, pl.t_l, pl.t_c, stop)
        dwell = ~b.motion
        if dwell.any():
            durs[dwell] = 0.0
            durs[dwell, 0] = np.maximum(b.dwell_s[dwell], 0.0)
        # clock: each block starts where the previous one ended (a sequential sum, as block by
        # block)
        dur = durs.sum(axis=1)
        t_all = np.cumsum(np.concatenate([[t], dur]))
        t0 = t_all[:-1]
        times = np.stack([pl.t_s, pl.t_l, pl.t_c, pl.t_m])
        moves = b.motion & (pl.t_m > 0.0)
        d_pose = np.where(moves[:, None], np.concatenate([b.G1 - b.G0, b.n1 - b.n0], axis=1),
                          0.0)
        tl.add(t0, durs, jerk, pl.p0, pl.v0, np.stack([b.index, b.line]), times, d_pose, stop)
        rec.add(b, t0, times, pl.iterations)
        # exact peaks (monotone S transitions, eqs 5.10, 5.11) of the motion blocks
        m = b.motion
        if m.all():
            v0, v_c, jm, ramp, stop_m = pl.v0, pl.v_c, jerk, pl.t_s + pl.t_l, stop
        elif m.any():
            v0, v_c, jm, ramp, stop_m = pl.v0[m], pl.v_c[m], jerk[m], pl.t_s[m] + pl.t_l[m], \
                stop[m]
        if m.any():
            abs_v_c = np.abs(v_c)
            dv = np.abs(v_c - v0)
            dv = np.where(stop_m[:, None], np.maximum(dv, abs_v_c), dv)
            np.maximum(peaks[0], np.abs(jm).max(axis=(0, 1)), out=peaks[0])
            up = ramp > 0.0
            if up.all():
                np.maximum(peaks[1], (dv / ramp[:, None]).max(axis=0), out=peaks[1])
            elif up.any():
                np.maximum(peaks[1], (dv[up] / ramp[up, None]).max(axis=0), out=peaks[1])
            np.maximum(peaks[2], np.maximum(np.abs(v0), abs_v_c).max(axis=0), out=peaks[2])
        return float(t_all[-1]), pl.p_end, pl.v_end

    def _batches(self, blocks: Iterable[Block], rec: "_Recorder") -> Iterator["_Batch"]:
        """Batches of blocks with IK at their start and end pose, one vectorised call each.

        Null blocks (a motion block that moves neither the tool tip nor any slide) are recorded
        and dropped here, so the planner sees only blocks that take time.
        """
        for batch, G, nn, meta in _read_batches(blocks):
            n = len(batch)
            n_unit = nn / np.linalg.norm(nn, axis=1, keepdims=True)
            lam = np.asarray(self.ik(G, n_unit), dtype=float)
            if lam.shape != (2 * n, 6):
                raise NumericalError(f"inverse kinematics returned shape {lam.shape}, "
                                     f"expected {(2 * n, 6)}")
            if not np.all(np.isfinite(lam)):
                bad = batch[int(np.flatnonzero(~np.isfinite(lam).all(axis=1))[0]) % n]
                raise NumericalError(f"inverse kinematics is not finite for block {bad.index} "
                                     f"(line {bad.line})")
            dG_vec = G[n:] - G[:n]
            dG = np.sqrt(np.einsum("ij,ij->i", dG_vec, dG_vec))
            motion = meta[:, 4] > 0.0
            null = motion & (np.abs(lam[n:] - lam[:n]).max(axis=1) < ZERO_LENGTH_MM) \
                & (dG < ZERO_LENGTH_MM)
            if null.any():
                rec.add_null(meta[null, 0], meta[null, 1], meta[null, 2])
                if rec.first_null is None:
                    i = int(np.flatnonzero(null)[0])
                    rec.first_null = (G[i], n_unit[i], lam[i].copy(),
                                      (int(meta[i, 0]), int(meta[i, 1]), lam[n + i]))
                keep = np.flatnonzero(~null)
                if not len(keep):
                    continue
                batch = batch.take(keep) if isinstance(batch, _TableRows) else \
                    [batch[i] for i in keep.tolist()]
                end = n + keep
            else:                                   # no null block: slices, no copies
                keep, end = slice(0, n), slice(n, 2 * n)
            yield _Batch(blocks=batch,
                         index=meta[keep, 0].astype(np.int64), line=meta[keep, 1].astype(np.int64),
                         feed=meta[keep, 2], dwell_s=meta[keep, 3], motion=motion[keep],
                         blendable=meta[keep, 5] > 0.0, G0=G[keep], G1=G[end],
                         n0=nn[keep], n1=nn[end], n_unit0=n_unit[keep], dG=dG[keep],
                         lam_start=lam[keep], lam_end=lam[end])


def _read_batches(blocks: Iterable[Block]):
    """The blocks a batch at a time (the first :data:`FIRST_BATCH_BLOCKS`, doubling up to
    :data:`BATCH_BLOCKS`): ``(blocks of the batch, G (2n, 3) and n (2n, 3) of their starts then
    their ends, meta (n, 6): index, line, feed, dwell, motion, blendable)``. A
    :class:`BlockTable` is read column slice by column slice (no :class:`Block` made: its
    blocks are :class:`_TableRows`); any other iterable block by block."""
    if isinstance(blocks, BlockTable):
        yield from _table_batches(blocks)
        return
    it = iter(blocks)
    size = FIRST_BATCH_BLOCKS
    while batch := list(islice(it, size)):
        size = min(2 * size, BATCH_BLOCKS)
        n = len(batch)
        # flat iterators into preallocated arrays (≈ 2× faster than np.array of tuples)
        starts, ends = [b.start for b in batch], [b.end for b in batch]
        G = np.fromiter(_chain([p.G for p in starts] + [p.G for p in ends]), float,
                        6 * n).reshape(2 * n, 3)
        nn = np.fromiter(_chain([p.n for p in starts] + [p.n for p in ends]), float,
                         6 * n).reshape(2 * n, 3)
        meta = np.fromiter(_chain([(b.index, b.line, b.feed_mm_s, b.dwell_s, b.kind != "dwell",
                                    b.blend == "blended" and b.stop is None)
                                   for b in batch]), float, 6 * n).reshape(n, 6)
        yield batch, G, nn, meta


def _table_batches(table: BlockTable):
    """:func:`_read_batches` of a :class:`BlockTable`: the same arrays from its columns."""
    kind, kinds = table.codes("kind")
    blend, blends = table.codes("blend")
    stop, stops = table.codes("stop")
    dwell = [c for c, v in enumerate(kinds) if v == "dwell"]
    blended = [c for c, v in enumerate(blends) if v == "blended"]
    no_stop = [c for c, v in enumerate(stops) if v is None]
    col = table.column_slice            # a column's slice (lo, hi), as the table stores it
    lo, size = 0, FIRST_BATCH_BLOCKS
    while lo < len(table):
        hi = min(lo + size, len(table))
        size = min(2 * size, BATCH_BLOCKS)
        n = hi - lo
        G = np.concatenate([col("start.G", lo, hi), col("end.G", lo, hi)])
        nn = np.concatenate([col("start.n", lo, hi), col("end.n", lo, hi)])
        meta = np.empty((n, 6))
        for j, name in enumerate(("index", "line", "feed_mm_s", "dwell_s")):
            meta[:, j] = col(name, lo, hi)
        meta[:, 4] = ~np.isin(kind[lo:hi], dwell)
        meta[:, 5] = np.isin(blend[lo:hi], blended) & np.isin(stop[lo:hi], no_stop)
        yield _TableRows(table, np.arange(lo, hi)), G, nn, meta
        lo = hi


class _TableRows:
    """Blocks of a :class:`BlockTable` by position, made (a :class:`Block`) only when one is
    read (an error message): a batch's ``blocks`` without a Block a block."""

    def __init__(self, table: BlockTable, pos: np.ndarray):
        self.table, self.pos = table, pos

    def __len__(self) -> int:
        return len(self.pos)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return _TableRows(self.table, self.pos[i])
        return self.table[int(self.pos[i])]

    def take(self, i: np.ndarray) -> "_TableRows":
        return _TableRows(self.table, self.pos[i])

    def __add__(self, other: "_TableRows") -> "_TableRows":
        return _TableRows(self.table, np.concatenate([self.pos, other.pos]))


class _Batch:
    """Blocks of a batch as arrays (null blocks removed); ``blend_out`` set once the next block
    is known."""

    _ARRAYS = ("index", "line", "feed", "dwell_s", "motion", "blendable", "G0", "G1", "n0",
               "n1", "n_unit0", "dG", "lam_start", "lam_end")

    def __init__(self, blocks: list, **arrays):
        self.blocks = blocks
        for k in self._ARRAYS:
            setattr(self, k, arrays[k])
        self.blend_out = arrays.get("blend_out")

    def __len__(self) -> int:
        return len(self.blocks)

    def last_block(self) -> tuple:
        return int(self.index[-1]), int(self.line[-1]), self.lam_end[-1]

    def take(self, sel: slice) -> "_Batch":
        return _Batch(self.blocks[sel], **{k: getattr(self, k)[sel] for k in self._ARRAYS})

    @classmethod
    def concat(cls, a: "_Batch", b: "_Batch") -> "_Batch":
        return cls(a.blocks + b.blocks, **{k: np.concatenate([getattr(a, k), getattr(b, k)])
                                           for k in cls._ARRAYS})


class _Recorder:
    """Collects :class:`BlockTimings` in a list of per-batch column arrays: 68 bytes a block
    (index, line, iterations as int32; seven float64 times and feeds), never copied while the
    program runs (no growing array to double); the columns are joined, one at a time, into the
    summary's arrays."""

    _FIELDS = ("index", "line", "t_start_s", "t_m_s", "t_s_s", "t_l_s", "t_c_s", "feed_mm_s",
               "feed_achieved_mm_s", "iterations")
    _INT = ("index", "line", "iterations")
    _INT32 = np.iinfo(np.int32)

    def __init__(self) -> None:
        self._cols: dict[str, list[np.ndarray]] = {f: [] for f in self._FIELDS}
        self._sorted = True             # block indices recorded in increasing order
        self._last_index = -np.inf
        #: the first null block: start G, unit n, IK and (index, line, IK of the end)
        self.first_null: tuple | None = None

    def _append(self, **cols) -> None:
        index = cols["index"]
        if not len(index):
            return
        if self._sorted and not (index[0] > self._last_index and np.all(index[1:] > index[:-1])):
            self._sorted = False
        self._last_index = max(self._last_index, float(index.max()))
        for f in self._FIELDS:
            x = cols[f]
            if f in self._INT:
                small = x.min() >= self._INT32.min and x.max() <= self._INT32.max
                x = np.asarray(x, np.int32 if small else np.int64)
            else:
                x = np.asarray(x, float)
            self._cols[f].append(x.copy() if x.base is not None else x)

    def add(self, b: _Batch, t0: np.ndarray, times: np.ndarray, iters: np.ndarray) -> None:
        """Planned blocks: start times, ``t_s, t_l, t_c, t_m`` (4, B) and loop iterations."""
        n = len(b)
        if b.motion.all():
            t_m = times[3]
            ach = np.divide(b.dG, t_m, out=np.zeros(n), where=t_m > 0)
            cols = dict(t_m_s=t_m, t_s_s=times[0], t_l_s=times[1], t_c_s=times[2],
                        feed_achieved_mm_s=ach, iterations=iters)
        else:
            m = b.motion
            cols = {f: np.zeros(n) for f in ("t_m_s", "t_s_s", "t_l_s", "t_c_s",
                                             "feed_achieved_mm_s")}
            cols["iterations"] = np.zeros(n, np.int64)
            for f, x in zip(("t_s_s", "t_l_s", "t_c_s", "t_m_s"), times):
                cols[f][m] = x[m]
            t_m = times[3, m]
            cols["feed_achieved_mm_s"][m] = np.divide(b.dG[m], t_m, out=np.zeros(len(t_m)),
                                                      where=t_m > 0)
            cols["iterations"][m] = iters[m]
        self._append(index=b.index, line=b.line, t_start_s=t0, feed_mm_s=b.feed, **cols)

    def add_null(self, index, line, feed) -> None:
        z = np.zeros(len(index))
        self._append(index=index, line=line, t_start_s=np.full(len(index), np.nan), t_m_s=z,
                     t_s_s=z, t_l_s=z, t_c_s=z, feed_mm_s=feed, feed_achieved_mm_s=z,
                     iterations=np.zeros(len(index), np.int64))

    def summary(self, mode, samples, duration, peaks, end_err, limits) -> InterpSummary:
        arrays, order = {}, None
        for f in self._FIELDS:          # one column at a time: its pieces freed as it is joined
            parts = self._cols[f]
            x = np.concatenate(parts) if parts else np.zeros(0)
            parts.clear()
            x = x.astype(np.int64 if f in self._INT else float, copy=False)
            if not self._sorted:
                if order is None:
                    order = np.argsort(x, kind="stable")         # (the index column: first)
                x = x[order]
            arrays[f] = x
        return InterpSummary(mode=mode, samples=int(samples), duration_s=float(duration),
                             peak_jerk_mm_s3=peaks[0].copy(), peak_accel_mm_s2=peaks[1].copy(),
                             peak_vel_mm_s=peaks[2].copy(), end_error_mm=end_err,
                             blocks=BlockTimings(**arrays), limits=limits)
