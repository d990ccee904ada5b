"""Conformance: the same MAVLink exchanges against our SITL and the real ArduPlane SITL binary.

Every exchange below is written once and runs against both targets (the parametrized ``target``
fixture): ``skyform`` is an in-process :class:`sim.fleet.Fleet` (JSBSim c172p with the
:class:`sim.personality.ArduPlane` personality) served over real UDP loopback; ``arduplane`` is
the real ArduPlane 4.7 SITL (``sim/arduplane.py``: its own ``plane`` physics, taken off and put
in GUIDED).  Both are driven by the same pymavlink client code; the expectations are what the
real autopilot answers (it is the reference: where the two disagree the real one is right), with
tolerances on flown responses wide enough for a 22 m/s trainer and a 40 m/s Cessna alike.

Each target is started once per module (the real one takes ~10 s to boot and take off) and both
run at :data:`SPEEDUP` x real time; exchanges restore GUIDED at their start.  The real binary
traps floating-point exceptions, so nothing non-finite is ever sent.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.quaternion import QuaternionBase

from sim.arduplane import (
    MISSING_REASON,
    ArduPlaneSitl,
    Home,
    find_arduplane,
    takeoff_to_guided,
)
from tests._sitl import one_vehicle_spec, served_fleet

mavutil.set_dialect("ardupilotmega")
M = mavutil.mavlink
SPEEDUP = 8.0
GUIDED, LOITER, RTL, AUTO, FBWA = 15, 12, 11, 10, 5
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
REL3 = M.MAV_FRAME_GLOBAL_RELATIVE_ALT  # what AP_Mission reports for a relative item
STREAMS_HZ = {"GLOBAL_POSITION_INT": 10, "ATTITUDE": 10, "NAV_CONTROLLER_OUTPUT": 10, "VFR_HUD": 4}
STREAMS_HZ |= {"HEARTBEAT": 1}


class Target:
    """One autopilot under test, seen through one pymavlink connection (GCS sysid 254).

    Args:
        name: ``skyform`` or ``arduplane``.
        conn: the connection (already hearing the vehicle).
        sysid: the vehicle's system id.
    """

    def __init__(self, name: str, conn: Any, sysid: int) -> None:
        self.name = name
        self.c = conn
        self.sysid = sysid
        self.last: dict[str, Any] = {}
        self.texts: list[str] = []
        self.t_boot_ms = 0

    # --- receiving ---------------------------------------------------------------------------
    def pump(self, wall_s: float, until: Callable[[Any], bool] | None = None) -> Any:
        """Read for up to ``wall_s`` wall seconds; the first message satisfying ``until``."""
        end = time.monotonic() + wall_s
        while True:
            m = self.c.recv_match(blocking=True, timeout=0.02)
            if m is not None and m.get_srcSystem() == self.sysid and m.get_type() != "BAD_DATA":
                t = m.get_type()
                self.last[t] = m
                if t == "STATUSTEXT":
                    self.texts.append(m.text)
                elif t == "GLOBAL_POSITION_INT":
                    self.t_boot_ms = m.time_boot_ms
                if until is not None and until(m):
                    return m
            if time.monotonic() >= end:
                return None

    def wait(self, types: str | tuple[str, ...], sim_s: float, cond: Callable[[Any], bool] = bool):
        """The next message of ``types`` for which ``cond`` holds within ``sim_s`` simulated
        seconds (None on timeout)."""
        kinds = (types,) if isinstance(types, str) else types
        return self.pump(
            sim_s / SPEEDUP * 2.0 + 0.5, lambda m: m.get_type() in kinds and bool(cond(m))
        )

    def sim_t(self) -> float:
        """The vehicle's clock, s (from the latest GLOBAL_POSITION_INT)."""
        self.wait("GLOBAL_POSITION_INT", 1.0)
        return self.t_boot_ms / 1000.0

    def fly(self, sim_s: float, each: Callable[[], None] | None = None, every_s: float = 0.1):
        """Let ``sim_s`` simulated seconds pass (calling ``each`` every ``every_s`` of them)."""
        t_end = self.sim_t() + sim_s
        wall_end = time.monotonic() + sim_s / SPEEDUP * 3.0 + 2.0
        while self.t_boot_ms / 1000.0 < t_end and time.monotonic() < wall_end:
            if each is not None:
                each()
            self.pump(every_s / SPEEDUP)

    def rel_alt(self) -> float:
        """Altitude above home, m."""
        return self.wait("GLOBAL_POSITION_INT", 1.0).relative_alt / 1000.0

    # --- sending -----------------------------------------------------------------------------
    def ack(self, command: int, sim_s: float = 3.0) -> int | None:
        """The result of the next COMMAND_ACK for ``command`` (None: none came)."""
        m = self.wait("COMMAND_ACK", sim_s, lambda a: a.command == command)
        return None if m is None else int(m.result)

    def cmd_long(self, command: int, *p: float) -> int | None:
        """COMMAND_LONG, its ACK's result."""
        params = [float(x) for x in p] + [0.0] * (7 - len(p))
        assert all(math.isfinite(x) for x in params)  # the real SITL aborts on NaN
        self.c.mav.command_long_send(self.sysid, 1, command, 0, *params)
        return self.ack(command)

    def cmd_int(self, command: int, *p: float, x: int = 0, y: int = 0, z: float = 0.0,
            frame: int = REL) -> int | None:  # fmt: skip
        """COMMAND_INT, its ACK's result."""
        params = [float(v) for v in p] + [0.0] * (4 - len(p))
        self.c.mav.command_int_send(self.sysid, 1, frame, command, 0, 0, *params, x, y, z)
        return self.ack(command)

    def mode(self, mode: int) -> int | None:
        """DO_SET_MODE, its ACK's result."""
        return self.cmd_long(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def heartbeat(self, cond: Callable[[Any], bool] = bool, sim_s: float = 3.0) -> Any:
        """The next HEARTBEAT for which ``cond`` holds."""
        return self.wait("HEARTBEAT", sim_s, cond)

    def param(self, name: str) -> Any:
        """The PARAM_VALUE answering a read by name (None: no answer)."""
        self.c.mav.param_request_read_send(self.sysid, 1, name.encode(), -1)
        return self.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == name)

    def set_param(self, name: str, value: float) -> Any:
        """PARAM_SET; the PARAM_VALUE it answers with."""
        self.c.mav.param_set_send(
            self.sysid, 1, name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32
        )
        return self.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == name)

    def request(self, msg_id: int) -> tuple[int | None, Any]:
        """REQUEST_MESSAGE: (ACK result, the message if it came within 2 s sim)."""
        name = M.mavlink_map[msg_id].msgname
        got: list[Any] = []

        def seen(m: Any) -> bool:
            if m.get_type() == name and not got:
                got.append(m)
            return m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE

        self.c.mav.command_long_send(self.sysid, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                                     0, 0, 0, 0, 0, 0)  # fmt: skip
        a = self.pump(3.0 / SPEEDUP * 2 + 0.5, seen)
        if not got:
            self.wait(name, 1.0, lambda m: got.append(m) is None)
        return (None if a is None else int(a.result)), (got[0] if got else None)

    def fresh_guided(self) -> None:
        """GUIDED entered anew (LOITER first): every GUIDED target cleared, loitering here."""
        assert self.mode(LOITER) == 0
        assert self.mode(GUIDED) == 0
        self.heartbeat(lambda h: h.custom_mode == GUIDED)


def _request_streams(t: Target) -> None:
    for name, hz in STREAMS_HZ.items():
        mid = getattr(M, f"MAVLINK_MSG_ID_{name}")
        t.cmd_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz)


@pytest.fixture(scope="module", params=["skyform", "arduplane"])
def target(request: pytest.FixtureRequest) -> Iterator[Target]:
    """Each autopilot once per module, airborne in GUIDED at a safe height, streams requested."""
    if request.param == "skyform":
        with served_fleet(one_vehicle_spec(), speedup=SPEEDUP) as fleet:
            host, port = fleet.addresses()["a"]
            c = mavutil.mavlink_connection(
                f"udpout:{host}:{port}", source_system=254, source_component=190
            )
            c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            sysid = fleet.vehicles[0].spec.sysid
            t = Target("skyform", c, sysid)
            assert t.heartbeat() is not None
            _request_streams(t)
            assert t.mode(GUIDED) == 0
            yield t
            c.close()
        return
    if find_arduplane() is None:
        pytest.skip(MISSING_REASON)
    v = ArduPlaneSitl(1, Home(46.9125, 7.4990, 510.0, 0.0), speedup=SPEEDUP)
    try:
        v.start()
        takeoff_to_guided([v], climb_m=40.0, flight_speedup=SPEEDUP)
        t = Target("arduplane", v.control, v.sysid)
        _request_streams(t)
        # room below for the descents and glides of the exchanges: climb to 150 m, then a
        # fresh GUIDED session (clears the altitude target)
        assert t.cmd_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, z=150.0) == 0
        assert t.wait("GLOBAL_POSITION_INT", 90.0, lambda g: g.relative_alt > 140_000)
        t.fresh_guided()
        yield t
    finally:
        v.stop()


# ---------------------------------------------------------------------------------- identity
def test_heartbeat_fields(target: Target) -> None:
    hb = target.heartbeat(lambda h: h.custom_mode == GUIDED)
    assert (hb.type, hb.autopilot) == (M.MAV_TYPE_FIXED_WING, M.MAV_AUTOPILOT_ARDUPILOTMEGA)
    # GCS_MAVLINK_Plane::base_mode: stick mixing adds MANUAL_INPUT: 217 in GUIDED
    assert hb.base_mode == 217 and hb.system_status == M.MAV_STATE_ACTIVE
    assert target.mode(FBWA) == 0
    hb = target.heartbeat(lambda h: h.custom_mode == FBWA)
    assert hb.base_mode == 209  # no GUIDED flag outside the navigating modes
    assert target.mode(GUIDED) == 0


def test_messages_a_gcs_needs(target: Target) -> None:
    res, home = target.request(M.MAVLINK_MSG_ID_HOME_POSITION)
    assert res == M.MAV_RESULT_ACCEPTED and home is not None
    g = target.wait("GLOBAL_POSITION_INT", 1.0)
    assert abs(g.alt - g.relative_alt - home.altitude) < 2000  # home altitude, mm
    c = target.c
    c.mav.command_long_send(target.sysid, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    assert target.wait("HOME_POSITION", 2.0) is not None
    assert target.ack(M.MAV_CMD_GET_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    res, gps = target.request(M.MAVLINK_MSG_ID_GPS_RAW_INT)
    assert res == 0 and gps.fix_type >= 3 and gps.satellites_visible >= 6
    assert abs(gps.lat - g.lat) < 20000 and abs(gps.lon - g.lon) < 30000  # within ~200 m
    res, av = target.request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert res == 0 and (av.flight_sw_version >> 24, (av.flight_sw_version >> 16) & 0xFF) == (4, 7)
    want = (
        M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )
    assert av.capabilities & want == want
    res, st = target.request(M.MAVLINK_MSG_ID_SYS_STATUS)
    gps_bit, prearm = M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_PREARM_CHECK
    for bits in (st.onboard_control_sensors_present, st.onboard_control_sensors_enabled):
        assert bits & (gps_bit | prearm) == gps_bit | prearm
    assert st.onboard_control_sensors_health & (gps_bit | prearm) == gps_bit | prearm
    res, ekf = target.request(M.MAVLINK_MSG_ID_EKF_STATUS_REPORT)
    assert res == 0 and ekf.flags & 0x3F == 0x3F  # attitude, velocities, positions good
    res, ext = target.request(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)
    assert res == 0 and ext.landed_state == M.MAV_LANDED_STATE_IN_AIR
    res, _ = target.request(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS)  # a message neither sends
    assert res == M.MAV_RESULT_FAILED


def test_parameter_names_and_types(target: Target) -> None:
    types = {
        "AIRSPEED_MIN": M.MAV_PARAM_TYPE_INT16,
        "AIRSPEED_MAX": M.MAV_PARAM_TYPE_INT16,
        "WP_LOITER_RAD": M.MAV_PARAM_TYPE_INT16,
        "MAV_SYSID": M.MAV_PARAM_TYPE_INT16,
        "MAV_GCS_SYSID": M.MAV_PARAM_TYPE_INT16,
        "AIRSPEED_CRUISE": M.MAV_PARAM_TYPE_REAL32,
        "RTL_ALTITUDE": M.MAV_PARAM_TYPE_REAL32,
        "ROLL_LIMIT_DEG": M.MAV_PARAM_TYPE_REAL32,
        "FS_GCS_ENABL": M.MAV_PARAM_TYPE_INT8,
        "FS_LONG_TIMEOUT": M.MAV_PARAM_TYPE_REAL32,
    }
    for name, ptype in types.items():
        pv = target.param(name)
        assert pv is not None, name
        assert pv.param_type == ptype, (name, pv.param_type)
        assert pv.param_count == 1401 and pv.param_index == 65535  # read by name
    assert target.param("MAV_SYSID").param_value == target.sysid
    assert target.param("MAV_GCS_SYSID").param_value == 255
    for gone in ("GUIDED_TIMEOUT", "GUID_OPTIONS", "ALT_HOLD_RTL", "SYSID_THISMAV", "SYSID_MYGCS"):
        assert target.param(gone) is None, gone  # pre-4.7 names, or never ArduPlane's
    target.c.mav.param_request_read_send(target.sysid, 1, b"", 0)
    pv = target.wait("PARAM_VALUE", 2.0, lambda m: m.param_index == 0)
    assert pv.param_id == "FORMAT_VERSION"
    # an INT16 takes the value truncated (AP_Param's cast), then is restored
    old = target.param("WP_LOITER_RAD").param_value
    assert target.set_param("WP_LOITER_RAD", old + 5.7).param_value == old + 5
    assert target.set_param("WP_LOITER_RAD", old).param_value == old


# ---------------------------------------------------------------------------------- commands
def test_non_finite_param_set_is_ignored(target: Target) -> None:
    """A NaN or infinite PARAM_SET changes nothing and gets no PARAM_VALUE (the real one ignores
    it; NaN *command* parameters abort the real SITL, so only skyform's DENIED is tested, in
    tests/sim/test_sitl_hostile.py)."""
    before = target.param("AIRSPEED_CRUISE")
    assert before is not None
    for bad in (math.nan, math.inf):
        assert target.set_param("AIRSPEED_CRUISE", bad) is None
    after = target.param("AIRSPEED_CRUISE")
    assert after is not None and after.param_value == before.param_value


def test_guided_command_acks(target: Target) -> None:
    t = target
    t.fresh_guided()
    vmin = t.param("AIRSPEED_MIN").param_value
    vmax = t.param("AIRSPEED_MAX").param_value
    cruise = t.param("AIRSPEED_CRUISE").param_value
    ok_speed = round((vmin + vmax) / 2)
    g = t.wait("GLOBAL_POSITION_INT", 1.0)
    lat, lon = g.lat + 20000, g.lon  # ~2.2 km north
    acks = {
        "speed ok": (t.cmd_int(43000, 0, ok_speed), 0),
        "speed above max": (t.cmd_int(43000, 0, vmax + 5), 4),
        "speed below min": (t.cmd_int(43000, 0, vmin - 5), 4),
        "speed type 1": (t.cmd_int(43000, 1, ok_speed), 2),
        "speed as COMMAND_LONG": (t.cmd_long(43000, 0, cruise), 0),
        "alt z 0": (t.cmd_int(43001, z=0.0), 2),
        "alt z -1": (t.cmd_int(43001, z=-1.0), 2),
        "alt local frame": (t.cmd_int(43001, z=60.0, frame=M.MAV_FRAME_LOCAL_NED), 2),
        "heading 400": (t.cmd_int(43002, 1, 400, 2), 2),
        "heading -5": (t.cmd_int(43002, 1, -5, 2), 2),
        "heading type 3": (t.cmd_int(43002, 3, 90, 2), 2),
        "heading ok": (t.cmd_int(43002, 1, 90, 2), 0),
        "heading cancel": (t.cmd_int(43002, 2), 0),
        "reposition 0,0": (t.cmd_int(192, -1, 0, 0, 0, x=0, y=0, z=100.0), 2),
        "reposition rel alt 0": (t.cmd_int(192, -1, 0, 0, 0, x=lat, y=lon, z=0.0), 2),
        "reposition lat 95": (t.cmd_int(192, -1, 0, 0, 0, x=950_000_000, y=lon, z=100.0), 2),
        "reposition local frame": (
            t.cmd_int(192, -1, 0, 0, 0, x=lat, y=lon, z=100.0, frame=M.MAV_FRAME_LOCAL_NED),
            2,
        ),
        "reposition as COMMAND_LONG": (
            t.cmd_long(192, -1, 0, 0, 0, lat * 1e-7, lon * 1e-7, 100),
            3,
        ),
        "change speed": (t.cmd_long(178, 0, ok_speed, -1), 0),
        "change speed above max": (t.cmd_long(178, 0, vmax + 5, -1), 4),
        "change speed type 2": (t.cmd_long(178, 2, ok_speed, -1), 4),
        "arm while armed": (t.cmd_long(400, 1), 0),
        "disarm in flight": (t.cmd_long(400, 0), 4),
        "mission start p1": (t.cmd_long(300, 1, 0), 2),
        "land start, no mission": (t.cmd_long(189), 4),
        "flight termination": (t.cmd_long(185, 1), 4),
        "unknown command": (t.cmd_long(31000), 3),
    }
    assert t.param("AIRSPEED_CRUISE").param_value == cruise  # DO_CHANGE_SPEED is temporary
    assert t.mode(LOITER) == 0
    acks |= {
        "speed outside GUIDED": (t.cmd_int(43000, 0, ok_speed), 4),
        "alt outside GUIDED": (t.cmd_int(43001, z=120.0), 4),
        "heading outside GUIDED": (t.cmd_int(43002, 1, 90, 2), 4),
        "heading 400 outside GUIDED": (t.cmd_int(43002, 1, 400, 2), 4),
        "change speed outside GUIDED": (t.cmd_long(178, 0, ok_speed, -1), 4),
        "reposition without mode flag": (t.cmd_int(192, -1, 0, 0, 0, x=lat, y=lon, z=100.0), 4),
        "reposition 0,0 without flag": (t.cmd_int(192, -1, 0, 0, 0, x=0, y=0, z=100.0), 2),
        "reposition with mode flag": (t.cmd_int(192, -1, 1, 0, 0, x=lat, y=lon, z=100.0), 0),
    }
    assert t.heartbeat(lambda h: h.custom_mode == GUIDED) is not None  # the flag switched mode
    # groundspeed: accepted, and written to MIN_GROUNDSPEED (restored)
    acks["change groundspeed"] = (t.cmd_long(178, 1, 5, -1), 0)
    assert t.param("MIN_GROUNDSPEED").param_value == 5
    assert t.set_param("MIN_GROUNDSPEED", 0).param_value == 0
    wrong = {k: got for k, (got, want) in acks.items() if got != want}
    assert not wrong, f"{target.name}: {wrong}"


#: DO_SET_MODE results of the real ArduPlane 4.7 SITL in the air (Q_ENABLE = 0, no soaring)
MODE_ACKS = {m: 0 for m in (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 25, 26)}
MODE_ACKS |= {m: 4 for m in (9, 16, 17, 18, 19, 20, 21, 22, 23, 24, 27)}
#: base_mode armed in each accepted mode: 209 = custom | stabilize | manual input | armed,
#: 217 adds GUIDED_ENABLED (the navigating modes)
BASE_217 = frozenset({1, 10, 11, 12, 13, 14, 15, 25, 26})


def test_set_mode_for_each_mode(target: Target) -> None:
    t = target
    got: dict[int, tuple[int | None, int | None, int | None]] = {}
    for mode in sorted(MODE_ACKS):
        res = t.mode(mode)
        # AUTO without a mission is RTL a moment later, possibly before the next heartbeat
        seen = (AUTO, RTL) if mode == AUTO else (mode,)
        hb = t.heartbeat(lambda h, s=seen: h.custom_mode in s, sim_s=2.0) if res == 0 else None
        got[mode] = (res, None if hb is None else hb.base_mode, None)
        if res == 0 and mode != GUIDED:
            assert t.mode(GUIDED) == 0
    want = {
        m: (r, (217 if m in BASE_217 else 209) if r == 0 else None, None)
        for m, r in MODE_ACKS.items()
    }
    assert got == want, {m: (got[m], want[m]) for m in want if got[m] != want[m]}
    # SET_MODE (the deprecated message) changes the mode, but ArduPlane 4.7 sends no ACK
    t.c.mav.set_mode_send(t.sysid, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER)
    assert t.heartbeat(lambda h: h.custom_mode == LOITER) is not None
    assert t.ack(M.MAVLINK_MSG_ID_SET_MODE, sim_s=2.0) is None
    assert t.mode(GUIDED) == 0


def test_auto_without_mission_switches_to_rtl(target: Target) -> None:
    t = target
    t.fresh_guided()
    t.c.mav.mission_clear_all_send(t.sysid, 1, 0)
    assert t.wait("MISSION_ACK", 2.0).type == M.MAV_MISSION_ACCEPTED
    n0 = len(t.texts)
    assert t.cmd_long(M.MAV_CMD_MISSION_START, 0, 0) == 0
    assert t.heartbeat(lambda h: h.custom_mode == RTL, sim_s=3.0) is not None
    done = "Mission complete, changing mode to RTL"
    assert done in t.texts[n0:] or t.wait("STATUSTEXT", 3.0, lambda m: m.text == done)
    assert t.mode(GUIDED) == 0


# ---------------------------------------------------------------------------------- missions
def _upload(t: Target, items: list[tuple[int, int, tuple[float, ...], int, int, float]]) -> Any:
    """Upload (frame, command, params, x, y, z) items, item 0 = home; the final MISSION_ACK.
    Returns the ack and the request message types the vehicle used."""
    t.c.mav.mission_count_send(t.sysid, 1, len(items), 0)
    kinds = set()
    while True:
        m = t.wait(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), 3.0)
        assert m is not None, "no MISSION_REQUEST"
        if m.get_type() == "MISSION_ACK":
            return m, kinds
        kinds.add(m.get_type())
        frame, cmd, p, x, y, z = items[m.seq]
        p4 = (list(p) + [0.0] * 4)[:4]
        t.c.mav.mission_item_int_send(t.sysid, 1, m.seq, frame, cmd, 0, 1, *p4, x, y, z, 0)


def _download(t: Target) -> list[Any]:
    t.c.mav.mission_request_list_send(t.sysid, 1, 0)
    n = t.wait("MISSION_COUNT", 2.0).count
    out = []
    for seq in range(n):
        t.c.mav.mission_request_int_send(t.sysid, 1, seq, 0)
        out.append(t.wait("MISSION_ITEM_INT", 2.0, lambda m, s=seq: m.seq == s))
    t.c.mav.mission_ack_send(t.sysid, 1, 0, 0)
    return out


def test_mission_protocol(target: Target) -> None:
    t = target
    t.c.mav.mission_clear_all_send(t.sysid, 1, 0)
    assert t.wait("MISSION_ACK", 2.0).type == 0
    assert _download(t) == []  # a clear in flight removes even home from the store ...
    t.c.mav.mission_request_int_send(t.sysid, 1, 0, 0)
    home = t.wait("MISSION_ITEM_INT", 2.0)  # ... but item 0 still reads as home
    assert (home.seq, home.frame, home.command, home.current, home.autocontinue) == (
        0, 0, 16, 0, 1,
    )  # fmt: skip
    assert t.wait("MISSION_CURRENT", 3.0).mission_state == M.MISSION_STATE_NO_MISSION
    t.c.mav.mission_request_int_send(t.sysid, 1, 1, 0)
    assert t.wait("MISSION_ACK", 2.0).type == M.MAV_MISSION_INVALID_SEQUENCE
    t.c.mav.mission_request_send(t.sysid, 1, 0, 0)  # the float variant
    item = t.wait("MISSION_ITEM", 2.0)
    assert abs(item.x - home.x * 1e-7) < 1e-5
    g = t.wait("GLOBAL_POSITION_INT", 1.0)
    items = [
        (0, 16, (), g.lat, g.lon, 0.0),
        (REL3, 16, (), g.lat + 30000, g.lon, 120.0),
        (REL3, 16, (), g.lat + 30000, g.lon + 40000, 120.0),
        (REL3, 177, (1, 2), 0, 0, 0.0),  # DO_JUMP to 1, twice
        (REL3, 20, (), 0, 0, 0.0),
    ]
    ack, kinds = _upload(t, items)
    assert ack.type == M.MAV_MISSION_ACCEPTED and kinds == {"MISSION_REQUEST"}
    down = _download(t)
    assert [m.command for m in down] == [16, 16, 16, 177, 20]
    assert down[0].x == home.x  # item 0 stays the vehicle's own home
    assert (down[1].x, down[1].y, down[1].frame) == (g.lat + 30000, g.lon, REL3)
    assert (down[3].param1, down[3].param2, down[3].frame) == (1, 2, 0)  # no location: frame 0
    assert down[4].frame == 0
    mc = t.wait("MISSION_CURRENT", 3.0)
    assert mc.total == 4
    t.c.mav.mission_set_current_send(t.sysid, 1, 2)
    mc = t.wait("MISSION_CURRENT", 2.0, lambda m: m.seq == 2)
    assert mc is not None and mc.mission_state == M.MISSION_STATE_NOT_STARTED
    assert mc.mission_mode == 0
    t.c.mav.mission_count_send(t.sysid, 1, 0, 0)  # uploading nothing clears too
    assert t.wait("MISSION_ACK", 2.0).type == 0
    assert _download(t) == []


@pytest.mark.slow
def test_auto_flies_the_uploaded_mission(target: Target) -> None:
    t = target
    t.fresh_guided()
    t.c.mav.mission_clear_all_send(t.sysid, 1, 0)
    t.wait("MISSION_ACK", 2.0)
    g = t.wait("GLOBAL_POSITION_INT", 1.0)
    h = g.relative_alt / 1000.0
    heading = math.radians(g.hdg / 100.0)
    # two waypoints 700 m ahead and 700 m further on a right angle, then home (RTL item)
    dn1, de1 = 700 * math.cos(heading), 700 * math.sin(heading)
    dn2, de2 = dn1 + 700 * math.cos(heading + 1.57), de1 + 700 * math.sin(heading + 1.57)
    k_lat, k_lon = 1e7 / 111_195.0, 1e7 / (111_195.0 * math.cos(math.radians(g.lat * 1e-7)))
    items = [
        (0, 16, (), g.lat, g.lon, 0.0),
        (REL, 16, (), g.lat + round(dn1 * k_lat), g.lon + round(de1 * k_lon), h),
        (REL, 16, (), g.lat + round(dn2 * k_lat), g.lon + round(de2 * k_lon), h),
        (REL, 20, (), 0, 0, 0.0),
    ]
    ack, _ = _upload(t, items)
    assert ack.type == 0
    assert t.cmd_long(M.MAV_CMD_MISSION_START, 0, 0) == 0  # AUTO, from the first item
    assert t.heartbeat(lambda hb: hb.custom_mode == AUTO) is not None
    reached = []
    mcs = set()
    t_end = t.sim_t() + 150.0
    while t.sim_t() < t_end and len(reached) < 2:
        m = t.wait(("MISSION_ITEM_REACHED", "MISSION_CURRENT"), 5.0)
        if m is not None and m.get_type() == "MISSION_ITEM_REACHED":
            reached.append(m.seq)
        elif m is not None:
            mcs.add((m.seq, m.mission_state, m.mission_mode))
    assert reached == [1, 2], (reached, t.texts[-10:])
    assert (1, M.MISSION_STATE_ACTIVE, 1) in mcs
    assert t.heartbeat(lambda hb: hb.custom_mode == RTL, sim_s=20.0) is not None  # item 3
    assert "Mission: 3 RTL" in t.texts
    t.c.mav.mission_clear_all_send(t.sysid, 1, 0)
    t.wait("MISSION_ACK", 2.0)
    assert t.mode(GUIDED) == 0


# ---------------------------------------------------------------------------------- responses
@pytest.mark.slow
def test_guided_altitude_response(target: Target) -> None:
    t = target
    # p3 = 0 (read as 1000 m/s): the target leads the aircraft, it climbs at its best
    t.fresh_guided()
    h0 = t.rel_alt()
    assert t.cmd_int(43001, 0, 0, 0, z=h0 + 40.0) == 0
    t.fly(20.0)
    assert t.rel_alt() - h0 > 28.0, (t.name, t.rel_alt() - h0)
    # p3 = 3 m/s: the interim target is clamped next to the *current* altitude: barely moves
    t.fresh_guided()
    h0 = t.rel_alt()
    assert t.cmd_int(43001, 0, 0, 3.0, z=h0 + 40.0) == 0
    t.fly(20.0)
    assert abs(t.rel_alt() - h0) < 8.0, (t.name, t.rel_alt() - h0)
    # ... and once a GUIDED_CHANGE_ALTITUDE was accepted, DO_REPOSITION's altitude is ignored
    g = t.wait("GLOBAL_POSITION_INT", 1.0)
    h1 = g.relative_alt / 1000.0
    assert t.cmd_int(192, -1, 0, 0, 0, x=g.lat, y=g.lon, z=h1 + 30.0) == 0
    t.fly(15.0)
    assert abs(t.rel_alt() - h1) < 6.0, (t.name, t.rel_alt() - h1)
    # in a fresh GUIDED session DO_REPOSITION's altitude is flown
    t.fresh_guided()
    g = t.wait("GLOBAL_POSITION_INT", 1.0)
    h2 = g.relative_alt / 1000.0
    assert t.cmd_int(192, -1, 0, 0, 0, x=g.lat, y=g.lon, z=h2 + 30.0) == 0
    t.fly(15.0)
    assert t.rel_alt() - h2 > 18.0, (t.name, t.rel_alt() - h2)


@pytest.mark.slow
def test_roll_override_follows_then_expires(target: Target) -> None:
    t = target
    t.fresh_guided()

    def roll(deg: float) -> Callable[[], None]:
        q = [float(x) for x in QuaternionBase([math.radians(deg), 0.0, 0.0]).q]
        return lambda: t.c.mav.set_attitude_target_send(0, t.sysid, 1, 198, q, 0, 0, 0, 0.5)

    t.fly(8.0, roll(-15.0))
    nav, att = t.last["NAV_CONTROLLER_OUTPUT"], t.last["ATTITUDE"]
    assert abs(nav.nav_roll + 15.0) < 0.5, nav.nav_roll  # the demand is the forced roll
    assert abs(math.degrees(att.roll) + 15.0) < 3.0, math.degrees(att.roll)
    t.fly(6.0, roll(0.0))  # wings level: flying away from the guided loiter point
    assert abs(t.last["NAV_CONTROLLER_OUTPUT"].nav_roll) < 0.5
    t_last = t.t_boot_ms / 1000.0
    lapsed = t.wait("NAV_CONTROLLER_OUTPUT", 8.0, lambda m: abs(m.nav_roll) > 5.0)
    assert lapsed is not None, "the roll override never expired"
    dt = t.t_boot_ms / 1000.0 - t_last
    assert 2.0 <= dt <= 4.5, (t.name, dt)  # hard-coded 3 s after the last message


@pytest.mark.slow
def test_airspeed_targets_and_error_units(target: Target) -> None:
    t = target
    t.fresh_guided()
    cruise = t.param("AIRSPEED_CRUISE").param_value
    vmax = t.param("AIRSPEED_MAX").param_value
    fast = min(vmax - 1, cruise + 5)
    assert t.cmd_int(43000, 0, fast) == 0
    t.fly(20.0)
    assert abs(t.last["VFR_HUD"].airspeed - fast) < 2.0
    # DO_CHANGE_SPEED in a fresh GUIDED session: a temporary target, AIRSPEED_CRUISE untouched
    t.fresh_guided()
    slow = cruise - 3
    assert t.cmd_long(178, 0, slow, -1) == 0
    t.fly(20.0)
    assert f"Set airspeed {int(slow)} m/s" in t.texts
    assert abs(t.last["VFR_HUD"].airspeed - slow) < 2.0
    assert t.param("AIRSPEED_CRUISE").param_value == cruise
    # NAV_CONTROLLER_OUTPUT.aspd_error is in cm/s on ArduPlane ("incorrect units"): throttle
    # forced to 0 (type_mask 134: roll and thrust) opens a speed deficit of a few m/s
    t.fresh_guided()
    q = [float(x) for x in QuaternionBase([0.0, 0.0, 0.0]).q]
    samples: list[tuple[float, float]] = []

    def idle() -> None:
        t.c.mav.set_attitude_target_send(0, t.sysid, 1, 134, q, 0, 0, 0, 0.0)
        n, hud = t.last.get("NAV_CONTROLLER_OUTPUT"), t.last.get("VFR_HUD")
        if n is not None and hud is not None:
            samples.append((n.aspd_error, hud.airspeed))

    t.fly(5.0, idle)
    err, v = max(samples)
    assert err > 150.0, samples[-5:]  # m/s would read as an absurd 150 m/s
    assert err / 100.0 < cruise - v + 3.0, (err, v)  # the deficit (m/s), sent in cm/s
    t.fresh_guided()


@pytest.mark.slow
def test_gcs_failsafe_rules(target: Target) -> None:
    """FS_GCS_ENABL 1 watches HEARTBEATs from MAV_GCS_SYSID (255; our client is 254, so the
    failsafe starts as soon as it is enabled); FS_LONG_ACTN 0 continues in GUIDED, RTL in
    FBWA; heartbeats from 255 end it."""
    t = target

    def gcs_beat() -> None:
        t.c.mav.srcSystem = 255
        t.c.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        t.c.mav.srcSystem = 254

    t.fresh_guided()
    try:
        assert t.set_param("FS_LONG_ACTN", 0).param_value == 0
        assert t.set_param("FS_GCS_ENABL", 1).param_value == 1
        on = t.wait("STATUSTEXT", 8.0, lambda m: m.text.startswith("GCS Failsafe On"))
        assert on is not None and on.text == "GCS Failsafe On: GUIDED"
        hb = t.heartbeat()
        assert hb.custom_mode == GUIDED and hb.system_status == M.MAV_STATE_CRITICAL
        t.fly(2.0, gcs_beat, every_s=0.5)
        assert "GCS Failsafe Off" in t.texts[-5:]
        assert t.heartbeat().system_status == M.MAV_STATE_ACTIVE
        assert t.mode(FBWA) == 0  # silence again, in a mode that cannot "continue"
        on = t.wait("STATUSTEXT", 10.0, lambda m: m.text.startswith("GCS Failsafe On"))
        assert on is not None and on.text == "GCS Failsafe On: RTL"
        assert t.heartbeat(lambda h: h.custom_mode == RTL) is not None
    finally:
        t.set_param("FS_GCS_ENABL", 0)
        t.fly(2.0, gcs_beat, every_s=0.5)
        t.mode(GUIDED)
