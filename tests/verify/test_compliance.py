"""Flown-compliance verifier (mission.verify.flown) on real JSBSim flights and on plain arrays.

The flights are flown once per session by the sim.vehicle inner loop: a c172p at 60 KCAS
commanded to turn at 20 deg/s (an accelerated stall, see shared/reference/jsbsim.md) and a
standard-rate turn (3 deg/s) at 90 KCAS, which is well inside the envelope.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mission.verify.flown import (
    EXIT_COMPLIANT,
    EXIT_VIOLATION,
    ComplianceLimits,
    FlownSeries,
    track_curvature,
    verify_flight,
)
from planner.core.frames import KT_MPS, LocalFrame
from planner.core.spec import InitialState
from sim.envelope_derive import airframe_limits

ORIGIN = LocalFrame(47.0, 8.0, 300.0)


def _fly(kcas: float, turn_dps: float, seconds: float, model: str = "c172p") -> FlownSeries:
    from sim.vehicle import JsbsimVehicle

    v_true = kcas * KT_MPS * 1.015  # 300 m AMSL: true airspeed ~1.5 % above calibrated
    v = JsbsimVehicle(model, InitialState(0.0, 0.0, 0.0, 0.0, v_true), ORIGIN)
    v.set_targets(turn_rate_rps=math.radians(turn_dps), airspeed_mps=v_true, altitude_m=300.0)
    states = [v.state()]
    for _ in range(int(seconds * 10)):  # 10 Hz samples, like a telemetry stream
        v.step(12)
        states.append(v.state())
    return FlownSeries.from_states(states)


@pytest.fixture(scope="session")
def stall_flight() -> FlownSeries:
    return _fly(60.0, 20.0, 20.0)


@pytest.fixture(scope="session")
def standard_rate_flight() -> FlownSeries:
    return _fly(90.0, 3.0, 40.0)


@pytest.fixture(scope="session")
def c172p_limits() -> ComplianceLimits:
    return ComplianceLimits.from_envelope(*airframe_limits("c172p"))


@pytest.mark.sitl
def test_c172p_steep_slow_turn_is_flagged_as_stall(
    stall_flight: FlownSeries, c172p_limits: ComplianceLimits
) -> None:
    r = verify_flight(stall_flight, c172p_limits)
    assert r.exit_code == EXIT_VIOLATION and not r.compliant
    # the stall itself: the model's flag, alpha past alpha at CLmax, and speed below k Vs sqrt(n)
    assert not r.checks["stall_flag"].ok
    assert not r.checks["alpha"].ok
    assert not r.checks["stall_speed"].ok
    # worst margins carry times inside the flight
    for c in r.checks.values():
        assert stall_flight.t_s[0] <= c.t_worst_s <= stall_flight.t_s[-1]
    first = r.checks["stall_flag"].violations[0][0]
    assert 0.0 < first < 20.0


@pytest.mark.sitl
def test_standard_rate_turn_passes(
    standard_rate_flight: FlownSeries, c172p_limits: ComplianceLimits
) -> None:
    r = verify_flight(standard_rate_flight, c172p_limits)
    assert r.exit_code == EXIT_COMPLIANT, r.lines()
    assert all(c.applied for c in r.checks.values())  # the simulator gives every channel
    # margins are real numbers, not vacuous: speed margin well above 0 but below V itself
    assert 5.0 < r.checks["stall_speed"].worst_margin < 47.0
    # flown radius (track curvature) ~ V / omega = 47 m/s / 3 deg/s = 897 m
    s = standard_rate_flight
    k = track_curvature(s.t_s, s.north_m, s.east_m)
    steady = s.t_s > 10.0
    r_flown = 1.0 / np.median(k[steady])
    r_expect = np.median(s.airspeed_mps[steady] / s.turn_rate_rps[steady])
    assert abs(r_flown - r_expect) / r_expect < 0.03


@pytest.mark.sitl
def test_tighter_limits_catch_the_same_turn(
    standard_rate_flight: FlownSeries, c172p_limits: ComplianceLimits
) -> None:
    from dataclasses import replace

    # the verifier can fail: the same flight against r_min 1200 m and a 10 deg bank limit
    r = verify_flight(
        standard_rate_flight, replace(c172p_limits, r_min_m=1200.0, bank_max_rad=math.radians(10))
    )
    assert r.exit_code == EXIT_VIOLATION
    assert set(r.violated) == {"turn_radius", "bank"}
    assert r.checks["turn_radius"].worst_margin < -250.0


# --- arrays (what a tlog reader hands over) ---------------------------------------------------


def _circle(
    radius: float, v: float, seconds: float, hz: float, wind: tuple[float, float] = (0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(0.0, seconds, 1.0 / hz)
    w = v / radius
    north = radius * np.sin(w * t) + wind[0] * t
    east = radius * (1 - np.cos(w * t)) + wind[1] * t
    return t, north, east


def test_radius_from_noisy_track_with_wind() -> None:
    rng = np.random.default_rng(1)
    t, n, e = _circle(300.0, 25.0, 120.0, 5.0, wind=(6.0, -4.0))
    n = n + rng.normal(0.0, 1.0, n.size)  # GPS-like 1 m noise
    e = e + rng.normal(0.0, 1.0, e.size)
    k_air = track_curvature(t, n, e, 6.0, -4.0, window_s=3.0)
    k_ground = track_curvature(t, n, e, window_s=3.0)
    core = (t > 5) & (t < 115)
    assert abs(1.0 / np.median(k_air[core]) - 300.0) < 15.0
    # without the wind correction the ground track's curvature swings by tens of percent
    rg = 1.0 / k_ground[core]
    assert rg.max() / rg.min() > 1.5


def test_synthetic_checks_and_durations() -> None:
    t = np.arange(0.0, 30.0, 0.1)
    n_ = t * 20.0
    lim = ComplianceLimits(v_stall_mps=10.0, alpha_clmax_rad=math.radians(12), r_min_m=50.0)
    v = np.full_like(t, 20.0)
    v[100:103] = 10.0  # a 0.2 s dip below k Vs: shorter than min_duration, not a violation
    elev = np.zeros_like(t)
    climb = np.zeros_like(t)
    elev[200:250] = -1.0  # full up elevator with 2 m/s sink for 5 s: the mushing stall
    climb[200:250] = -2.0
    s = FlownSeries.from_arrays(
        t, n_, 0.0, v, elevator_norm=elev, climb_rate_mps=climb, roll_rad=0.0, alpha_rad=0.05
    )
    r = verify_flight(s, lim)
    assert r.checks["stall_speed"].ok
    assert r.checks["stall_speed"].worst_margin < 0  # seen, but too short to count
    assert not r.checks["elevator_sink"].ok
    a, b, _ = r.checks["elevator_sink"].violations[0]
    assert a == pytest.approx(23.0, abs=0.15) and b == pytest.approx(24.9, abs=0.15)
    assert not r.checks["stall_flag"].applied  # no flag channel: reported n/a, not failed
    assert r.checks["alpha"].ok and r.checks["bank"].ok and r.checks["turn_radius"].ok
    assert r.violated == ["elevator_sink"]
    assert r.to_dict()["exit_code"] == EXIT_VIOLATION


def test_rejects_bad_arrays() -> None:
    with pytest.raises(ValueError):
        FlownSeries.from_arrays([0.0, 0.0], [0, 1], [0, 1], [20, 20])
    with pytest.raises(ValueError):
        FlownSeries.from_arrays([0.0, 1.0, 2.0], [0, 1], [0, 1, 2], 20.0)


@pytest.mark.sitl
def test_uav_power_off_pitch_up_stalls_observably() -> None:
    from sim.envelope_derive import model_root
    from sim.vehicle import JsbsimVehicle

    v = JsbsimVehicle(
        "skywalker_x8",
        InitialState(0.0, 0.0, 0.0, 0.0, 14.0),
        ORIGIN,
        root_dir=model_root("skywalker_x8"),
    )
    v.set_targets(pitch_rad=math.radians(15.0), throttle_norm=0.0)  # hold a 15 deg pitch, idle
    states = [v.state()]
    for _ in range(120):
        v.step(12)
        states.append(v.state())
    lim = ComplianceLimits.from_envelope(*airframe_limits("skywalker_x8"))
    r = verify_flight(FlownSeries.from_states(states), lim)
    assert r.exit_code == EXIT_VIOLATION
    assert not r.checks["stall_flag"].ok and not r.checks["alpha"].ok
    assert r.checks["turn_radius"].ok and r.checks["bank"].ok  # wings level throughout


@pytest.mark.sitl
def test_geodetic_input_matches_local(standard_rate_flight: FlownSeries) -> None:
    # a tlog gives lat/lon: convert through the mission origin and get the same radius
    s = standard_rate_flight
    geo = [ORIGIN.to_geodetic(n, e, 300.0) for n, e in zip(s.north_m, s.east_m, strict=True)]
    lat, lon, alt = (np.array(c) for c in zip(*geo, strict=True))
    g = FlownSeries.from_geodetic(s.t_s, lat, lon, alt, ORIGIN, s.airspeed_mps, cas_mps=None)
    assert np.max(np.hypot(g.north_m - s.north_m, g.east_m - s.east_m)) < 0.01
    k1 = track_curvature(s.t_s, s.north_m, s.east_m)
    k2 = track_curvature(g.t_s, g.north_m, g.east_m)
    assert np.nanmax(np.abs(k1 - k2)) < 1e-6


@pytest.mark.sitl
def test_radius_check_is_wind_corrected_on_a_flown_turn(c172p_limits: ComplianceLimits) -> None:
    from dataclasses import replace

    from planner.core.spec import WindSpec
    from sim.vehicle import JsbsimVehicle

    v_true = 90.0 * KT_MPS * 1.015
    wind = WindSpec(north_mps=12.0, east_mps=0.0)
    v = JsbsimVehicle("c172p", InitialState(0.0, 0.0, 0.0, 0.0, v_true), ORIGIN, wind=wind)
    v.set_targets(turn_rate_rps=math.radians(3.0), airspeed_mps=v_true, altitude_m=300.0)
    states = [v.state()]
    for _ in range(1300):  # 130 s: more than a full circle, up- and downwind legs
        v.step(12)
        states.append(v.state())
    s = FlownSeries.from_states(states)
    lim = replace(c172p_limits, r_min_m=800.0)  # the air-relative radius is ~900 m
    assert verify_flight(s, lim).checks["turn_radius"].ok
    # the same positions without the wind: the upwind leg's ground track curls to ~600 m
    no_wind = replace(s, wind_north_mps=np.zeros_like(s.t_s), wind_east_mps=np.zeros_like(s.t_s))
    r = verify_flight(no_wind, lim)
    assert not r.checks["turn_radius"].ok
    assert r.checks["turn_radius"].worst_margin < -100.0


@pytest.mark.sitl
def test_same_slow_speed_with_a_gentle_turn_passes(c172p_limits: ComplianceLimits) -> None:
    # 60 KCAS itself is fine (1.29 Vs): it is the 20 deg/s demand that stalls, not the speed
    r = verify_flight(_fly(60.0, 3.0, 20.0), c172p_limits)
    assert r.exit_code == EXIT_COMPLIANT, r.lines()
    assert r.checks["stall_speed"].worst_margin > 2.0


def test_airspeed_below_v_min_is_a_violation_even_with_stall_margin_left() -> None:
    from planner.core.airframes import airframe

    env = airframe("c172p").envelope  # v_min 30, Vs 24: 1.1 Vs = 26.4
    lim = ComplianceLimits.from_envelope(env)
    assert lim.v_min_mps == env.v_min_mps
    t = np.arange(0.0, 20.0, 0.1)
    v = np.full_like(t, 35.0)
    v[50:60] = 28.0  # 1 s under v_min, still above the stall floor
    s = FlownSeries.from_arrays(t, np.cumsum(v) * 0.1, 0.0, v, roll_rad=0.0)
    r = verify_flight(s, lim)
    assert r.checks["stall_speed"].ok
    assert r.violated == ["airspeed_min"]
    a, b, worst = r.checks["airspeed_min"].violations[0]
    assert b == pytest.approx(5.9, abs=0.11)
    assert a == pytest.approx(5.0, abs=0.11) and worst == pytest.approx(-2.0)
    # the check is off without a v_min (a bare stall check), and a short dip does not count
    assert "airspeed_min" not in verify_flight(s, ComplianceLimits(v_stall_mps=24.0)).checks
    v[50:60] = 35.0
    v[50:53] = 28.0
    assert verify_flight(FlownSeries.from_arrays(t, 0.0, 0.0, v), lim).checks["airspeed_min"].ok
