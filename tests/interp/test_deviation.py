"""FK path deviation of every sample (issue 12 item 4): the streaming meter against brute force,
a maximum between two /tool_pose samples, joint-mode Newton, unconverged samples."""
import numpy as np
import pytest
from cartesian_helpers import machine, polyline

from tiarapost import kinematics as kin
from tiarapost.interp._fk import FK_EXACT_MM, chord_estimate, leg_residual_mm
from tiarapost.interp.deviation import DeviationMeter, path_deviation
from tiarapost.samples import SampleChunk
from tiarapost.stream import schema as S

T = 0.0003
POSE_EVERY = int(round(S.PREVIEW_INTERVAL_NS / 300_000))    # /tool_pose grid: every 33rd


def _chunks(G, n, block, line, size=1000):
    """Chunks whose slides are the IK of the poses G, n (so FK(slides) = G exactly)."""
    q = kin.inverse(machine(), G, n).slides
    z = np.zeros_like(q)
    for i in range(0, len(G), size):
        s = slice(i, i + size)
        yield SampleChunk(k0=i, position=q[s], velocity=z[s], acceleration=z[s], jerk=z[s],
                          block=block[s].astype(np.int32), line=line[s].astype(np.int32),
                          G=G[s], n=n[s])


def _brute(blocks, chunks):
    """Reference: damped-Newton FK of every sample, distance to the nearest segment of the
    whole polyline."""
    P = np.concatenate([c.position for c in chunks])
    G0 = np.concatenate([c.G for c in chunks])
    n0 = np.concatenate([c.n for c in chunks])
    tip = kin.forward(machine(), P, G0, n0).G
    A = np.array([b.start.G for b in blocks])
    AB = np.array([b.end.G for b in blocks]) - A
    L2 = np.einsum("bi,bi->b", AB, AB)
    t = np.clip(np.einsum("nbi,bi->nb", tip[:, None] - A, AB) / np.where(L2 > 0, L2, 1), 0, 1)
    return np.linalg.norm(tip[:, None] - (A + t[..., None] * AB), axis=2).min(axis=1)


def _bump_program(k_peak=45 * POSE_EVERY + POSE_EVERY // 2, height=0.02, N=6000):
    """Two collinear 100 mm blocks along X; the samples follow them except for a smooth bump
    in Y of ``height`` mm centred on sample ``k_peak`` — half-way between two /tool_pose
    samples, where a 1-in-33 measurement cannot see it."""
    blocks = polyline([(-100, 0, 2064), (0, 0, 2064), (100, 0, 2064)], 100.0)
    x = np.linspace(-100, 100, N)
    k = np.arange(N)
    y = height * np.exp(-0.5 * ((k - k_peak) / 4.0) ** 2)
    G = np.c_[x, y, np.full(N, 2064.0)]
    n = np.tile([0.0, 0.0, 1.0], (N, 1))
    block = (x > 0).astype(int)
    return blocks, G, n, block, block + 1


def test_maximum_between_tool_pose_samples_is_found():
    blocks, G, n, block, line = _bump_program()
    chunks = list(_chunks(G, n, block, line))
    rep = path_deviation(machine(), chunks, blocks)
    ref = _brute(blocks, chunks)
    k = int(np.argmax(ref))
    assert k % POSE_EVERY == POSE_EVERY // 2                     # between two pose samples
    assert rep.max_mm == pytest.approx(ref[k], abs=1e-9) and rep.max_mm == pytest.approx(0.02)
    assert rep.at_sample == k and rep.at_block == block[k] and rep.at_line == line[k]
    assert rep.samples == len(G) and rep.newton_samples == 0 and rep.fk_unconverged == 0
    assert ref[::POSE_EVERY].max() < 0.01 * rep.max_mm          # what 1 in 33 would report
    per = rep.per_block_max
    assert per[block[k]] == pytest.approx(rep.max_mm) and per[1 - block[k]] < 1e-9


@pytest.mark.parametrize("size, N, k", [(1, 1200, 987), (7, 6000, 4321), (1000, 6000, 4321),
                                        (6000, 6000, 4321)])
def test_chunking_does_not_change_the_report(size, N, k):
    """(Single-sample chunks on a shorter program: ≈ 1 ms of fixed cost a chunk.)"""
    blocks, G, n, block, line = _bump_program(k_peak=k, N=N)
    rep = path_deviation(machine(), _chunks(G, n, block, line, size), blocks)
    assert rep.at_sample == k and rep.max_mm == pytest.approx(0.02)


def test_chunks_measured_together_keep_their_stream_indices():
    """Chunks are copied and measured a few at a time: a gap in the stream indices (k0 not
    where the last chunk ended) and a stride measure the samples they name."""
    blocks, G, n, block, line = _bump_program(k_peak=4321)
    chunks = list(_chunks(G, n, block, line, 500))
    shifted = [SampleChunk(c.k0 + (10_000 if c.k0 >= 2000 else 0), c.position, c.velocity,
                           c.acceleration, c.jerk, c.block, c.line, c.G, c.n) for c in chunks]
    rep = path_deviation(machine(), shifted, blocks)
    assert rep.at_sample == 4321 + 10_000 and rep.max_mm == pytest.approx(0.02)
    rep = path_deviation(machine(), chunks, blocks, stride=3)     # every 3rd of each chunk
    assert rep.at_sample == 4321 and rep.samples == 12 * len(range(0, 500, 3))


def test_report_to_dict_names_sample_block_line_time():
    blocks, G, n, block, line = _bump_program(k_peak=1000)
    d = path_deviation(machine(), _chunks(G, n, block, line), blocks).to_dict(T)
    assert d["sample"] == 1000 and d["block"] == 0 and d["line"] == 1
    assert d["time_s"] == pytest.approx(1000 * T) and d["samples_measured"] == 6000


def test_newton_from_a_pose_far_from_the_fk_solution():
    """Joint-mode-like samples: slides of one pose, commanded pose mm away. The vectorised
    Newton reaches the damped Newton's solution."""
    rng = np.random.default_rng(1)
    N = 500
    G = np.c_[rng.uniform(-150, 150, (N, 2)), rng.uniform(2000, 2150, N)]
    a = np.radians(rng.uniform(-8, 8, (N, 2)))
    n = np.c_[np.sin(a[:, 1]) * np.cos(a[:, 0]), -np.sin(a[:, 0]),
              np.cos(a[:, 0]) * np.cos(a[:, 1])]
    q = kin.inverse(machine(), G, n).slides
    G_cmd = G + rng.normal(0, 3.0, (N, 3))                       # mm off
    n_cmd = kin._unit(n + rng.normal(0, 0.02, (N, 3)))
    assert np.all(leg_residual_mm(machine(), q, G_cmd, n_cmd) > 1e-3)
    meter = DeviationMeter(machine(), polyline([(0, 0, 2064), (1, 0, 2064)], 10.0))
    tip, ok = meter._fk_tip(q, G_cmd, n_cmd)
    assert ok.all()
    np.testing.assert_allclose(tip, G, atol=1e-8)


@pytest.mark.parametrize("off_mm", [1e-4, 0.05, 2.0])
def test_chord_estimate_bound_holds_and_maxima_are_exact(off_mm):
    """The chord-Newton estimate of every sample is within its bound of the FK solution
    (quantisation-like, joint-mode-like offsets), and the meter's per-block maxima and overall
    maximum equal brute-force FK of every sample although only a few samples are solved
    exactly."""
    rng = np.random.default_rng(7)
    N = 3000
    s = np.linspace(0.0, 1.0, N)
    G = np.c_[-100 + 200 * s, 30 * np.sin(6 * s), 2064 + 40 * s]
    a = np.radians(8 * np.sin(3 * s))
    n = np.c_[np.sin(a), np.zeros(N), np.cos(a)]
    q = kin.inverse(machine(), G, n).slides
    G_cmd = G + off_mm * np.c_[np.sin(40 * s), np.cos(29 * s), np.sin(17 * s)]
    q = q + rng.uniform(-0.5, 0.5, q.shape) * min(off_mm, 1e-4)
    tip = kin.forward(machine(), q, G_cmd, n).G
    est, bound, _ = chord_estimate(machine(), q, G_cmd, n)
    err = np.linalg.norm(est.T - tip, axis=1)
    assert np.all(np.isfinite(bound)) and np.all(err <= bound)
    pts = np.c_[np.linspace(-100, 100, 41), np.zeros(41), np.full(41, 2064.0)]
    blocks = polyline(pts, 100.0)
    block = np.minimum((G_cmd[:, 0] + 100) // 5, 39).astype(int)
    rep = path_deviation(machine(), q, blocks, sample_block=block, commanded_G=G_cmd,
                         commanded_n=n)
    ref = _brute(blocks, [SampleChunk(0, q, q, q, q, block, block + 1, G_cmd, n)])
    # the reference measures against the whole polyline, the meter against the block's own
    # segment and its neighbours': equal here (the samples stay near their own block)
    per = np.array([ref[block == b].max() for b in range(40)])
    np.testing.assert_allclose(rep.per_block_max, per, rtol=0, atol=1e-9)
    assert rep.max_mm == pytest.approx(ref.max(), abs=1e-9) and rep.at_sample == np.argmax(ref)


def test_commanded_pose_residual_is_round_off_for_ik_slides():
    G = np.array([[10.0, -20.0, 2064.0], [150.0, 100.0, 2150.0]])
    n = kin._unit(np.array([[0.0, 0.0, 1.0], [0.1, -0.05, 1.0]]))
    q = kin.inverse(machine(), G, n).slides
    assert np.all(leg_residual_mm(machine(), q, G, n) < FK_EXACT_MM)
    q2 = q + np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0])
    r = leg_residual_mm(machine(), q2, G, n)
    assert np.all((r > 1e-3) & (r < 0.011))


def test_unconverged_samples_are_counted_not_fatal():
    blocks, G, n, block, line = _bump_program()
    chunks = list(_chunks(G, n, block, line))
    c = chunks[2]
    bad = c.position.copy()
    bad[5] = np.nan
    chunks[2] = SampleChunk(c.k0, bad, c.velocity, c.acceleration, c.jerk, c.block, c.line,
                            c.G, c.n)
    rep = path_deviation(machine(), chunks, blocks)
    assert rep.fk_unconverged == 1 and rep.max_mm == pytest.approx(0.02)


def test_no_blocks_or_samples():
    rep = path_deviation(machine(), [], [])
    assert rep.max_mm == 0.0 and rep.at_sample == -1 and rep.samples == 0


#: bytes a block the deviation meter may hold (issue 14: it lives for the whole compile)
METER_BYTES_PER_BLOCK = 88


def test_meter_memory_per_block_is_bounded():
    pts = np.c_[np.arange(2001.0) * 0.1 - 100.0, np.zeros(2001), np.full(2001, 2064.0)]
    meter = DeviationMeter(machine(), polyline(pts, 100.0))
    held = sum(v.nbytes for v in vars(meter).values() if isinstance(v, np.ndarray))
    assert held <= METER_BYTES_PER_BLOCK * meter.B
    assert meter.order is None                          # block indices increase: no permutation


# -- issue 14: segments derived per batch from the BlockTable, not copied per block ----------

def _mixed_blocks(seed=3, N=400):
    """Blocks with dwells (alone, in runs, first and last) and starts that are not the
    previous block's end (a jump, −0.0 for 0.0)."""
    from tiarapost.blocks import Block, Pose

    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-50, 50, (N + 1, 2)), np.full(N + 1, 2064.0)]
    pts[5] = pts[4]                                          # a zero-length block
    out = polyline(pts, 100.0)
    for i in (0, 1, N // 10, N // 10 + 1, N // 10 + 2, N // 2, N - 1):
        b = out[i]
        out[i] = Block(index=i, line=b.line, column=1, kind="dwell", start=b.start,
                       end=b.start, feed_mm_s=0.0, dwell_s=0.5)
    for i in (N // 20, N // 20 + 1, 3 * N // 8):               # starts elsewhere
        b = out[i]
        g = (b.start.G[0] + 1.0, b.start.G[1], b.start.G[2])
        out[i] = Block(index=i, line=b.line, column=1, kind="linear", start=Pose(g, b.start.n),
                       end=b.end, feed_mm_s=100.0)
    i = 3 * N // 4
    b = out[i]
    out[i] = Block(index=i, line=b.line, column=1, kind="linear",
                     start=Pose((-0.0, b.start.G[1], b.start.G[2]), b.start.n), end=b.end,
                     feed_mm_s=100.0)
    return out


def _whole_program_segments(blocks):
    """The segments as the meter held them for the whole program before (reference)."""
    A0 = np.array([b.start.G for b in blocks])
    A1 = np.array([b.end.G for b in blocks])
    A0t, AB = A0.T.copy(), (A1 - A0).T.copy()
    L2 = np.einsum("in,in->n", AB, AB)
    inv = np.where(L2 > 0, 1.0 / np.where(L2 > 0, L2, 1.0), 0.0)
    B = len(blocks)
    pos = np.arange(B)
    motion = np.array([b.kind != "dwell" for b in blocks])
    prev_m = np.r_[-1, np.maximum.accumulate(np.where(motion, pos, -1))[:-1]]
    nxt_m = np.r_[np.minimum.accumulate(np.where(motion, pos, B)[::-1])[::-1][1:], B]
    return A0t, AB, inv, np.where(prev_m < 0, pos, prev_m), np.where(nxt_m >= B, pos, nxt_m)


@pytest.mark.parametrize("packed", [False, True])
@pytest.mark.parametrize("dense", [True, False])
def test_window_segments_are_the_whole_programs_bit_for_bit(packed, dense):
    from tiarapost.blocktable import BlockTable

    blocks = _mixed_blocks()
    A0, AB, inv, prev_m, nxt_m = _whole_program_segments(blocks)
    meter = DeviationMeter(machine(), BlockTable.from_blocks(blocks) if packed else blocks)
    rng = np.random.default_rng(1)
    bi = (np.sort(rng.integers(0, len(blocks), 3000)) if dense
          else np.array([0, 1, 2, 38, 150, 151, 399] * 2))
    (S, own, prev, nxt), ci = meter._window(bi)
    for c, ref in ((own, bi), (prev, prev_m[bi]), (nxt, nxt_m[bi])):
        j = c[ci]
        for got, want in ((S[:3, j], A0[:, ref]), (S[3:6, j], AB[:, ref]),
                          (S[6, j], inv[ref])):
            assert np.array_equal(got.view(np.int64), want.view(np.int64))


def test_packed_and_listed_blocks_give_the_same_report():
    from tiarapost.blocktable import BlockTable

    blocks = _mixed_blocks(N=60)
    rng = np.random.default_rng(2)
    block = np.repeat(np.arange(60), 40)
    t = np.tile(np.linspace(0, 1, 40), 60)[:, None]
    A = np.array([b.start.G for b in blocks])[block]
    G = A + t * (np.array([b.end.G for b in blocks])[block] - A)
    G[:, 1] += rng.normal(0, 0.01, len(G))
    n = np.tile([0.0, 0.0, 1.0], (len(G), 1))
    reps = [path_deviation(machine(), list(_chunks(G, n, block, block + 1, 333)), b)
            for b in (blocks, BlockTable.from_blocks(blocks))]
    ref = _brute([b for b in blocks], list(_chunks(G, n, block, block + 1)))
    for rep in reps:
        assert rep.max_mm >= ref.max() - 1e-9
    a, b = (r.to_dict(T) for r in reps)
    assert a == b
    assert a["line"] == blocks[a["block"]].line


#: bytes a block the meter holds beyond the BlockTable it reads (issue 14: per-block maxima)
METER_OWN_BYTES_PER_BLOCK = 16


def test_meter_holds_only_the_per_block_maxima_beyond_the_table():
    from tiarapost.blocktable import BlockTable

    pts = np.c_[np.arange(2001.0) * 0.1 - 100.0, np.zeros(2001), np.full(2001, 2064.0)]
    table = BlockTable.from_blocks(polyline(pts, 100.0))
    meter = DeviationMeter(machine(), table)
    end = table.column("end.G")
    own = [v for v in vars(meter).values() if isinstance(v, np.ndarray)
           and not np.shares_memory(v, end)]
    assert sum(v.nbytes for v in own) <= METER_OWN_BYTES_PER_BLOCK * meter.B
    assert meter.index is None and meter.order is None      # indices are positions


# -- the pruned maximum is the maximum over every sample (issue 12 item 4) -------------------

def _joint_program(seed, n_blk, tilt_deg, feed):
    rng = np.random.default_rng(seed)
    pts = np.c_[rng.uniform(-60, 60, (n_blk + 1, 2)), rng.uniform(2040, 2100, n_blk + 1)]
    steps = rng.uniform(0.3, 12.0, n_blk)                   # short and long blocks
    for i in range(1, n_blk + 1):                            # each a step from the last
        d = pts[i] - pts[i - 1]
        pts[i] = pts[i - 1] + d / np.linalg.norm(d) * steps[i - 1]
    a = np.radians(rng.uniform(-tilt_deg, tilt_deg, (n_blk + 1, 2)))
    normals = np.c_[np.sin(a[:, 1]) * np.cos(a[:, 0]), -np.sin(a[:, 0]),
                    np.cos(a[:, 0]) * np.cos(a[:, 1])]
    return polyline(pts, feed, blend="blended", normals=normals)


@pytest.mark.parametrize("seed", range(6))
def test_pruned_maximum_is_the_maximum_of_every_sample(seed):
    """Joint-mode streams (µm to mm off the path; fixed and tilting tool axes; chunks of any
    size): the meter solves only the few samples its bounds cannot rule out, and its per-block
    maxima, maximum and where it is are those of the exact FK of every sample measured the
    same way (its own segment and its neighbours')."""
    from tiarapost.interp import InterpLimits, JointInterpolator

    rng = np.random.default_rng(100 + seed)
    m = machine()
    blocks = _joint_program(seed, int(rng.integers(4, 30)), 0.0 if seed % 2 else 6.0,
                            float(rng.uniform(20, 150)))
    ji = JointInterpolator(lambda G, n: kin.inverse_slides(m, G, n),
                           InterpLimits.from_machine(m.config),
                           chunk_samples=int(rng.integers(50, 5000)))
    chunks = list(ji.generate(blocks))
    rep = path_deviation(m, chunks, blocks)
    P = np.concatenate([c.position for c in chunks])
    G = np.concatenate([c.G for c in chunks])
    n = np.concatenate([c.n for c in chunks])
    bi = np.concatenate([c.block for c in chunks]).astype(np.int64)
    fk = kin.forward(m, P, G, n)
    assert fk.converged.all()
    meter = DeviationMeter(m, blocks)
    ref = meter._distance(fk.G.T, *meter._window(bi))
    per = np.full(len(blocks), np.nan)
    np.fmax.at(per, bi, ref)
    assert rep.exact_samples < 0.5 * len(P)                 # pruned, not solved throughout
    np.testing.assert_allclose(rep.per_block_max, per, rtol=0, atol=1e-9)
    assert rep.max_mm == pytest.approx(ref.max(), abs=1e-9)
    assert ref[rep.at_sample] >= ref.max() - 1e-9 and rep.at_block == bi[rep.at_sample]


def test_the_position_grid_moves_the_tip_by_at_most_its_reported_bound():
    """Measured on the stored (quantised) slides, each block's deviation differs from the
    unquantised one by at most ``grid_tip_mm``, the grid's worst effect at the tool tip along the
    program (> 0.122 µm, the half step: the legs' geometry amplifies it; on LinuxCNC's
    spiral.ngc the grid alone took a 0.949 µm path to 1.186 µm)."""
    import tiarapost as tp
    from tiarapost.gcode import GcodeSettings, parse_program

    m = machine()
    src = ("G21 G90 G64\nG0 X0 Y0 Z2064\nG1 X20 Y0 F600\nG1 X40 Y20\nG1 X60 Y20\nG1 X80 Y0\n"
           "G1 X80 Y30 A10\nG1 X0 Y30 A0 B10\nM2\n")
    blocks = list(parse_program(src, GcodeSettings.from_machine(m.config)).blocks)
    chunks = list(tp.CartesianInterpolator(m).generate(blocks))
    reports = []
    for stored, grid in ((None, 0.0), (lambda x: S.quantize(x, "position"),
                                       S.QUANTUM["position"])):
        meter = DeviationMeter(m, blocks, stored=stored, grid_mm=grid)
        for ch in chunks:
            meter.add_chunk(ch)
        reports.append(meter.report())
    exact, stored = reports
    assert exact.grid_tip_mm == 0.0
    assert S.QUANTUM["position"] / 2 < stored.grid_tip_mm < 1e-3
    diff = np.abs(stored.per_block_max - exact.per_block_max)
    assert np.nanmax(diff) <= stored.grid_tip_mm
    assert stored.to_dict()["grid_tip_mm"] == stored.grid_tip_mm
