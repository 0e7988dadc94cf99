"""tiarapost info F.mcap: what a setpoint stream holds (metadata, duration, channels, limits),
or what a ``play --log`` run log recorded (outcome, events, following error per axis)."""
from __future__ import annotations

import dataclasses
import os

from ..errors import UsageError
from ._common import add_machine_argument

HELP = "show a setpoint stream's metadata, duration, sample count, channels and limits"


def add_arguments(parser) -> None:
    parser.add_argument("stream", metavar="F.mcap",
                        help="setpoint stream written by compile, or a run log of play --log")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    add_machine_argument(parser)
    parser.epilog = "--machine also says whether the stream was compiled for that machine file."


def readable(path: str) -> str:
    """UsageError (exit 2) unless ``path`` is a readable regular file."""
    if not os.path.isfile(path) or not os.access(path, os.R_OK):
        raise UsageError(f"cannot read {path}: no such readable file")
    return path


def _run_log(path: str, as_json: bool) -> int:
    from ..runtime.logread import check_run_log, read_run_log
    from ._common import print_json

    data = read_run_log(path)
    doc = data.summary()
    doc["problem"] = check_run_log(data)
    if as_json:
        print_json(doc)
        return 0
    res = data.result or {}
    outcome = ("completed" if res.get("completed") else
               f"stopped by {res.get('stopped_by', '?')}") if data.result else "no outcome record"
    print(f"{path}: run log, {data.rows} servo rows over {data.duration_s:.3f} s; {outcome}")
    for key in ("backend", "stream"):
        if key in data.run:
            print(f"{key:<12} {data.run[key]}")
    fe = doc["max_following_error_counts"]
    print("max |following error| (counts) " + " ".join(f"{v:.0f}" for v in fe))
    for ev in data.events:
        detail = ev.get("detail") or ev.get("reason") or ""
        print(f"event        t = {ev.get('t_s', 0.0):.4f} s  {ev.get('kind')}"
              + (f": {detail}" if detail else ""))
    if doc["problem"]:
        print(f"problem      {doc['problem']}")
    return 0


def run(args) -> int:
    from ..runtime.logread import is_run_log
    from ..stream import open_stream
    from ._common import load_machine, print_json

    path = readable(args.stream)
    if is_run_log(path):
        return _run_log(path, args.json)
    machine = load_machine(args) if args.machine is not None else None
    with open_stream(path) as r:
        meta = dataclasses.asdict(r.meta)
        extra = meta.pop("extra")
        doc = {
            "file": r.path,
            "bytes": r.layout.size,
            "samples": r.sample_count,
            "duration_s": r.duration_s,
            "sample_period_s": r.meta.sample_period_s,
            "chunks": len(r.layout.chunk_indexes),
            "channels": r.channel_counts,
            "limits": {"jerk_mm_s3": r.meta.jerk_mm_s3, "accel_mm_s2": r.meta.accel_mm_s2,
                       "vel_mm_s": r.meta.vel_mm_s,
                       "position_range_mm": r.meta.position_range_mm},
            "metadata": meta,
            "summary": extra,
            "program_attached": bool(r.layout.attachment_indexes),
        }
        if machine is not None:
            doc["machine_file"] = {"path": str(machine.config.path), "hash": machine.hash,
                                   "matches": machine.hash == r.meta.machine_hash}
    if args.json:
        print_json(doc)
        return 0
    print(f"{doc['file']}: {doc['samples']} samples, {doc['duration_s']:.4f} s "
          f"at {r.meta.sample_period_s * 1e3:g} ms, {doc['bytes']} bytes, {doc['chunks']} chunks")
    print(f"program      {r.meta.program_name} (hash {r.meta.program_hash})"
          + ("" if doc["program_attached"] else ", not attached"))
    same = doc.get("machine_file")
    print(f"machine      hash {r.meta.machine_hash}" + ("" if same is None else (
        f" (= {same['path']})" if same["matches"]
        else f" (NOT {same['path']}, hash {same['hash']})")))
    print(f"interpolation {r.meta.interpolation}, tiarapost {r.meta.tiarapost_version}")
    lim = doc["limits"]
    print(f"limits       |j| <= {lim['jerk_mm_s3']:g} mm/s^3, |a| <= {lim['accel_mm_s2']:g} "
          f"mm/s^2, |v| <= {lim['vel_mm_s']:g} mm/s")
    if lim["position_range_mm"] is not None:
        print("travel       " + ", ".join(f"[{a:g}, {b:g}]" for a, b in lim["position_range_mm"]))
    print("channels     " + ", ".join(f"{t} ({n})" for t, n in doc["channels"].items()))
    for k, v in extra.items():
        print(f"summary      {k} = {_short(k, v)}")
    return 0


def _short(key: str, value) -> str:
    """One line per summary entry: the compiler's deviation and per-block feeds condensed."""
    if key == "deviation" and isinstance(value, dict) and "max_mm" in value:
        where = f"block {value.get('block')}, line {value.get('line')}"
        if value.get("time_s") is not None:
            where += f", t = {value['time_s']:.3f} s"
        return (f"max {value['max_mm']:.4g} mm ({where}; "
                f"{value.get('samples_measured', '?')} samples measured by FK)")
    if key == "blocks" and isinstance(value, list):
        feeds = [b.get("feed_achieved_mm_s", 0.0) / b["feed_mm_s"] for b in value
                 if isinstance(b, dict) and b.get("feed_mm_s")]
        if feeds:
            return (f"{len(value)} blocks; achieved/programmed feed min {min(feeds):.0%}, "
                    f"mean {sum(feeds) / len(feeds):.0%} (--json for each block)")
        return f"{len(value)} blocks"
    text = str(value)
    return text if len(text) <= 100 else text[:97] + "..."
