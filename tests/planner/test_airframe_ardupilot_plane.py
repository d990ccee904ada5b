"""The ``ardupilot_plane`` airframe (issue 11): ArduPilot SITL's built-in ``plane``.

Three things must agree: the measurements of the real autopilot (sim/data/arduplane_plane.json,
written by ``python -m sim.measure_arduplane``), the curated envelope derived from them
(planner.core.airframes), and our JSBSim model of the same physics (sim/aircraft/ardupilot_plane).
Nothing here runs ArduPilot: the measurement is a script; these tests keep the three from
drifting apart and check that a mission naming the airframe validates, plans and trims.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _plans import example_plan

from mission.schema import load_mission
from planner.core.airframes import AIRFRAMES
from planner.core.atmosphere import eas_to_tas, tas_to_eas
from planner.core.frames import LocalFrame
from planner.core.spec import InitialState
from sim import measure_arduplane as ma
from sim.envelope_derive import alpha_sweep
from sim.fleet import model_root
from sim.vehicle import JsbsimVehicle
from tests._formation import violations

ROOT = Path(__file__).resolve().parents[2]
MEASURED = ROOT / "sim" / "data" / "arduplane_plane.json"
EXAMPLE = ROOT / "examples" / "formation_ardupilot_plane_3.yaml"
NAME = "ardupilot_plane"
#: the altitude the entry converts EAS to TAS at (home 510 m + the missions' ~80-100 m)
ALT_M = 600.0
ENV = AIRFRAMES[NAME].envelope


@pytest.fixture(scope="module")
def measured() -> dict[str, Any]:
    return json.loads(MEASURED.read_text())


def _turns(measured: dict[str, Any], bank: float) -> list[dict[str, Any]]:
    return [t for t in measured["turns"] if t["bank_cmd_deg"] == bank]


def test_measurement_file_is_a_real_run_of_the_real_autopilot(measured: dict[str, Any]) -> None:
    assert measured["format"] == ma.FORMAT
    assert measured["ardupilot"]["banner"].startswith("ArduPlane V4.7")
    assert measured["ardupilot"]["model"] == "plane"
    assert measured["date_utc"] and measured["speedup"] >= 1
    p = measured["params"]
    assert (p["AIRSPEED_MIN"], p["AIRSPEED_MAX"], p["ROLL_LIMIT_DEG"]) == (10.0, 30.0, 65.0)
    st = measured["stall"]
    assert st["repeats"] >= 3 and len(st["runs"]) == st["repeats"]
    assert st["v_stall_eas_mps"]["n"] == st["repeats"]
    # repeatable to a few tenths, and an elevator-limited 1-g slow-down (not a wing stall)
    assert st["v_stall_eas_mps"]["spread"] < 0.5
    for r in st["runs"]:
        assert r["v_stall_eas_mps"] <= r["v_at_elevator_stop_eas_mps"] + 0.05
        assert abs(r["load_factor_at_stall"] - 1.0) < 0.02
        assert r["alpha_at_stall_deg"] < 15.0
        assert r["pitch_target_at_stall_deg"] > r["pitch_at_stall_deg"]
    assert len(measured["turns"]) >= 12 and measured["speed"]["steps"] and measured["climb"]


def test_entry_is_derived_from_the_measurements(measured: dict[str, Any]) -> None:
    p = measured["params"]
    k = eas_to_tas(1.0, ALT_M)
    # stall: the highest measured 1-g stall speed (EAS) as TAS at 600 m, rounded up to 0.1 m/s
    vs = measured["stall"]["v_stall_eas_mps"]["max"]
    assert ENV.v_stall_mps == pytest.approx(math.ceil(vs * k * 10.0 - 1e-9) / 10.0)
    # minimum speed: the stall margin, and AIRSPEED_MIN (EAS) at the mission altitude
    assert ENV.v_min_mps >= 1.2 * ENV.v_stall_mps
    assert tas_to_eas(ENV.v_min_mps, ALT_M) >= p["AIRSPEED_MIN"]
    assert measured["speed"]["tecs_min"]["reached"]  # TECS held AIRSPEED_MIN level
    # maximum: AIRSPEED_MAX even at sea level (TAS >= EAS above it), and what TECS held
    steps = measured["speed"]["steps"]
    to_max = [s for s in steps if s["to_eas_mps"] == p["AIRSPEED_MAX"]]
    assert to_max and all(s["reached"] for s in to_max)
    assert ENV.v_max_mps <= p["AIRSPEED_MAX"]
    assert measured["speed"]["top_speed_full_throttle"]["eas_mps"] > p["AIRSPEED_MAX"]
    # bank: well inside ROLL_LIMIT_DEG, and every measured turn up to it held altitude
    assert math.degrees(ENV.bank_max_rad) <= p["ROLL_LIMIT_DEG"] - 15.0
    for t in measured["turns"]:
        if t["bank_cmd_deg"] <= math.degrees(ENV.bank_max_rad) + 1e-9:
            assert t["held"], t
    # radius: at least the tightest turn measured at bank_max at a TAS >= v_max
    fast = [
        t
        for t in _turns(measured, math.degrees(ENV.bank_max_rad))
        if t["tas_mean_mps"] >= ENV.v_max_mps
    ]
    assert fast
    assert ENV.r_min_m >= max(t["radius_m"] for t in fast)
    # rates: below what the autopilot achieved
    assert ENV.accel_max_mps2 < min(abs(s["accel_mean_10_90_mps2"]) for s in steps)
    assert ENV.climb_rate_max_mps < min(c["rate_mean_10_90_mps"] for c in measured["climb"])
    roll_in = [r for r in measured["roll"] if r["from_deg"] == 0.0]
    assert ENV.turn_accel_max_rps2 < min(r["turn_accel_max_rps2"] for r in roll_in)
    assert "sim/data/arduplane_plane.json" in AIRFRAMES[NAME].source
    assert ENV.v_min_mps < AIRFRAMES[NAME].cruise_mps < ENV.v_max_mps


def test_the_measured_turns_slip_so_r_min_is_wider_than_the_coordinated_radius(
    measured: dict[str, Any],
) -> None:
    # the physics (yaw damping Cn_r = -1 on unit inertia) makes every turn ~1.4x wider than
    # V^2 / (g tan phi); the coordinated formula would have given an r_min that cannot be flown
    for t in measured["turns"]:
        if t["held"]:
            assert 1.25 < t["radius_m"] / t["radius_coordinated_m"] < 1.6, t


def test_mission_naming_the_airframe_validates_plans_and_verifies(tmp_path: Path) -> None:
    spec = load_mission(EXAMPLE)
    assert {v.airframe for v in spec.vehicles} == {NAME}
    assert all(v.envelope == ENV for v in spec.vehicles)
    plan = example_plan(EXAMPLE)
    assert violations(plan) == 0
    assert plan.extras["planning"]["completed"]
    for vp in plan.vehicles:
        up = np.asarray(vp.track.up_m)
        assert up.max() - up[0] >= 30.0  # the climb of the first leg
        h = np.unwrap(vp.track.heading_rad)
        assert math.degrees(h.max() - h[0]) > 80.0  # the right turn
    out = tmp_path / "plan.json"
    for args in (
        ("validate", str(EXAMPLE)),
        ("plan", str(EXAMPLE), "-o", str(out)),
        ("verify", str(out)),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "mission", *args],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=120,
        )
        assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.sitl
def test_jsbsim_model_loads_trims_and_flies_a_turn(measured: dict[str, Any]) -> None:
    root = model_root(NAME)
    assert root is not None and Path(root, "aircraft", NAME, f"{NAME}.xml").is_file()
    alt = measured["test_alt_amsl_m"]
    origin = LocalFrame(46.9125, 7.499, 510.0)
    for eas in (10.0, 22.0, 30.0):
        v = JsbsimVehicle(
            NAME, InitialState(0, 0, alt - 510.0, 0, eas_to_tas(eas, alt)), origin, root_dir=root
        )
        if eas == 22.0:
            # the same throttle as ArduPilot's TECS at 22 m/s EAS (12 -> 22 step, settled)
            thr = [s for s in measured["speed"]["steps"] if s["to_eas_mps"] == 22.0]
            assert v.fdm["fcs/throttle-cmd-norm"] == pytest.approx(
                thr[0]["throttle_final_pct"] / 100.0, abs=0.04
            )
    v = JsbsimVehicle(NAME, InitialState(0, 0, 90.0, 0, 22.0), origin, root_dir=root)
    v.set_targets(roll_rad=math.radians(45.0))
    for _ in range(30):
        v.step(120)
        s = v.state()
        assert abs(s.up_m - 90.0) < 5.0 and abs(s.airspeed_mps - 22.0) < 1.0
    assert abs(math.degrees(s.roll_rad) - 45.0) < 2.0 and s.turn_rate_rps > 0.25


@pytest.mark.sitl
def test_jsbsim_model_reproduces_the_measured_aircraft(measured: dict[str, Any]) -> None:
    # the wing: SIM_Plane's published lift formula peaks at CLmax 3.25 at 23.5 deg
    sweep = alpha_sweep(NAME)
    assert sweep.cl_max == pytest.approx(3.250, abs=0.01)
    assert sweep.alpha_clmax_deg == pytest.approx(23.5, abs=0.3)
    assert sweep.mass_kg == pytest.approx(2.0) and sweep.wing_area_m2 == pytest.approx(0.45)
    # the 1-g slow-down flown the same way: elevator-limited at the real aircraft's speed
    st = measured["stall"]
    ours = ma.jsbsim_stall(measured["test_alt_amsl_m"])
    real_stop = st["v_at_elevator_stop_eas_mps"]["mean"]
    assert ours["v_at_elevator_stop_eas_mps"] == pytest.approx(real_stop, rel=0.03)
    assert ours["v_stall_eas_mps"] == pytest.approx(st["v_stall_eas_mps"]["mean"], rel=0.05)
    assert ours["v_mush_mean_eas_mps"] == pytest.approx(st["v_mush_mean_eas_mps"]["mean"], rel=0.03)
    assert ours["alpha_at_stall_deg"] == pytest.approx(st["alpha_at_stall_deg"]["mean"], abs=1.0)
    # a level turn at 45 deg: it slips too (our inner loop's rudder coordinates a little more)
    real = next(t for t in _turns(measured, 45.0) if t["airspeed_cmd_eas_mps"] == 22.0)
    turn = ma.jsbsim_turn(22.0, 45.0, measured["test_alt_amsl_m"])
    assert turn["held"]
    assert turn["radius_m"] == pytest.approx(real["radius_m"], rel=0.12)


def test_analysis_helpers_on_synthetic_data() -> None:
    a = np.linspace(0.0, 5.0, 200)
    n, e = 100.0 + 40.0 * np.cos(a), -30.0 + 40.0 * np.sin(a)
    cn, ce, r, rms = ma.fit_circle(n, e)
    assert (cn, ce, r) == pytest.approx((100.0, -30.0, 40.0)) and rms < 1e-9
    t = np.linspace(0.0, 10.0, 101)
    x = 2.0 * t
    assert ma.derivative(t, ma.smooth(t, x, 1.0), 1.0)[20:80] == pytest.approx(2.0)
    s = ma.spread([7.0, 7.2, 7.1, math.nan])
    assert s["n"] == 3 and s["spread"] == pytest.approx(0.2) and s["mean"] == pytest.approx(7.1)


def test_measure_script_without_the_binary_exits_2(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "sim.measure_arduplane", "--out", str(tmp_path / "x.json")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PATH": "/usr/bin:/bin", "SKYFORM_ARDUPLANE": str(tmp_path / "none")},
        timeout=60,
    )
    assert r.returncode == 2 and "not found" in r.stderr
    assert not (tmp_path / "x.json").exists()
