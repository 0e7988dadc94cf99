"""The 3-D scene messages: geometry right (legs have the machine's leg length, the platform frame
is the commanded pose), and Foxglove's own libraries (@mcap/core, @foxglove/schemas) read and
accept them — where node and those npm packages are available (.ci/run installs them)."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tiarapost.kinematics import inverse
from tiarapost.machine import load_machine
from tiarapost.machine.chain import rotation_from_z
from tiarapost.report import foxglove as fx

HERE = Path(__file__).resolve().parent


def node_modules():
    """Where @foxglove/schemas and @mcap/core are installed, or None."""
    cands = [os.environ.get("TIARAPOST_NODE_MODULES"), HERE.parents[1] / ".ci-node" / "node_modules"]
    for c in cands:
        if c and (Path(c) / "@foxglove" / "schemas").is_dir() and (Path(c) / "@mcap" / "core").is_dir():
            return str(c)
    return None


@pytest.fixture(scope="module")
def machine():
    return load_machine()


def _poses(k=5):
    G = np.c_[np.linspace(-100, 100, k), np.linspace(50, -50, k), np.full(k, 2100.0)]
    n = np.c_[np.linspace(0, 0.2, k), np.zeros(k), np.ones(k)]
    return G, n / np.linalg.norm(n, axis=1, keepdims=True)


def test_quaternions_round_trip():
    rng = np.random.default_rng(3)
    z = rng.normal(size=(500, 3))
    z[:, 2] = np.abs(z[:, 2]) + 0.05
    R = rotation_from_z(z)
    x, y, w3, w = fx.quaternions(R).T
    M = np.stack([1 - 2 * (y * y + w3 * w3), 2 * (x * y - w3 * w), 2 * (x * w3 + y * w),
                  2 * (x * y + w3 * w), 1 - 2 * (x * x + w3 * w3), 2 * (y * w3 - x * w),
                  2 * (x * w3 - y * w), 2 * (y * w3 + x * w), 1 - 2 * (x * x + y * y)],
                 axis=1).reshape(-1, 3, 3)
    assert np.abs(M - R).max() < 1e-12


def test_legs_have_the_leg_length(machine):
    G, n = _poses()
    msgs = fx.moving_messages(machine, np.arange(len(G)) * 50_000_000, inverse(machine, G, n).slides, G, n)
    scenes = [json.loads(d) for t, _, d in msgs if t == fx.SCENE_TOPIC]
    tfs = [json.loads(d) for t, _, d in msgs if t == fx.TF_TOPIC]
    assert len(scenes) == len(tfs) == len(G)
    for k, sc in enumerate(scenes):
        pts = np.array([[p["x"], p["y"], p["z"]] for p in sc["entities"][0]["lines"][0]["points"]])
        legs = np.linalg.norm(pts[1::2] - pts[0::2], axis=1)
        assert np.allclose(legs, machine.L, atol=2e-3)            # rounded to µm
        tr = tfs[k]["translation"]
        assert np.allclose([tr["x"], tr["y"], tr["z"]], G[k], atol=1e-3)


def _mcap_of(machine, path, corrupt=False):
    from mcap.writer import CompressionType, Writer

    G, n = _poses()
    msgs = fx.static_messages(machine) + fx.moving_messages(
        machine, np.arange(len(G)) * 50_000_000, inverse(machine, G, n).slides, G, n)
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start()
        ids = {}
        for topic, name in fx.TOPICS.items():
            sid = w.register_schema(name, "jsonschema", fx.schemas()[name])
            ids[topic] = w.register_channel(topic, "json", sid)
        if corrupt:   # the validator must notice a message Foxglove would not read
            doc = json.loads(msgs[1][2])
            del doc["entities"][0]["frame_locked"]
            msgs[1] = (msgs[1][0], msgs[1][1], json.dumps(doc).encode())
        for topic, t, data in msgs:
            w.add_message(ids[topic], log_time=t, publish_time=t, data=data)
        w.finish()
    return len(msgs)


def validate_with_foxglove(path):
    """{messages, checked, errors} from Foxglove's own libraries, or skip."""
    mods = node_modules()
    if shutil.which("node") is None or mods is None:
        pytest.skip("node with @foxglove/schemas and @mcap/core not installed "
                    "(.ci/run installs them; or set TIARAPOST_NODE_MODULES)")
    r = subprocess.run(["node", str(HERE / "validate_foxglove.js"), str(path)], capture_output=True,
                       text=True, env={**os.environ, "NODE_PATH": mods}, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_foxglove_libraries_accept_the_messages(machine, tmp_path):
    path = tmp_path / "scene.mcap"
    count = _mcap_of(machine, path)
    doc = validate_with_foxglove(path)
    assert doc["errors"] == [] and doc["checked"] == count == doc["messages"]
    _mcap_of(machine, path, corrupt=True)
    assert any("frame_locked" in e for e in validate_with_foxglove(path)["errors"])


def test_fixed_width_messages_read_as_the_percent_ones():
    """The fixed-width fill (all numbers of a batch at once) reads back as the same JSON as
    the % templates, for numbers of every size and sign; too wide or not finite: None."""
    template, tf_len, tf_pc, sc_pc = fx.fixed_template()
    rng = np.random.default_rng(7)
    K = 400
    width = template.scale.size
    v = rng.normal(0, 100, (K, width)) * rng.choice([1e-5, 1e-3, 1.0, 1e3], (K, width))
    v[:, [0, 1, 9, 10]] = np.c_[rng.integers(0, 10**9, (K, 1)), rng.integers(0, 10**9, (K, 1)),
                                rng.integers(0, 10**9, (K, 1)), rng.integers(0, 10**9, (K, 1))]
    v[:, 5:9] = rng.uniform(-1, 1, (K, 4))
    v[0, 2:5] = [-0.0004, -0.0006, 999999.9994]
    v[1, 2:5] = [-999999.9994, 0.0, -1.0]
    out = template.fill(v)
    assert out.shape == (K, template.size)
    for row, r in zip(out, v.tolist()):
        ints = [int(x) for x in r[:2]] + r[2:9] + [int(x) for x in r[9:11]] + r[11:]
        assert json.loads(row[:tf_len].tobytes()) == json.loads(tf_pc % tuple(ints[:9]))
        assert json.loads(row[tf_len:].tobytes()) == json.loads(sc_pc % tuple(ints[9:]))
    for bad in (1e6, np.nan, np.inf):
        w = v.copy()
        w[3, 12] = bad
        assert template.fill(w) is None


def test_too_wide_numbers_fall_back_to_percent(machine):
    G, n = _poses(3)
    slides = inverse(machine, G, n).slides
    slides[1, 2] = 2e6                      # a slot holds |x| < 1e6 mm
    msgs = fx.moving_messages(machine, np.arange(3) * 50_000_000, slides, G, n)
    docs = [json.loads(d) for t, _, d in msgs if t == fx.SCENE_TOPIC]
    assert len(docs) == 3
    assert docs[1]["entities"][0]["cubes"][2]["pose"]["position"]["x"] != 0


def test_commanded_quaternions_in_closed_form():
    from tiarapost.kinematics import platform_rotation

    rng = np.random.default_rng(5)
    z = rng.normal(size=(300, 3))
    z[:, 2] = np.abs(z[:, 2]) + 0.05
    q, near = fx._commanded_quaternions(z)
    ref = fx.quaternions(platform_rotation(z))
    sign = np.sign(np.sum(q * ref, axis=1))[:, None]
    assert np.abs(q - sign * ref).max() < 1e-12 and not near.any()


def test_moving_rows_do_not_depend_on_the_batch(machine):
    """A row's numbers are the same whatever rows share its batch, a tool axis at n = −Z
    (the quaternion's other formula) included: the writer builds several chunks' updates at
    once and splits them (stream/_scene.py)."""
    G, n = _poses(40)
    n[7] = [0.0, 0.0, -1.0]
    slides = np.linspace(10.0, 200.0, 40 * 6).reshape(40, 6)
    t = np.arange(40) * 50_000_000
    whole = fx.moving_rows(machine, t, slides, G, n)
    for a, b in ((0, 7), (7, 8), (8, 40), (0, 40)):
        np.testing.assert_array_equal(fx.moving_rows(machine, t[a:b], slides[a:b], G[a:b], n[a:b]),
                                      whole[a:b])
