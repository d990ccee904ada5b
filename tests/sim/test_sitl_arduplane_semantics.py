"""ArduPlane personality rules that need long flights or odd states, flown in-process in lockstep
(no UDP, no pacing): missions in AUTO, the extra modes, GCS failsafe actions, parameter writes.
The wire-level behaviour is checked against the real ArduPlane in test_conformance_ardupilot."""

from __future__ import annotations

import math

import pytest

from sim.fleet import Fleet
from sim.personality import (
    ACRO,
    AUTO,
    AUTOLAND,
    FBWA,
    GUIDED,
    LOITER,
    RTL,
    TAKEOFF,
    ArduPlane,
    Command,
    MissionItem,
)
from tests._sitl import ORIGIN, one_vehicle_spec

REL = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT


@pytest.fixture
def fleet():
    f = Fleet(one_vehicle_spec())
    yield f
    f.close()


def _plane(fleet: Fleet) -> ArduPlane:
    p = fleet.vehicles[0].personality
    assert isinstance(p, ArduPlane)
    return p


def _item(seq: int, cmd: int, *params: float, north: float = 0.0, east: float = 0.0,
          up: float = 300.0, fleet: Fleet) -> MissionItem:  # fmt: skip
    lat, lon, _ = fleet.vehicles[0].vehicle.origin.to_geodetic(north, east, 0.0)
    p = (list(params) + [0.0] * 4)[:4]
    located = cmd in (16, 17, 18, 19, 22)
    x, y = (round(lat * 1e7), round(lon * 1e7)) if located else (0, 0)
    return MissionItem(seq, REL, cmd, 0, 1, tuple(p), x, y, up if located else 0.0)  # type: ignore[arg-type]


def test_auto_flies_waypoints_jumps_loiters_and_ends_in_rtl(fleet):
    p = _plane(fleet)
    items = [
        _item(0, 16, fleet=fleet),
        _item(1, 16, north=1500.0, fleet=fleet),
        _item(2, 16, north=1500.0, east=1500.0, fleet=fleet),
        _item(3, 177, 1, 1, fleet=fleet),  # back to 1 once
        _item(4, 18, 1, 0, 400, north=0.0, east=1500.0, up=350.0, fleet=fleet),  # 1 turn
        _item(5, 20, fleet=fleet),
    ]
    p.mission_replace(items, 0.0)
    assert p.mission_count() == 6 and p.mission_item(0).x == round(ORIGIN["lat_deg"] * 1e7)
    assert p.mission_item(5).frame == 0  # no location: stored with frame 0
    assert p.set_mode(AUTO, 0.0)
    reached: list[int] = []
    for _ in range(900):  # up to 450 s
        fleet.step_until(fleet.time_s + 0.5)
        reached += p.pop_reached()
        if p.mode != AUTO:
            break
    texts = [t for _, t in p.pop_statustexts()]
    assert reached == [1, 2, 1, 2, 4], (reached, texts)
    assert "Mission: 3 Jump 1/1" in texts and "Mission: 5 RTL" in texts
    assert p.mode == RTL
    s = fleet.vehicles[0].vehicle.state()
    assert s.alt_m > ORIGIN["alt_m"] + 330  # the loiter item's 350 m was flown
    st = p.mission_status()
    assert (st.total, st.in_mission_mode) == (5, 0)


def test_loiter_time_item_waits_on_the_circle(fleet):
    p = _plane(fleet)
    p.mission_replace(
        [_item(0, 16, fleet=fleet), _item(1, 19, 30, 0, 400, north=600.0, fleet=fleet)], 0.0
    )
    p.set_mode(AUTO, 0.0)
    t_done = None
    for _ in range(400):
        fleet.step_until(fleet.time_s + 0.5)
        if p.pop_reached():
            t_done = fleet.time_s
            break
    assert t_done is not None and t_done > 30.0
    fleet.step_until(fleet.time_s + 1.0)
    assert p.mode == RTL  # nothing left: "Mission complete, changing mode to RTL"
    assert "Mission complete, changing mode to RTL" in [t for _, t in p.pop_statustexts()]


def test_auto_without_mission_and_clear_rules(fleet):
    p = _plane(fleet)
    assert p.mission_clear(0.0) and p.mission_count() == 0  # home leaves the store too
    assert p.mission_item(0).command == 16  # but still reads as home
    p.set_mode(AUTO, 0.0)
    fleet.step_until(0.5)
    assert p.mode == RTL
    p.mission_replace([_item(0, 16, fleet=fleet), _item(1, 17, north=3000.0, fleet=fleet)], 1.0)
    p.set_mode(AUTO, 1.0)
    fleet.step_until(2.0)
    assert p.mission_status().state == 3  # active
    assert not p.mission_clear(2.0)  # refused while it runs
    p.set_mode(LOITER, 2.0)
    assert p.mission_status().state == 4  # paused
    assert p.mission_clear(2.0)


def test_takeoff_below_tkoff_alt_climbs_then_loiters(fleet):
    p = _plane(fleet)
    assert p.set_param("TKOFF_ALT", 340.0)
    p.set_mode(TAKEOFF, 0.0)
    for _ in range(120):
        fleet.step_until(fleet.time_s + 0.5)
        if not p._climbing:
            break
    s = fleet.vehicles[0].vehicle.state()
    assert s.alt_m - ORIGIN["alt_m"] > 338.0
    assert any(t.startswith("Takeoff complete") for _, t in p.pop_statustexts())
    p.set_mode(FBWA, fleet.time_s)
    p.set_param("TKOFF_ALT", 200.0)
    p.set_mode(TAKEOFF, fleet.time_s)  # now above: loiters at once
    assert "Above TKOFF alt - loitering" in [t for _, t in p.pop_statustexts()]


def test_acro_holds_its_entry_bank_and_autoland_descends_home(fleet):
    p = _plane(fleet)
    v = fleet.vehicles[0].vehicle
    p.set_mode(GUIDED, 0.0)
    while fleet.time_s < 6.0:  # a 20 degree roll override, refreshed as a stream would
        p._forced_roll, p._forced_roll_t = math.radians(20), fleet.time_s
        fleet.step_until(fleet.time_s + 0.5)
    p.set_mode(ACRO, fleet.time_s)
    fleet.step_until(20.0)
    assert abs(math.degrees(v.state().roll_rad) - 20.0) < 3.0
    p.set_mode(AUTOLAND, fleet.time_s)
    fleet.step_until(120.0)
    s = v.state()
    want = ORIGIN["alt_m"] + p.params["AUTOLAND_WP_ALT"]
    assert s.alt_m < ORIGIN["alt_m"] + 200 and abs(s.alt_m - want) < 150, s.alt_m
    assert math.hypot(s.north_m, s.east_m) < 4000


@pytest.mark.parametrize(
    ("mode", "action", "after"),
    [(GUIDED, 0, GUIDED), (FBWA, 0, RTL), (LOITER, 0, RTL), (GUIDED, 1, RTL), (RTL, 0, RTL),
     (GUIDED, 4, AUTO), (FBWA, 2, FBWA)],
)  # fmt: skip
def test_gcs_failsafe_action_table(fleet, mode, action, after):
    p = _plane(fleet)
    p.set_param("FS_LONG_ACTN", action)
    p.set_mode(mode, 0.0)
    p.set_param("FS_GCS_ENABL", 1)
    fleet.step_until(4.5)  # no heartbeat since boot: on after FS_LONG_TIMEOUT (5 s)
    assert not p._gcs_failsafe
    fleet.step_until(5.5)
    assert p._gcs_failsafe and p.heartbeat()[2] == 5  # MAV_STATE_CRITICAL
    if after == AUTO:  # no mission: AUTO hands over to RTL right away
        assert p.mode in (AUTO, RTL)
    else:
        assert p.mode == after
    texts = [t for _, t in p.pop_statustexts()]
    assert any(t.startswith("GCS Failsafe On: ") for t in texts), texts


def test_do_change_speed_groundspeed_and_throttle(fleet):
    p = _plane(fleet)
    cruise = p.params["AIRSPEED_CRUISE"]  # the mission's 40 m/s TAS as EAS
    p.set_mode(GUIDED, 0.0)
    cmd = Command(178, (1, 50, -1, 0), 0, 0, 0, -1, False)
    assert p.command(cmd, 0.0) == 0 and p.params["MIN_GROUNDSPEED"] == 50
    fleet.step_until(30.0)
    assert fleet.vehicles[0].vehicle.state().groundspeed_mps > 47.0  # undershoot raised it
    cmd = Command(178, (2, 0, 60, 0), 0, 0, 0, -1, False)
    assert p.command(cmd, 30.0) == 0 and p.params["TRIM_THROTTLE"] == 60
    assert p.params["AIRSPEED_CRUISE"] == cruise  # never written


def test_integer_parameters_truncate_within_their_type(fleet):
    p = _plane(fleet)
    assert p.param_from_wire("WP_LOITER_RAD", 85.7, 9) == 85.0
    assert p.param_from_wire("WP_LOITER_RAD", -85.7, 9) == -85.0
    assert p.param_from_wire("FS_GCS_ENABL", 300.0, 9) == 127.0  # INT8
    assert p.param_from_wire("AIRSPEED_CRUISE", 22.5, 9) == 22.5
    assert p.param_reply_index(12, by_name=True) == 65535
    assert p.param_names()[0] == "FORMAT_VERSION" and len(p.param_names()) == 1401
