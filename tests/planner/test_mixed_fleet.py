"""Heterogeneous fleets (issue 7 item 3): the team's speed band and turn rate come from every
member's envelope; members without a common speed are rejected naming them."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from _cli import run_cli
from _plans import example_plan
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.schema import load_mission
from planner.core.airframes import airframe
from planner.core.fleet import common_speed_band, no_common_speed, straight_band
from planner.core.virtual_structure import formation_turn_rate_limit
from planner.engine.problem import InfeasibleStartError
from planner.engine.registry import plan_mission
from planner.problems.rigid_formation.problem import build_rigid_formation
from tests._formation import kinematic_errors, make_spec, rigid_residual, violations

ROOT = Path(__file__).resolve().parents[2]
FEASIBLE = ROOT / "examples" / "mixed_fleet_3.yaml"
REJECTED = ROOT / "examples" / "rejected" / "mixed_fleet_3_no_common_speed.yaml"

CUB = airframe("J3Cub").envelope
X8 = airframe("skywalker_x8").envelope
C172 = airframe("c172p").envelope


_cli = run_cli


def test_default_airframes_bands_and_their_intersection() -> None:
    assert straight_band(C172) == (30.0, 55.0)
    assert straight_band(CUB) == (20.0, 30.0)
    assert straight_band(X8) == (12.0, 24.0)
    assert common_speed_band([CUB, X8]) == (20.0, 24.0)
    lo, hi = common_speed_band([C172, CUB, X8])
    assert lo > hi  # no formation of all three exists
    # the stall floor counts, not only v_min: a v_min below 1.2 Vs is not a straight speed
    assert straight_band(X8.with_overrides(v_min_mps=11.3))[0] == pytest.approx(11.3)


def test_no_common_speed_names_the_members_and_their_bands() -> None:
    msg = no_common_speed(["a", "b", "c"], ["c172p", "J3Cub", "skywalker_x8"], [C172, CUB, X8])
    assert msg is not None and "\n" not in msg
    assert "'a' (c172p, >= 30 m/s)" in msg and "'c' (skywalker_x8, <= 24 m/s)" in msg
    assert "b (J3Cub) [20, 30]" in msg
    assert no_common_speed(["b", "c"], ["J3Cub", "skywalker_x8"], [CUB, X8]) is None


def test_rejected_example_exits_2_with_one_line_naming_the_vehicles(tmp_path: Path) -> None:
    for verb in (("validate", str(REJECTED)), ("plan", str(REJECTED), "-o", str(tmp_path / "p"))):
        r = _cli(*verb)
        assert r.returncode == 2, r.stdout + r.stderr
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1, r.stderr
        line = lines[0]
        assert "share no common feasible speed" in line
        assert "'cessna' (c172p, >= 30 m/s)" in line and "'x8' (skywalker_x8, <= 24 m/s)" in line
        assert "cub (J3Cub) [20, 30]" in line
    assert not (tmp_path / "p").exists()


def test_planner_rejects_a_fleet_without_common_speed_built_in_code() -> None:
    slots = np.array([[0.0, 0.0], [-50.0, -50.0]])
    spec = make_spec(
        [C172, X8],
        slots,
        v0=28.0,
        waypoints=[(2000.0, 0.0)],
        dt=0.5,
        duration=100.0,
        cruise=28.0,
        acceptance=100.0,
    )
    with pytest.raises(InfeasibleStartError, match="share no common feasible speed"):
        build_rigid_formation(spec)


def test_feasible_example_plans_admissibly_and_verifies(tmp_path: Path) -> None:
    spec = load_mission(FEASIBLE)
    assert {v.airframe for v in spec.vehicles} == {"J3Cub", "skywalker_x8"}
    plan = example_plan(FEASIBLE)
    assert violations(plan) == 0
    e_pos, e_head = kinematic_errors(plan)
    assert e_pos <= 1.0 and e_head <= 1.0
    off = spec.task["offsets"]
    slots = np.array([[off[v.id]["forward_m"], off[v.id]["right_m"]] for v in spec.vehicles])
    assert rigid_residual(plan, slots) < 1e-6
    st_ = plan.extras["planning"]
    assert st_["completed"]
    # the structure flew inside the common band [20, 24] m/s (the members inside their own
    # bands: zero violations above) and the team turned at the corner
    ref = np.array(plan.extras["formation"]["reference"]["airspeed_mps"])
    assert np.all(ref >= 20.0) and np.all(ref <= 24.0)
    h = np.unwrap(plan.vehicles[0].track.heading_rad)
    assert math.degrees(h.max() - h[0]) > 60.0
    out = tmp_path / "plan.json"
    r = _cli("plan", str(FEASIBLE), "-o", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    r = _cli("verify", str(out))
    assert r.returncode == 0 and "COMPLIANT" in r.stdout, r.stdout + r.stderr


def test_outer_and_inner_members_limit_the_turn_with_their_own_envelopes() -> None:
    """In a steady turn U at structure speed V the member at right offset b flies V - b U: the
    limit is where the outer (faster) member reaches ITS v_max or the inner one ITS stall floor
    at the load factor; swapping airframes between the sides changes the limit accordingly."""
    v = 22.0
    a = np.array([26.7, -13.3, -13.3])
    b = np.array([0.0, -40.0, 40.0])
    u = formation_turn_rate_limit([CUB, X8, X8], a, b, v)
    assert u > 0
    # at the limit every member is inside its band; just above it one of them is not
    for scale, inside in ((1.0, True), (1.01, False)):
        uu = u * scale
        ok = True
        for env, ai, bi in zip([CUB, X8, X8], a, b, strict=True):
            for sgn in (1.0, -1.0):
                vi = math.hypot(v - bi * sgn * uu, ai * sgn * uu)
                ok &= float(env.speed_min(uu)) <= vi <= env.v_max_mps
                ok &= abs(uu) <= float(env.turn_rate_max(vi)) + 1e-12
        assert ok == inside, (scale, u)
    # the outer X8 at 22 + 40 U <= 24 bounds it (J3Cub allows 30): about 2 / 40 rad/s
    assert u == pytest.approx(2.0 / math.hypot(40.0, 13.3), rel=0.05)
    # Cubs on the wings: their v_max 30 m/s frees the outer side, and now the inner Cub's floor
    # (v_min 20 m/s, stall at the load factor) limits the turn: V - 40 U >= 20
    u2 = formation_turn_rate_limit([X8, CUB, CUB], a, b, v)
    over = 1.01 * u2
    assert math.hypot(v - 40.0 * over, 13.3 * over) < float(CUB.speed_min(over))
    assert math.hypot(v + 40.0 * over, 13.3 * over) < CUB.v_max_mps


@st.composite
def mixed_fleets(draw):
    n = draw(st.integers(2, 5))
    kinds = [draw(st.sampled_from(["J3Cub", "skywalker_x8"])) for _ in range(n)]
    envs = []
    for k in kinds:
        env = airframe(k).envelope
        if draw(st.booleans()):  # an override inside what the model flies
            if k == "J3Cub":
                env = env.with_overrides(v_min_mps=draw(st.floats(19.5, 21.0)))
            else:
                env = env.with_overrides(v_max_mps=draw(st.floats(22.0, 25.0)))
        envs.append(env)
    lo, hi = common_speed_band(envs)
    v0 = draw(st.floats(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo)))
    spacing = draw(st.floats(20.0, 60.0))
    side = math.ceil(math.sqrt(n))
    slots = np.array([[-(k // side) * spacing, (k % side) * spacing] for k in range(n)])
    turn = draw(st.floats(-math.pi / 2, math.pi / 2))
    leg = draw(st.floats(300.0, 800.0))
    wps = [(leg, 0.0), (leg + 1500.0 * math.cos(turn), 1500.0 * math.sin(turn))]
    return make_spec(
        envs,
        slots,
        v0=v0,
        waypoints=wps,
        dt=draw(st.sampled_from([0.5, 1.0])),
        duration=200.0,
        cruise=draw(st.floats(lo, hi)),
        acceptance=100.0,
    ), kinds


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mixed_fleets())
def test_random_mixed_fleets_plan_with_zero_violations(case) -> None:
    spec, _ = case
    plan = plan_mission(spec, distributed=False)
    assert violations(plan) == 0
    e_pos, e_head = kinematic_errors(plan)
    assert e_pos <= 1.0 and e_head <= 1.0
    lo, hi = common_speed_band([v.envelope for v in spec.vehicles])
    ref = np.array(plan.extras["formation"]["reference"]["airspeed_mps"])
    assert np.all(ref >= lo - 1e-9) and np.all(ref <= hi + 1e-9)
