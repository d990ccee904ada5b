"""SITL over real UDP: a pymavlink GCS flies a JSBSim c172p with ArduPlane GUIDED semantics."""

from __future__ import annotations

import math
import time

import numpy as np
from pymavlink import mavutil

from planner.core.atmosphere import tas_to_eas
from planner.core.envelope import G0_MPS2
from tests._sitl import (
    SYSID,
    command_int,
    command_long,
    connect,
    drain,
    one_vehicle_spec,
    send_roll,
    served_fleet,
    set_mode,
)

M = mavutil.mavlink


def _fly(
    c,
    sim_s: float,
    roll: float | None,
    speed: float | None,
    types=("GLOBAL_POSITION_INT", "VFR_HUD"),
    fleet=None,
):
    """Stream roll (20 Hz wall) and speed (2 Hz wall) for ``sim_s`` simulated seconds (wall
    seconds at the nominal 10x when ``fleet`` is None); return the telemetry received."""
    out = []
    t_end = time.time() + (60.0 if fleet is not None else sim_s / 10.0)
    t_sim_end = fleet.time_s + sim_s if fleet is not None else math.inf
    k = 0
    while time.time() < t_end and (fleet is None or fleet.time_s < t_sim_end):
        if roll is not None:
            send_roll(c, roll)
        if speed is not None and k % 10 == 0:
            c.mav.command_int_send(
                SYSID, 1, 0, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 0, speed, 0, 0, 0, 0, 0
            )
        k += 1
        time.sleep(0.05)
        out += drain(c, types)
    return out


def test_guided_roll_and_speed_turn_rate_airspeed_altitude():
    with served_fleet(one_vehicle_spec(), speedup=10.0) as fleet:
        c = connect(fleet)
        assert c.flightmode == "FBWA"
        # outside GUIDED the guided commands FAIL, as ArduPlane answers
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 42, 0) == M.MAV_RESULT_FAILED
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 2) == M.MAV_RESULT_FAILED
        assert set_mode(c, 15) == M.MAV_RESULT_ACCEPTED
        # ArduPlane 4.6+: outside AIRSPEED_MIN..MAX -> FAILED; a speed type other than airspeed
        # -> DENIED; unknown command -> UNSUPPORTED; flight termination without an advanced
        # failsafe -> FAILED (what the real ArduPlane 4.7 SITL answers)
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 60, 0) == M.MAV_RESULT_FAILED
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 25, 0) == M.MAV_RESULT_FAILED
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 1, 42, 0) == M.MAV_RESULT_DENIED
        assert command_long(c, M.MAV_CMD_DO_FLIGHTTERMINATION, 1) == M.MAV_RESULT_FAILED
        assert command_long(c, 31000) == M.MAV_RESULT_UNSUPPORTED
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 42, 0) == M.MAV_RESULT_ACCEPTED
        v_c, omega_c = 42.0, math.radians(3.0)
        phi = math.atan(v_c * omega_c / G0_MPS2)
        hud0 = drain(c, ("VFR_HUD",))
        alt0 = hud0[-1].alt if hud0 else 800.0
        msgs = _fly(c, 60.0, phi, v_c, fleet=fleet)
        gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        hud = [m for m in msgs if m.get_type() == "VFR_HUD"]
        t = np.array([m.time_boot_ms for m in gpi]) / 1000.0
        assert t[-1] - t[0] > 40.0
        late = t > t[-1] - 25.0
        hdg = np.unwrap(np.radians([m.hdg / 100.0 for m in gpi]))
        rate = np.polyfit(t[late], hdg[late], 1)[0]
        assert abs(rate - omega_c) <= 0.10 * omega_c, math.degrees(rate)
        # airspeed and altitude over the last 25 s (HUD messages carry no time: take the tail)
        tail = hud[-int(len(hud) * 25.0 / (t[-1] - t[0])) :]
        speeds = np.array([m.airspeed for m in tail])
        assert np.all(np.abs(speeds - v_c) <= 1.0), (speeds.min(), speeds.max())
        alts = np.array([m.alt for m in hud])
        assert np.all(np.abs(alts - alt0) <= 10.0), (alts.min() - alt0, alts.max() - alt0)


def test_expired_roll_override_returns_to_loiter():
    with served_fleet(one_vehicle_spec(), speedup=10.0) as fleet:
        c = connect(fleet)
        assert set_mode(c, 15) == M.MAV_RESULT_ACCEPTED
        pers = fleet.vehicles[0].personality
        center = pers.guided_status(0.0)["guided_center_ne"]
        _fly(c, 15.0, math.radians(-25), None, fleet=fleet)  # 15 s of left bank
        st = pers.guided_status(fleet.time_s)
        assert st["roll_override"] is True
        msgs = _fly(c, 1.0, None, None, ("ATTITUDE",), fleet=fleet)
        assert any(m.roll < math.radians(-20) for m in msgs)
        # stop streaming: after 3 s (hard-coded in ArduPlane) the override lapses and it loiters
        # clockwise about the guided point (entry position)
        msgs = _fly(
            c, 90.0, None, None, ("ATTITUDE", "GLOBAL_POSITION_INT", "NAV_CONTROLLER_OUTPUT"), fleet
        )
        assert pers.guided_status(fleet.time_s)["roll_override"] is False
        att = [m for m in msgs if m.get_type() == "ATTITUDE"]
        assert att[-1].roll > math.radians(10)  # banked right: clockwise loiter
        s = fleet.vehicles[0].vehicle.state()
        r = pers.guided_status(fleet.time_s)["guided_radius_m"]
        d = math.hypot(s.north_m - center[0], s.east_m - center[1])
        assert d < 2.5 * r, (d, r)
        nav = [m for m in msgs if m.get_type() == "NAV_CONTROLLER_OUTPUT"]
        assert nav and nav[-1].wp_dist < 2.5 * r
        # settled on the loiter circle: distance to the guided point within 25 % of the radius
        gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        org = fleet.vehicles[0].vehicle.origin
        t_last = gpi[-1].time_boot_ms
        ds = []
        for m in gpi:
            if m.time_boot_ms > t_last - 30_000:
                n, e, _ = org.to_local(m.lat * 1e-7, m.lon * 1e-7, m.alt / 1000.0)
                ds.append(math.hypot(n - center[0], e - center[1]))
        assert min(ds) > 0.75 * r and max(ds) < 1.25 * r, (min(ds), max(ds), r)


def test_set_message_interval_changes_rate_and_params():
    with served_fleet(one_vehicle_spec(), speedup=10.0) as fleet:
        c = connect(fleet)
        # 20 Hz attitude, measured on the vehicle's own clock (time_boot_ms)
        assert (
            command_long(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 50_000) == 0
        )
        time.sleep(0.1)
        drain(c, ("ATTITUDE",))
        time.sleep(1.0)
        att = drain(c, ("ATTITUDE",))
        dt = np.diff([m.time_boot_ms for m in att])
        assert abs(np.median(dt) - 50) <= 2, np.median(dt)
        assert (
            command_long(c, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 500_000) == 0
        )
        time.sleep(0.1)
        drain(c, ("ATTITUDE",))
        time.sleep(1.0)
        att = drain(c, ("ATTITUDE",))
        dt = np.diff([m.time_boot_ms for m in att])
        assert abs(np.median(dt) - 500) <= 30, np.median(dt)
        # REQUEST_DATA_STREAM: stop POSITION
        c.mav.request_data_stream_send(SYSID, 1, M.MAV_DATA_STREAM_POSITION, 0, 0)
        time.sleep(0.2)
        drain(c, ("GLOBAL_POSITION_INT",))
        time.sleep(0.5)
        assert drain(c, ("GLOBAL_POSITION_INT",)) == []
        # parameters: read, set with effect on range checks
        c.mav.param_request_read_send(SYSID, 1, b"AIRSPEED_MAX", -1)
        pv = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        # equivalent airspeed, as ArduPlane's: the envelope's 55 m/s TAS at 800 m, rounded up
        want_max = math.ceil(tas_to_eas(55.0, 800.0))
        assert pv is not None and pv.param_id == "AIRSPEED_MAX" and pv.param_value == want_max
        c.mav.param_set_send(SYSID, 1, b"AIRSPEED_MAX", 60.0, M.MAV_PARAM_TYPE_REAL32)
        pv = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert pv is not None and pv.param_value == 60.0
        assert set_mode(c, 15) == 0
        assert command_long(c, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 58, 0) == M.MAV_RESULT_ACCEPTED
        c.mav.param_request_list_send(SYSID, 1)
        names = set()
        t_end = time.time() + 3
        # ArduPlane 4.7's names (MAV_SYSID, not SYSID_THISMAV; no GUIDED_TIMEOUT parameter)
        want = {
            "AIRSPEED_MIN",
            "AIRSPEED_MAX",
            "ROLL_LIMIT_DEG",
            "RTL_ALTITUDE",
            "MAV_SYSID",
            "FS_GCS_ENABL",
        }
        while time.time() < t_end and not want <= names:
            m = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m is not None:
                names.add(m.param_id)
        assert want <= names, want - names


def test_reposition_and_heading():
    with served_fleet(one_vehicle_spec(), speedup=10.0) as fleet:
        c = connect(fleet)
        # DO_REPOSITION outside GUIDED without the change-mode flag: FAILED; with it: GUIDED
        lat, lon = int(47.01 * 1e7), int(8.0 * 1e7)
        assert command_int(c, M.MAV_CMD_DO_REPOSITION, -1, 0, 400, 0, x=lat, y=lon, z=300) == 4
        # zero position or zero relative altitude: ArduPlane's sanitize() check refuses them
        assert command_int(c, M.MAV_CMD_DO_REPOSITION, -1, 1, 400, 0, x=0, y=0, z=300) == 2
        assert command_int(c, M.MAV_CMD_DO_REPOSITION, -1, 1, 400, 0, x=lat, y=lon, z=0) == 2
        assert command_int(c, M.MAV_CMD_DO_REPOSITION, -1, 1, 400, 0, x=lat, y=lon, z=300) == 0
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb is not None and hb.custom_mode == 15
        pers = fleet.vehicles[0].personality
        st = pers.guided_status(fleet.time_s)
        assert abs(st["guided_center_ne"][0] - 1112) < 5 and st["guided_radius_m"] == 400
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 3.0) == 0
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 360, 3.0) == M.MAV_RESULT_DENIED
        _fly(c, 40.0, None, None, (), fleet)  # the heading target never times out
        s = fleet.vehicles[0].vehicle.state()
        assert abs(math.degrees(s.heading_rad) - 90) < 3, math.degrees(s.heading_rad)
        # a reposition cancels the heading target
        assert command_int(c, M.MAV_CMD_DO_REPOSITION, -1, 0, 0, 0, x=lat, y=lon, z=300) == 0
        assert pers.guided_status(fleet.time_s)["heading_target"] is None


def test_guided_change_altitude_with_climb_rate():
    """ArduPlane clamps its interim altitude target to the *current* altitude +- p3 * dt every
    update (ModeGuided::update_target_altitude), so a climb rate p3 > 0 barely climbs; p3 = 0
    (read as 1000 m/s) climbs at the aircraft's best and holds the target."""
    with served_fleet(one_vehicle_spec(), speedup=10.0) as fleet:
        c = connect(fleet)
        rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 2, z=350, frame=rel) == 4
        assert set_mode(c, 15) == 0
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 2, z=0, frame=rel) == 2
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 2, z=350, frame=rel) == 0

        def climb(sim_s: float) -> tuple[np.ndarray, np.ndarray]:
            gpi = []
            t_end = time.time() + 30.0
            while time.time() < t_end and (
                len(gpi) < 2 or gpi[-1].time_boot_ms - gpi[0].time_boot_ms < sim_s * 1000
            ):
                gpi += _fly(c, 2.0, None, None, ("GLOBAL_POSITION_INT",), fleet)
            t = np.array([m.time_boot_ms for m in gpi]) / 1000.0 - gpi[0].time_boot_ms / 1000.0
            return t, np.array([m.relative_alt for m in gpi]) / 1000.0

        t, h = climb(20.0)
        assert h[-1] - h[0] < 5.0, h[-1] - h[0]  # p3 = 2 m/s: barely moves, as ArduPlane does
        assert command_int(c, M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, z=350, frame=rel) == 0
        t, h = climb(50.0)
        climbing = (t > 3.0) & (h < 340.0)
        rate = np.polyfit(t[climbing], h[climbing], 1)[0]
        assert rate > 1.5, rate  # p3 = 0: at the aircraft's best climb rate
        assert abs(h[-1] - 350.0) < 3.0, h[-1]  # then held
