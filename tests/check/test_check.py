"""Feasibility checker: constructed programs fail with the right block, axis and kind."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tiarapost import kinematics as kin
from tiarapost.blocks import Block, Pose
from tiarapost.check import CheckOptions, check_program, segment_distance
from tiarapost.check.metrics import Envelope, evaluate
from tiarapost.machine import load_machine

HOME = (0.0, 0.0, 1990.0)
Z = (0.0, 0.0, 1.0)


@pytest.fixture(scope="module")
def m():
    return load_machine()


def blk(i, a, b, feed=50.0, na=Z, nb=Z, kind="linear"):
    return Block(index=i, line=10 * (i + 1), column=1, kind=kind, start=Pose(tuple(a), tuple(na)),
                 end=Pose(tuple(b), tuple(nb)), feed_mm_s=feed)


def chain(points, feed=50.0, normals=None):
    """Blocks through successive points (with optional tool axes)."""
    normals = normals or [Z] * len(points)
    return [blk(i, points[i], points[i + 1], feed, normals[i], normals[i + 1])
            for i in range(len(points) - 1)]


def with_limits(m, **kw):
    return replace(m, config=replace(m.config, limits=replace(m.config.limits, **kw)))


def errors(report):
    return [(b.index, v.kind, v.axis) for b in report.blocks for v in b.violations
            if v.severity == "error"]


def test_program_inside_workspace_passes(m):
    pts = [HOME, (0, 0, 2100), (300, 200, 2100), (-300, 200, 2200), (-200, -300, 2150), HOME]
    n = [Z, Z, Z, (0.2, 0.0, 0.9798), (0.0, -0.2, 0.9798), Z]
    r = check_program(m, chain(pts, normals=n) + [blk(5, HOME, HOME, 0.0, kind="dwell")])
    assert r.feasible and r.return_code == 0
    assert not errors(r) and r.n_warnings == 0
    assert all(b.margins.stroke_mm > 0 and b.margins.pivot_deg > 0 for b in r.blocks)
    assert r.sample_bound_mm <= CheckOptions().sample_tol_mm
    assert r.worst["clearance_mm"].value > 0 and r.worst["rcond"].value > 0


def test_end_beyond_stroke_names_axis_0(m):
    # at (0, 0, 2682) only axis 0 (the shortest stroke, 721.9 mm) is beyond its stroke
    r = check_program(m, chain([HOME, (0, 0, 2100), (0, 0, 2682)]))
    assert not r.feasible and r.return_code == 1
    assert errors(r) == [(1, "stroke", 0)]
    v = r.blocks[1].violations[0]
    assert v.detail == "beyond_stroke" and v.unit == "mm" and v.at == pytest.approx(1.0)
    assert v.by == pytest.approx(kin.inverse(m, (0, 0, 2682)).by_mm[0, 0], abs=1e-9)
    assert r.blocks[1].line == 20 and r.blocks[0].feasible


def test_end_below_home_names_axis_4(m):
    r = check_program(m, chain([HOME, (0, 0, 1959)]))
    assert errors(r) == [(0, "stroke", 4)]
    v = r.blocks[0].violations[0]
    assert v.detail == "below_home" and v.by == pytest.approx(1.52, abs=0.01)
    assert 0.95 < v.span[0] <= v.at == 1.0


def test_pivot_limit_names_axis_2(m):
    n = (0.5646, 0.0, 0.8253)
    r = check_program(m, chain([HOME, (0, 0, 2200)]) + [blk(1, (0, 0, 2200), (0, 0, 2200),
                                                          na=Z, nb=n)])
    assert errors(r) == [(1, "pivot", 2)]
    v = r.blocks[1].violations[0]
    assert v.unit == "deg" and 0 < v.by < 2 and v.at == pytest.approx(1.0)
    assert r.blocks[1].margins.pivot_deg == pytest.approx(-v.by)


def test_reachable_ends_unreachable_middle(m):
    a, b = (-150.0, -650.0, 2050.0), (-600.0, 300.0, 2050.0)
    ends = kin.inverse(m, np.array([a, b]))
    assert ends.feasible.all()                         # both ends inside the workspace
    r = check_program(m, [blk(0, a, b)])
    kinds = {(k, ax) for _, k, ax in errors(r)}
    assert kinds == {("stroke", 2), ("stroke", 3)}
    for v in r.blocks[0].violations:
        assert 0.1 < v.at < 0.9 and 0 < v.span[0] < v.span[1] < 1
        assert v.detail == "below_home"
        # the reported pose really is where the axis is below home, by the reported amount
        ik = kin.inverse(m, np.array(v.G), np.array(v.n))
        assert ik.by_mm[0, v.axis] == pytest.approx(v.by, abs=1e-9)


def test_worst_point_between_samples_is_found(m):
    """The refined minimum is no worse than a 20,000-point brute-force scan of the same line."""
    a, b = np.array([-150.0, -650.0, 2050.0]), np.array([-600.0, 300.0, 2050.0])
    r = check_program(m, [blk(0, a, b)])
    u = np.linspace(0, 1, 20001)
    dense = kin.inverse(m, a + u[:, None] * (b - a)).margin_mm[:, 3].min()
    v = [v for v in r.blocks[0].violations if v.axis == 3][0]
    assert v.by == pytest.approx(-dense, abs=1e-3)


@pytest.mark.parametrize("a, b, na, nb", [
    ((-700.0, -400.0, 2150.0), (0.0, 0.0, 2300.0), Z, Z),
    ((-400.0, -500.0, 2150.0), (300.0, 400.0, 2250.0), (0.2, 0.0, 0.98), (0.0, -0.25, 0.97)),
])
def test_sampling_bound_holds_on_long_blocks(m, a, b, na, nb):
    """Between samples λ stays within the reported bound of the sampled chord."""
    r = check_program(m, [blk(0, a, b, na=na, nb=nb)], options=CheckOptions(refine=False))
    assert r.feasible
    tr = r.trace
    u = np.linspace(0, 1, 50001)
    a, b, na, nb = (np.asarray(x, float) for x in (a, b, na, nb))
    nn = (1 - u)[:, None] * (na / np.linalg.norm(na)) + u[:, None] * (nb / np.linalg.norm(nb))
    lam = kin.inverse(m, a + u[:, None] * (b - a), nn).slides
    chord = np.stack([np.interp(u, tr.u, tr.slides[:, i]) for i in range(6)], axis=1)
    assert np.max(np.abs(lam - chord)) <= r.blocks[0].sample_bound_mm
    assert r.blocks[0].sample_bound_mm <= CheckOptions().sample_tol_mm


def test_strut_clearance_constructed(m):
    # struts 4 and 5 come within ~53 mm (+5 mm minimum) of each other near (750, 150, 2025);
    # with a 60 mm minimum clearance that pair collides there and only there
    tight = with_limits(m, min_strut_clearance_mm=60.0)
    r0 = check_program(tight, chain([HOME, (0, 0, 2100)]))
    assert r0.feasible
    r = check_program(tight, chain([HOME, (0, 0, 2100), (750, 150, 2025)]))
    bad = [v for b in r.blocks for v in b.violations]
    assert {(v.kind, v.pair) for v in bad} == {("collision", (4, 5))}
    assert r.blocks[1].violations[0].at > 0.5 and r.blocks[0].feasible
    assert r.worst["clearance_mm"].pair == (4, 5)


def test_envelope_clearance_constructed(m):
    # a spindle capsule wider than the platform joint circle must hit every strut
    r = check_program(m, chain([HOME, (0, 0, 2100)]),
                      options=CheckOptions(spindle_radius_mm=300.0))
    bad = {(v.kind, v.axis, v.pair) for v in r.blocks[0].violations}
    assert bad == {("collision", i, None) for i in range(6)}


def test_segment_distance_cases():
    P1, Q1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    cases = [((0, 1, 0), (1, 1, 0), 1.0),          # parallel
             ((0.5, -1, 1), (0.5, 1, 1), 1.0),     # crossing above
             ((2, 0, 0), (3, 0, 0), 1.0),          # collinear, apart
             ((3, 4, 0), (3, 5, 0), np.hypot(2, 4))]
    for P2, Q2, want in cases:
        assert segment_distance(P1, Q1, np.array(P2, float), np.array(Q2, float)) == \
            pytest.approx(want)


def test_singularity_threshold_constructed(m):
    # conditioning falls towards the workspace edge; a strict threshold catches the far end only
    strict = with_limits(m, singularity_min_rcond=0.2)
    r = check_program(strict, chain([HOME, (0, 0, 2100), (-700, -400, 2150)]))
    assert errors(r) == [(1, "singular", None)]
    v = r.blocks[1].violations[0]
    assert v.unit == "rcond" and v.at > 0.5


def test_singular_geometry_constructed(m):
    # platform joints pulled onto the tool axis: the platform's spin about n is uncontrolled
    pinched = m.with_params(P_G=m.P_G * np.array([0.003, 0.003, 1.0]))
    met = evaluate(pinched, np.array([[0, 0, 2100.0]]), np.array([Z]), Envelope(1.0, 0.0, -1.0))
    assert met.ik_ok[0] and met.rcond[0] < 0
    r = check_program(pinched, chain([(0, 0, 2100), (0, 0, 2200)]))
    assert ("singular", None) in {(v.kind, v.axis) for v in r.blocks[0].violations}


def test_speed_warning_gives_holdable_feed(m):
    # a vertical move drives every slide ≈ 1:1, so 5000 mm/s cannot be held at v_peak 600 mm/s
    r = check_program(m, chain([HOME, (0, 0, 2200)], feed=5000.0))
    assert r.feasible                                   # a warning, not an error
    (v,) = r.blocks[0].violations
    assert v.kind == "speed" and v.severity == "warning" and v.detail == "velocity"
    assert 400 < v.feed_max_mm_s < 700 and v.by == pytest.approx(5000 - v.feed_max_mm_s)
    # the holdable feed really is holdable: slide speed J·twist ≤ v_peak along the block
    r2 = check_program(m, chain([HOME, (0, 0, 2200)], feed=v.feed_max_mm_s * 0.999))
    assert r2.n_warnings == 0


def test_json_schema(m):
    r = check_program(m, chain([HOME, (0, 0, 2100), (0, 0, 1959)]))
    doc = json.loads(r.to_json())
    assert doc["feasible"] is False and len(doc["blocks"]) == 2
    b = doc["blocks"][1]
    assert set(b) >= {"line", "feasible", "violations", "margins"} and b["line"] == 20
    v = b["violations"][0]
    assert set(v) >= {"kind", "axis", "at", "by", "unit"}
    assert v["kind"] == "stroke" and v["axis"] == 4 and v["unit"] == "mm"
    assert set(doc["blocks"][0]["margins"]) >= {"stroke_mm", "pivot_deg", "clearance_mm", "rcond"}
    assert "NOT FEASIBLE" in r.table()


def test_empty_program(m):
    r = check_program(m, [])
    assert r.feasible and r.blocks == () and json.loads(r.to_json())["feasible"]


coord = st.floats(-1500, 1500, allow_nan=False)
zc = st.floats(1500, 3000, allow_nan=False)
tilt = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 1e-3)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_subnormal_tool_axis_component_gives_no_overflow_warning(m):
    """Found by the property test below: a tool axis with a 4e-307 component made a slide's
    λ_s subnormal and its speed limit v/λ_s overflow (to inf, as wanted, but warning)."""
    tiny = (1.0, 4.255805829500382e-307, 1.0)
    blocks = [blk(0, (0.0, 0.0, 1500.0), (0.0, -2.0, 1999.0), 0.0, Z, tiny),
              blk(1, (0.0, -2.0, 1999.0), (0.0, -2.0, 1999.0), 0.0, tiny, tiny)]
    r = check_program(m, blocks)
    assert len(json.loads(r.to_json())["blocks"]) == 2


@pytest.mark.filterwarnings("error::RuntimeWarning")
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.tuples(coord, coord, zc), tilt, st.floats(0, 2000)),
                min_size=2, max_size=6))
def test_random_programs_never_raise_or_nan(m, pts):
    blocks = [blk(i, pts[i][0], pts[i + 1][0], pts[i + 1][2], pts[i][1], pts[i + 1][1])
              for i in range(len(pts) - 1)]
    r = check_program(m, blocks)
    doc = json.loads(r.to_json())                     # allow_nan=False: no NaN/inf leaks
    assert len(doc["blocks"]) == len(blocks)
    for b in r.blocks:
        assert b.feasible == (not [v for v in b.violations if v.severity == "error"])
        for v in b.violations:
            assert np.isfinite(v.by) and 0 <= v.at <= 1 and np.all(np.isfinite(v.G))


def test_chunked_evaluation_equals_one_batch(m, monkeypatch):
    import tiarapost.check.metrics as mt

    G = np.c_[np.zeros(250), np.zeros(250), np.linspace(1900, 2700, 250)]
    n = np.tile(Z, (250, 1))
    env = CheckOptions().envelope(m)
    whole = mt.evaluate(m, G, n, env)
    monkeypatch.setattr(mt, "CHUNK_POSES", 60)
    parts = mt.evaluate(m, G, n, env)
    for f in mt.PoseMetrics.__dataclass_fields__:
        assert np.array_equal(getattr(whole, f), getattr(parts, f), equal_nan=True)


def test_tool_axis_beyond_90_degrees_is_unreachable(m):
    # eq 3.20 is singular at n = (0, 0, -1); such axes are reported, never evaluated
    r = check_program(m, [blk(0, (0, 0, 2100), (0, 0, 2100), na=Z, nb=(0.0, 0.0, -1.0))])
    assert not r.feasible
    (v,) = [v for v in r.blocks[0].violations if v.detail == "tool_axis_beyond_90deg"]
    assert v.kind == "unreachable" and v.axis is None and v.unit == "deg"
    assert v.by == pytest.approx(90.0) and v.at > 0.5 and 0.45 < v.span[0] < 0.55
    assert json.loads(r.to_json())["feasible"] is False
