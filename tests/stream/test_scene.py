"""The 3-D scene in a compiled stream: verify still proves the stream, the scene's legs have
the machine's leg lengths at the commanded poses, and Foxglove's own libraries accept every
scene message (where node has them)."""
import json

import numpy as np
import pytest
from mcap.reader import make_reader

from tiarapost.cli import main
from tiarapost.machine import load_machine
from tiarapost.stream import open_stream, verify_stream


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    prog = d / "p.ngc"
    prog.write_text("G21 G90\nG1 X20 Y10 F1200\nG1 A5 X30\nG1 X0 Y0 A0\nM2\n")
    out = d / "p.mcap"
    assert main(["compile", str(prog), "-o", str(out), "-q"]) == 0
    return str(out)


def _foxglove_tests():
    """tests/report/test_foxglove.py (its node harness), loaded by path."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "report" / "test_foxglove.py"
    spec = importlib.util.spec_from_file_location("_foxglove_harness", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _scene(path):
    out = {"/scene": [], "/tf": []}
    with open(path, "rb") as fh:
        for schema, channel, msg in make_reader(fh, validate_crcs=True).iter_messages(
                topics=list(out)):
            out[channel.topic].append((schema, channel, msg))
    return out


def test_stream_with_scene_verifies_and_reads(compiled):
    res = verify_stream(compiled)
    assert res.ok, res.problem
    with open_stream(compiled) as r:
        assert r.channel_counts["/scene"] == r.channel_counts["/tf"] > 0
        n = sum(len(c) for c in r.chunks())
        assert n == r.sample_count


def test_scene_follows_the_commanded_pose(compiled):
    m = load_machine()
    sc = _scene(compiled)
    with open_stream(compiled) as r:
        duration = r.duration_s
    moving = [json.loads(msg.data) for _s, _c, msg in sc["/scene"]
              if json.loads(msg.data)["entities"][0]["id"] == "struts"]
    assert len(moving) >= int(duration * 20)          # 20 Hz
    for doc in moving[:: max(1, len(moving) // 20)]:
        pts = np.array([[p["x"], p["y"], p["z"]] for p in doc["entities"][0]["lines"][0]["points"]])
        assert np.allclose(np.linalg.norm(pts[1::2] - pts[0::2], axis=1), m.L, atol=2e-3)
    schema, channel, _ = sc["/tf"][0]
    assert schema.name == "foxglove.FrameTransform" and channel.message_encoding == "json"


def test_foxglove_accepts_the_stream_scene(compiled, tmp_path):
    from mcap.writer import CompressionType, Writer

    validate_with_foxglove = _foxglove_tests().validate_with_foxglove
    sc = _scene(compiled)
    path = tmp_path / "scene-only.mcap"          # @mcap/core without a zstd decoder: uncompressed
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start()
        ids = {}
        count = 0
        for topic, items in sc.items():
            schema, channel, _ = items[0]
            sid = w.register_schema(schema.name, schema.encoding, schema.data)
            ids[topic] = w.register_channel(topic, channel.message_encoding, sid)
            for _s, _c, msg in items:
                w.add_message(ids[topic], log_time=msg.log_time, publish_time=msg.publish_time,
                              data=msg.data)
                count += 1
        w.finish()
    doc = validate_with_foxglove(path)
    assert doc["errors"] == [] and doc["checked"] == count
