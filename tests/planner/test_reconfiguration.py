"""Formation reconfiguration (seed 000 ch. VII): smooth, feasible, separated shape changes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _plans import example_plan
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.schema import load_mission
from planner.core.envelope import Envelope
from planner.core.spec import InitialState, MissionSpec, VehicleSpec
from planner.core.virtual_structure import BLEND_D1_MAX, BLEND_D2_MAX, VSState, blend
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
    plan = example_plan(EXAMPLES / "reconfiguration_6.yaml", distributed=False)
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


def _robot_scale_change() -> MissionSpec:
    """The case hypothesis found for the adversarial test (kept in .hypothesis, stated here
    explicitly): two vehicles at ~0.25 m/s, r_min 0.011 m, accelerations of ~0.01-0.02 m/s^2,
    one shape change 0.2-0.3 m long starting at t = 0, dt 0.5 s."""

    def env(vmin: float, vmax: float, bank: float, acc: float, tacc: float) -> Envelope:
        return Envelope(
            v_stall_mps=0.0,
            v_min_mps=vmin,
            v_max_mps=vmax,
            bank_max_rad=bank,
            r_min_m=0.010937500000000001,
            accel_max_mps2=acc,
            turn_accel_max_rps2=tacc,
            flight_path_angle_max_rad=0.15,
            vertical_accel_max_mps2=1.0,
        )

    envs = (
        env(0.19615881579472988, 0.40215722809526633, 0.6608001920162649,
            0.010535571286719978, 0.04173209307317368),
        env(0.18097515421454335, 0.409380408066793, 0.9487018150970129,
            0.01958697909214809, 0.45088525189210343),
    )  # fmt: skip
    starts = ((3.8669027296192486, -1.1643666797133116), (3.422602760069911, -1.2803195897861004))
    vehicles = tuple(
        VehicleSpec(
            id=f"v{i}",
            sysid=i + 1,
            airframe="custom",
            envelope=envs[i],
            initial=InitialState(
                north_m=n, east_m=e, up_m=100.0, heading_rad=0.0, airspeed_mps=0.21875
            ),
            link=f"udpout:127.0.0.1:{15000 + i}",
        )
        for i, (n, e) in enumerate(starts)
    )

    def shape(k: int, o0: tuple[float, float], o1: tuple[float, float]) -> dict[str, Any]:
        offs = {f"v{i}": {"forward_m": a, "right_m": b} for i, (a, b) in enumerate((o0, o1))}
        return {"from_waypoint": k, "offsets": offs}

    task = {
        "type": "reconfiguration",
        "dt_s": 0.5,
        "duration_max_s": 50.0,
        "cruise_mps": 0.25,
        "acceptance_radius_m": 1.203125,
        "waypoints": [{"north_m": 3.765026973845605, "east_m": -1.1768239838383638}],
        "shapes": [
            shape(0, (0.10187575577364395, 0.012457304125052134),
                  (-0.3424242137756937, -0.10349560594773646)),
            shape(1, (-0.008947360893157702, 0.231725645355776),
                  (-0.3159123362054515, 0.2029513462048038)),
        ],
    }  # fmt: skip
    return MissionSpec(
        name="test",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=vehicles,
        wind=None,
        task=task,
    )


class _ReversingGoal(AdversarialFormation):
    """The adversarial goal, counting the steps at which it asks the shape change to run
    backwards (a shape acceleration that would make s' negative one step on)."""

    asked_reverse = 0

    def goal_rates(self, st: VSState) -> tuple[float, float, float]:
        out = super().goal_rates(st)
        self.asked_reverse += int(st.sd + out[2] * self.dt_s < 0.0)
        return out


def test_adversarial_goal_cannot_run_a_shape_change_backwards():
    """Regression (hypothesis, robot scale): the adversarial goal asked for a shape
    acceleration that made s' negative; it was offered as a candidate, accepted against a
    backup that assumed s' = 0 at the next sample, and at the next step the real backup
    (C = -s'/dt, bringing s' back up) broke member v0's heading consistency: the engine's
    'recursive feasibility broken'.  The candidates now keep s' >= 0 whatever the goal."""
    prob = _ReversingGoal(build_problem(_robot_scale_change()).setup, 0)
    res = run_centralised(prob)
    assert res.shared[-1].t == pytest.approx(prob.setup.duration_max)  # flew the whole time
    assert prob.asked_reverse > 0  # the goal really asked for it (else this proves nothing)
    assert min(s.sd for s in res.shared) >= 0.0  # ... and never got it
    plan = prob.to_plan(res)
    assert violations(plan) == 0
    assert float(pair_distances(positions(plan)).min()) >= prob.setup.min_separation - 1e-9


def test_kernel_verifies_the_shape_backup_that_is_flown():
    """For any shape acceleration C a candidate carries (s' one step on negative included),
    the sequence the members check is the one flown: sample k + 1 is the state the structure
    advances to, and the rest is the backup the problem will apply from there."""
    prob = build_problem(_robot_scale_change())
    kern = prob.kernel
    dt = prob.dt_s
    sd = 0.5 * prob.gamma[0] * dt
    st0 = replace(prob.initial_shared(), s=0.4, sd=sd)
    for c in (-3.0 * sd / dt, -sd / dt, 0.0, prob.gamma[0]):  # s' one step on: -2 sd .. > sd
        row = np.array([0.0, 0.0, c])
        seq = kern.sequences(st0, row[None])
        nxt = prob.advance(st0, row)
        assert seq["sd"][0, 1] == nxt.sd and seq["s"][0, 1] == nxt.s
        tail = kern.sequences(nxt, kern.backup(nxt)[None])
        assert seq["steady"][0] and tail["steady"][0]
        for key in ("sd", "s", "C"):
            flown, checked = tail[key][0], seq[key][0, 1:]
            j = min(flown.size, checked.size)
            np.testing.assert_allclose(checked[:j], flown[:j], rtol=1e-12, atol=1e-15)
            # past the shorter horizon both are the frozen steady state
            assert np.all(checked[j:] == checked[j - 1]) and np.all(flown[j:] == flown[j - 1])
