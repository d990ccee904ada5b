"""Formation reconfiguration (seed 000 ch. VII): smooth, feasible, separated shape changes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.schema import load_mission
from planner.core.virtual_structure import BLEND_D1_MAX, BLEND_D2_MAX, blend
from planner.engine.centralised import run_centralised
from planner.engine.registry import build_problem, plan_mission
from planner.problems.reconfiguration.shapes import (
    ShapeChangeError,
    plan_phases,
    segment_min_distance,
)
from tests._formation import (
    AdversarialFormation,
    kinematic_errors,
    make_spec,
    pair_distances,
    positions,
    random_formation,
    violations,
)

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_blend_is_c2_and_monotone():
    s = np.linspace(-0.5, 1.5, 40001)
    sig, d1, d2 = blend(s)
    h = s[1] - s[0]
    np.testing.assert_allclose(np.gradient(sig, h)[1:-1], d1[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(d1, h)[2:-2], d2[2:-2], atol=2e-3)
    assert np.all(np.diff(sig) >= 0) and sig[0] == 0 and sig[-1] == 1
    for edge in (0.0, 1.0):  # derivatives vanish at the clamps
        d = blend(np.array([edge]))
        assert d[1][0] == 0 and d[2][0] == 0
    assert np.max(np.abs(d1)) == pytest.approx(BLEND_D1_MAX, rel=1e-6)
    assert np.max(np.abs(d2)) == pytest.approx(BLEND_D2_MAX, rel=1e-4)


def test_segment_min_distance_is_exact():
    rng = np.random.default_rng(1)
    for _ in range(50):
        p = rng.uniform(-10, 10, (5, 2))
        q = rng.uniform(-10, 10, (5, 2))
        d, i, j = segment_min_distance(p, q)
        lam = np.linspace(0, 1, 20001)[:, None, None]
        path = p[None] + lam * (q - p)[None]
        dense = min(
            float(np.min(np.hypot(*(path[:, a] - path[:, b]).T)))
            for a in range(5)
            for b in range(a + 1, 5)
        )
        assert d <= dense + 1e-12 and d == pytest.approx(dense, abs=1e-4)
        assert 0 <= i < j < 5


def test_crossing_change_is_sequenced_or_refused():
    ids = ["a", "b"]
    p = np.array([[0.0, -1.0], [0.0, 1.0]])
    swap = np.array([[0.0, 1.0], [0.0, -1.0]])  # straight blend: both meet at the centre
    assert segment_min_distance(p, swap)[0] == 0.0
    phases, index = plan_phases([p, swap], ids, 0.5)  # the lane sequence
    assert index == [0, len(phases) - 1] and len(phases) == 6
    for k in range(len(phases) - 1):
        assert segment_min_distance(phases[k], phases[k + 1])[0] >= 0.5
    # a change that passes too close directly but works forward-first
    q = np.array([[2.0, 1.0], [0.0, -1.0]])
    d_direct = segment_min_distance(p, q)[0]
    assert d_direct < 1.5
    phases, index = plan_phases([p, q], ids, 1.5)
    assert len(phases) == 3 and index == [0, 2]
    for k in range(len(phases) - 1):
        assert segment_min_distance(phases[k], phases[k + 1])[0] >= 1.5
    with pytest.raises(ShapeChangeError, match=r"shapes\[0\].*'a' and 'b'"):
        plan_phases([np.array([[0.0, 0.0], [0.0, 0.1]]), q], ids, 0.5)


def test_example_changes_shape_feasibly_and_keeps_separation():
    spec = load_mission(EXAMPLES / "reconfiguration_6.yaml")
    plan = plan_mission(spec, distributed=False)
    assert plan.extras["planning"]["completed"]
    assert violations(plan) == 0
    e_pos, e_head = kinematic_errors(plan)
    assert e_pos <= 1.0 and e_head <= 1.0, (e_pos, e_head)
    form = plan.extras["formation"]
    min_sep = form["min_separation_m"]
    assert min_sep == pytest.approx(0.5)  # half the smallest slot spacing, 1 m
    d = pair_distances(positions(plan))
    assert float(d.min()) >= min_sep - 1e-9
    # every shape was flown: at the end the structure holds the last shape exactly
    ids = [v.id for v in spec.vehicles]
    last = spec.task["shapes"][-1]["offsets"]
    sl = np.array([[last[i]["forward_m"], last[i]["right_m"]] for i in ids])
    i, j = np.triu_indices(len(ids), 1)
    d_last = np.hypot(*(sl[i] - sl[j]).T)
    np.testing.assert_allclose(d[-1], d_last, atol=1e-9)
    # the column change needed an intermediate shape (abreast -> column crosses)
    assert len(form["phases"]) >= len(spec.task["shapes"])
    assert [s["from_waypoint"] for s in plan.extras["offsets"]] == [0, 1, 2]
    # the progress reached 1 for every phase (phase index advanced to the last shape)
    assert form["reference"]["phase"][-1] == len(form["phases"]) - 1


def _shapes_of(spec):
    ids = [v.id for v in spec.vehicles]
    return [
        np.array([[s["offsets"][i]["forward_m"], s["offsets"][i]["right_m"]] for i in ids])
        for s in spec.task["shapes"]
    ]


@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(spec=random_formation(reconfigure=True, n_max=12))
def test_random_reconfigurations_are_feasible_and_separated(spec):
    try:
        prob = build_problem(spec)
    except ShapeChangeError:
        return  # refused at planning time, as documented (counted in the next test)
    res = run_centralised(prob)
    plan = prob.to_plan(res)
    assert violations(plan) == 0
    d = pair_distances(positions(plan))
    assert float(d.min()) >= prob.setup.min_separation - 1e-9
    w = (spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0)
    e_pos, e_head = kinematic_errors(plan, w)
    assert e_pos <= 1.0 and e_head <= 1.0, (e_pos, e_head)


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(spec=random_formation(reconfigure=True, n_max=8), seed=st.integers(0, 1000))
def test_adversarial_shape_changes_stay_feasible(spec, seed):
    try:
        base = build_problem(spec)
    except ShapeChangeError:
        return
    prob = AdversarialFormation(base.setup, seed)
    res = run_centralised(prob)
    plan = prob.to_plan(res)
    assert violations(plan) == 0
    assert float(pair_distances(positions(plan)).min()) >= prob.setup.min_separation - 1e-9


def test_most_random_shape_changes_are_plannable():
    """Every change between shapes that respect the separation can be sequenced safely."""
    rng = np.random.default_rng(5)
    ok = 0
    for _ in range(40):
        n = int(rng.integers(2, 12))
        cells = [rng.choice(49, n, replace=False) for _ in range(3)]
        shapes = [np.stack([c // 7, c % 7], 1).astype(float) * 10.0 for c in cells]
        try:
            plan_phases(shapes, [f"v{i}" for i in range(n)], 5.0)
            ok += 1
        except ShapeChangeError:
            pass
    assert ok == 40


def test_reconfiguration_spec_round_trip_through_builder():
    from planner.core.airframes import AIRFRAMES

    env = AIRFRAMES["c172p"].envelope
    a = np.array([[0.0, -50.0], [0.0, 50.0], [-60.0, 0.0]])
    b = np.array([[0.0, -100.0], [0.0, 100.0], [0.0, 0.0]])
    spec = make_spec(
        [env] * 3,
        a,
        v0=40.0,
        waypoints=[(1500.0, 0.0), (4000.0, 0.0)],
        dt=0.5,
        duration=300.0,
        cruise=40.0,
        acceptance=150.0,
        shapes=[(0, a), (1, b)],
    )
    plan = plan_mission(spec, distributed=False)
    assert plan.extras["planning"]["completed"]
    assert violations(plan) == 0
    p = positions(plan)[-1]
    assert np.hypot(*(p[1] - p[0])) == pytest.approx(200.0, abs=1e-6)
