"""Setpoint stream benchmark: write, verify and read 500,000 samples (150 s at 0.3 ms).

Compares, in the same run, tiarapost's chunk writer (Message records of whole chunks built with
numpy, zstd) with the per-message path of ``mcap.Writer.add_message`` for the same samples
(CDR rows built with numpy, one ``add_message`` call each) and with JSON messages through
``mcap.Writer``. Prints times, the ratio (target >= 4x), verify time (target <= 1 s), read time
and file sizes.

    /work/venv/bin/python benchmarks/stream.py [--samples N] [--skip-json] [--repeat R]

``--writer-cpu BLOCKS`` instead measures the writer's CPU per sample on real compiler output:
the issue-14 raster of BLOCKS G1 blocks (benchmarks/interp_joint.py's ``write_raster``)
interpolated in joint and cartesian mode (kept in memory, not timed), then ``write_stream``
with the 3-D scene, as ``compile`` calls it: CPU of the main thread (``time.thread_time``),
of the whole process (``time.process_time``: main + compression thread), best of R. For an
A/B against another tree run it twice, alternating, with ``PYTHONPATH=<that tree>``.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

from tiarapost.samples import SampleChunk
from tiarapost.stream import StreamMeta, open_stream, verify_stream, write_stream
from tiarapost.stream import schema as S

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests",
                                "stream"))
from _streamgen import POSITION_RANGE_MM, sample_chunks  # noqa: E402  (the tests' generator)

T_S = 0.0003


def make_samples(n: int, chunk: int = 20000) -> list[SampleChunk]:
    """Exactly integrated bang-bang-jerk motion on six axes, 20 blocks (the tests' generator)."""
    return list(sample_chunks(n, chunk=chunk, blocks=20))


META = StreamMeta(T_S, 4e5, 1e4, 600.0, "joint", "bench", "bench", "bench.ngc", {},
                  position_range_mm=POSITION_RANGE_MM)


def cdr_per_message(path: str, chunks: list[SampleChunk]) -> None:
    """Baseline: CDR rows built with numpy per SampleChunk, one add_message call per sample."""
    from mcap.writer import CompressionType, Writer

    row = np.dtype([("cdr", "u1", (4,)), ("position", "<f8", (6,)), ("velocity", "<f8", (6,)),
                    ("acceleration", "<f8", (6,)), ("jerk", "<f8", (6,)), ("block", "<i4"),
                    ("line", "<u4")])
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema(S.SETPOINT_SCHEMA_NAME, "ros2msg", S.SETPOINT_SCHEMA)
        cid = w.register_channel(S.SETPOINT_TOPIC, "cdr", sid)
        for c in chunks:
            r = np.empty(len(c), row)
            r["cdr"] = S.CDR_LE_HEADER
            for fld in ("position", "velocity", "acceleration", "jerk", "block", "line"):
                r[fld] = getattr(c, fld)
            raw = r.tobytes()
            size = row.itemsize
            for i in range(len(c)):
                t = (c.k0 + i) * 300000
                w.add_message(cid, log_time=t, publish_time=t, data=raw[i * size:(i + 1) * size],
                              sequence=c.k0 + i)
        w.finish()


def json_per_message(path: str, chunks: list[SampleChunk]) -> None:
    """Candidate: JSON messages (jsonschema) through mcap.Writer, one add_message per sample."""
    from mcap.writer import CompressionType, Writer

    schema = json.dumps({"type": "object", "properties": {
        k: {"type": "array", "items": {"type": "number"}}
        for k in ("position", "velocity", "acceleration", "jerk")}}).encode()
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(library="bench")
        sid = w.register_schema("Setpoint", "jsonschema", schema)
        cid = w.register_channel(S.SETPOINT_TOPIC, "json", sid)
        for c in chunks:
            P, V, A, J = (c.position.tolist(), c.velocity.tolist(), c.acceleration.tolist(),
                          c.jerk.tolist())
            B, L = c.block.tolist(), c.line.tolist()
            for i in range(len(c)):
                t = (c.k0 + i) * 300000
                w.add_message(cid, log_time=t, publish_time=t, sequence=c.k0 + i,
                              data=json.dumps({"position": P[i], "velocity": V[i],
                                               "acceleration": A[i], "jerk": J[i],
                                               "block": B[i], "line": L[i]}).encode())
        w.finish()


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def raster_chunks(n_blocks: int, mode: str, work: str):
    """(machine, SampleChunks) of the issue-14 raster compiled's interpolator in ``mode``."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from interp_joint import write_raster

    from tiarapost.compiler import CompileOptions, make_interpolator
    from tiarapost.gcode.program import load_program
    from tiarapost.machine import load_machine

    path = os.path.join(work, f"raster_{n_blocks}.ngc")
    write_raster(path, n_blocks)
    machine = load_machine()
    interp = make_interpolator(machine, CompileOptions(interpolation=mode))
    return machine, list(interp.generate(load_program(path).blocks))


def writer_cpu(n_blocks: int, repeat: int) -> None:
    """The writer's CPU per sample (main thread, whole process) on the raster, both modes."""
    d = tempfile.mkdtemp(prefix="tiarapost-bench-")
    print(f"writer CPU per sample, raster of {n_blocks} blocks, scene on, best of {repeat}, "
          f"load average {os.getloadavg()[0]:.1f}")
    for mode in ("joint", "cartesian"):
        machine, chunks = raster_chunks(n_blocks, mode, d)
        n = sum(len(c) for c in chunks)
        meta = StreamMeta(T_S, 4e5, 1e4, 600.0, mode, "bench", "bench", "raster.ngc", {},
                          position_range_mm=tuple((0.0, float(s)) for s in machine.stroke))
        out = os.path.join(d, f"{mode}.mcap")
        best = None
        for _ in range(repeat):
            p0, t0 = time.process_time(), time.thread_time()
            write_stream(out, iter(chunks), meta, b"bench", scene_machine=machine)
            row = (time.process_time() - p0, time.thread_time() - t0)
            best = row if best is None or row[0] < best[0] else best
        total, main_ = (x / n * 1e6 for x in best)
        print(f"  {mode:9s} {n} samples: total {total:.3f} us/sample CPU, main thread "
              f"{main_:.3f}, compression thread {total - main_:.3f}; "
              f"{os.path.getsize(out) / n:.2f} B/sample")
        os.unlink(out)
        del chunks
    print(f"  load average after: {os.getloadavg()[0]:.1f}")
    for f in os.listdir(d):
        os.unlink(os.path.join(d, f))
    os.rmdir(d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=500_000)
    ap.add_argument("--repeat", type=int, default=3, help="best of R for the fast paths")
    ap.add_argument("--skip-json", action="store_true")
    ap.add_argument("--writer-cpu", type=int, metavar="BLOCKS",
                    help="measure the writer's CPU per sample on a raster of BLOCKS blocks")
    args = ap.parse_args(argv)
    if args.writer_cpu:
        writer_cpu(args.writer_cpu, args.repeat)
        return 0
    n = args.samples
    chunks = make_samples(n)
    d = tempfile.mkdtemp(prefix="tiarapost-bench-")
    ours = os.path.join(d, "ours.mcap")
    print(f"{n} samples ({n * T_S:.1f} s of motion), python {sys.version.split()[0]}")

    t_ours = best(lambda: write_stream(ours, iter(chunks), META, b"bench"), args.repeat)
    t_ours_lz4 = best(lambda: write_stream(os.path.join(d, "lz4.mcap"), iter(chunks), META,
                                           compression="lz4"), args.repeat)
    t_ours_none = best(lambda: write_stream(os.path.join(d, "none.mcap"), iter(chunks), META,
                                            compression="none"), args.repeat)
    t_cdr = best(lambda: cdr_per_message(os.path.join(d, "cdr.mcap"), chunks), 1)
    rows = [("tiarapost chunk writer, zstd (3 topics)", t_ours, ours),
            ("tiarapost chunk writer, lz4", t_ours_lz4, os.path.join(d, "lz4.mcap")),
            ("tiarapost chunk writer, uncompressed", t_ours_none, os.path.join(d, "none.mcap")),
            ("CDR + mcap.Writer.add_message, zstd", t_cdr, os.path.join(d, "cdr.mcap"))]
    if not args.skip_json:
        t_json = best(lambda: json_per_message(os.path.join(d, "json.mcap"), chunks), 1)
        rows.append(("JSON + mcap.Writer.add_message, zstd", t_json, os.path.join(d, "json.mcap")))
    print(f"\n{'write path':44s} {'time s':>8s} {'us/sample':>10s} {'MB':>8s}")
    for name, t, p in rows:
        print(f"{name:44s} {t:8.3f} {t / n * 1e6:10.2f} {os.path.getsize(p) / 1e6:8.2f}")
    print(f"\nratio add_message / tiarapost writer (zstd): {t_cdr / t_ours:.1f}x  (target >= 4x)")

    res = verify_stream(ours)
    assert res.ok, res.problem
    t_verify = best(lambda: verify_stream(ours), args.repeat)
    c0 = time.process_time()
    verify_stream(ours)
    c_verify = time.process_time() - c0
    print(f"verify:  {t_verify:.3f} s wall, {c_verify:.3f} s CPU  (target <= 1 s for 500,000 "
          f"samples; wall time inflates on a loaded machine, see os.getloadavg() = "
          f"{os.getloadavg()[0]:.1f})")

    def read():
        with open_stream(ours) as r:
            return sum(len(c) for c in r.chunks())

    assert read() == n
    t_read = best(read, args.repeat)
    print(f"read (open_stream().chunks()): {t_read:.3f} s, {n / t_read / 1e6:.2f} M samples/s")

    from mcap.reader import make_reader

    m = min(n, 100_000)
    t0 = time.perf_counter()
    with open(ours, "rb") as f:
        cnt = sum(1 for _ in make_reader(f).iter_messages(
            topics=[S.SETPOINT_TOPIC], ending_before=m * 300000))
    t_lib = time.perf_counter() - t0
    print(f"for reference, mcap make_reader().iter_messages(): {t_lib / cnt * 1e6:.1f} us/message "
          f"({cnt} messages)")
    print(f"file size: {os.path.getsize(ours) / 1e6:.2f} MB ({os.path.getsize(ours) / n:.1f} B/sample)")
    for f in os.listdir(d):
        os.unlink(os.path.join(d, f))
    os.rmdir(d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
