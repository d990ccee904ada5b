"""Formation altitude changes (planner.core.vertical and the rigid/reconfiguration plans' up_m)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.core.airframes import airframe
from planner.core.vertical import altitude_profile, vertical_limits

ROOT = Path(__file__).resolve().parents[2]


@settings(max_examples=60, deadline=None)
@given(
    z0=st.floats(0, 500),
    dz=st.floats(-200, 200),
    c_max=st.floats(0.2, 5.0),
    a_max=st.floats(0.05, 2.0),
    dt=st.sampled_from([0.1, 0.25, 0.5, 1.0]),
)
def test_profile_respects_its_limits_and_arrives(z0, dz, c_max, a_max, dt):
    t = np.arange(0.0, 4 * abs(dz) / c_max + 4 * c_max / a_max + 60.0, dt)
    z, c = altitude_profile(t, np.full(t.size, z0 + dz), z0, c_max, a_max)
    assert z[0] == z0 and c[0] == 0.0
    assert np.all(np.abs(c) <= c_max * (1 + 1e-9))
    assert np.all(np.abs(np.diff(c)) <= a_max * dt * (1 + 1e-9) + 1e-12)
    mean = np.diff(z) / dt  # what skyform verify sees: mean rates per step
    assert np.all(np.abs(mean) <= c_max * (1 + 1e-9))
    assert np.all(np.abs(np.diff(mean)) <= a_max * dt * (1 + 1e-6) + 1e-9)
    # never past the target, and there in the end
    lo, hi = min(z0, z0 + dz), max(z0, z0 + dz)
    assert np.all(z >= lo - 1e-6) and np.all(z <= hi + 1e-6)
    assert z[-1] == pytest.approx(z0 + dz, abs=0.05)


def test_a_new_target_mid_climb_turns_around_within_the_limits():
    t = np.arange(0.0, 120.0, 0.5)
    tgt = np.where(t < 20.0, 100.0, 40.0)
    z, c = altitude_profile(t, tgt, 50.0, 2.0, 0.3)
    assert np.all(np.abs(np.diff(c)) <= 0.3 * 0.5 + 1e-12)
    assert z.max() < 100.0 and z[-1] == pytest.approx(40.0, abs=0.05)


def test_limits_are_the_tightest_member_times_the_fraction():
    c172 = airframe("c172p").envelope
    x8 = airframe("skywalker_x8").envelope
    c, a = vertical_limits([c172, x8], 0.5)
    want_c = min(
        min(e.climb_rate_max_mps, e.v_min_mps * math.sin(e.flight_path_angle_max_rad))
        for e in (c172, x8)
    )
    assert c == pytest.approx(0.5 * want_c)
    assert a == pytest.approx(0.5 * min(c172.vertical_accel_max_mps2, x8.vertical_accel_max_mps2))
    with pytest.raises(ValueError):
        vertical_limits([c172], 0.0)


def _mission(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(text)
    return p


def _climbing_formation(second_up: str = "up_m: 340") -> str:
    src = (ROOT / "examples" / "formation_c172p_4.yaml").read_text()
    return src.replace(
        "    - {north_m: 4000, east_m: 0}      # 90 degree right turn here",
        f"    - {{north_m: 4000, east_m: 0, {second_up}}}",
    )


def test_rigid_formation_climbs_as_a_whole_and_verifies_in_3d(tmp_path):
    from mission.schema import load_mission
    from mission.verify.plan import verify_plan
    from planner.engine.registry import plan_mission

    plan = plan_mission(load_mission(_mission(tmp_path, _climbing_formation())))
    ups = np.stack([vp.track.up_m for vp in plan.vehicles])
    assert np.allclose(ups[:, 0], 300.0) and np.allclose(ups[:, -1], 340.0, atol=0.05)
    assert np.allclose(ups - ups[0], 0.0)  # every member climbs together
    verdict = verify_plan(plan)
    assert verdict.ok, verdict.table()
    rows = {w.name for t in verdict.tracks for w in t.envelope}
    assert {"climb", "flight_path", "vertical_accel"} <= rows


def test_level_formation_plans_stay_level(tmp_path):
    from mission.schema import load_mission
    from planner.engine.registry import plan_mission

    src = (ROOT / "examples" / "formation_c172p_4.yaml").read_text()
    plan = plan_mission(load_mission(_mission(tmp_path, src)))
    assert all(np.all(vp.track.up_m == 300.0) for vp in plan.vehicles)


def test_a_climb_longer_than_the_legs_is_refused_at_planning(tmp_path):
    from mission.commands.sim import plan_or_fail
    from mission.errors import InputError
    from mission.schema import load_mission

    text = _climbing_formation("up_m: 1500").replace(
        "    - {north_m: 4000, east_m: 2000}\n    - {north_m: 4000, east_m: 4000}\n", ""
    )
    spec = load_mission(_mission(tmp_path, text))
    with pytest.raises(InputError) as e:
        plan_or_fail(spec, "m.yaml")
    assert "short of the last altitude" in str(e.value)


def test_reconfiguration_waypoints_take_an_altitude_too(tmp_path):
    from mission.schema import load_mission
    from planner.engine.registry import plan_mission

    src = (ROOT / "examples" / "reconfiguration_6.yaml").read_text()
    spec = load_mission(_mission(tmp_path, src))
    wps = list(spec.task["waypoints"])
    assert all(w.get("up_m") is None for w in wps)
    plan = plan_mission(spec)
    assert all(np.ptp(vp.track.up_m) == 0.0 for vp in plan.vehicles)


def test_leader_follower_refuses_an_altitude_it_would_ignore(tmp_path):
    import subprocess
    import sys

    src = (ROOT / "examples" / "leader_follower_c172p_5.yaml").read_text()
    import yaml

    doc = yaml.safe_load(src)
    doc["mission"]["waypoints"][0]["up_m"] = 400.0
    p = _mission(tmp_path, yaml.safe_dump(doc, sort_keys=False))
    r = subprocess.run(
        [sys.executable, "-m", "mission", "validate", str(p)], capture_output=True, text=True
    )
    assert r.returncode == 2
    assert "mission.waypoints.0.up_m" in r.stderr and "flies level" in r.stderr
