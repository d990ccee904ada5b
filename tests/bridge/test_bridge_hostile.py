"""The bridge is as strict with what a vehicle sends as the SITL is with a GCS (issue 12).

A real :class:`MavLink` on a running :class:`Hub` with a :class:`TelemetryTracker` (as the
bridge wires them) hears a UDP socket we control playing the vehicle (tests/_mavfuzz.py).
"""

from __future__ import annotations

import math
import socket
import time

import pytest

from autopilot_bridge.link import Hub, MavLink
from autopilot_bridge.telemetry import TelemetryTracker, check_message
from planner.core.frames import LocalFrame
from tests._mavfuzz import GOOD, SYSID, BridgeTarget

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # isort: skip

M = mavlink
NAN, INF = math.nan, math.inf


@pytest.fixture
def bridge():
    t = BridgeTarget()
    yield t
    t.close()


def _bad_telemetry(mav: M.MAVLink) -> list:
    g = GOOD
    return [
        mav.vfr_hud_encode(NAN, 30.0, 57, 55, 800.0, 1.0),
        mav.vfr_hud_encode(31.0, 30.0, 57, 55, INF, 1.0),
        mav.vfr_hud_encode(-5.0, 30.0, 57, 55, 800.0, 1.0),
        mav.attitude_encode(1000, INF, 0.0, 1.0, 0.0, 0.0, 0.0),
        mav.attitude_encode(1000, 0.1, NAN, 1.0, 0.0, 0.0, 0.0),
        mav.attitude_encode(1000, 0.1, 0.0, 1.0, 0.0, 0.0, 1e9),
        mav.global_position_int_encode(1000, 2_000_000_000, g["lon"], g["alt_mm"], 0, 0, 0, 0, 0),
        mav.global_position_int_encode(1000, g["lat"], g["lon"], g["alt_mm"], 0, 0, 0, 0, 40000),
        mav.aoa_ssa_encode(1000, NAN, 0.0),
        mav.wind_encode(NAN, 5.0, 0.0),
    ]


def test_nan_inf_and_out_of_range_telemetry_is_dropped_whole_and_counted(bridge):
    bridge.send_good()
    bridge.settle()
    before = bridge.tracker.state()
    assert before is not None and math.isfinite(before.airspeed_mps)
    bad = _bad_telemetry(bridge.mav)
    for m in bad:  # one per datagram, and all of them in one more datagram
        bridge.send(bytes(m.pack(bridge.mav)))
    bridge.send(b"".join(bytes(m.pack(bridge.mav)) for m in bad))
    bridge.settle()
    assert bridge.link.stats.invalid == 2 * len(bad)
    after = bridge.tracker.state()
    assert after == before  # nothing half-applied: the last valid sample stands
    assert bridge.tracker.wind_ne() == (NAN, NAN) or not any(
        map(math.isnan, bridge.tracker.wind_ne())
    )
    assert bridge.nan_fields() == []
    h = bridge.health()
    assert h.ok, h.problems


def test_the_tracker_checks_again_for_replays():
    """tlog replays feed the tracker directly: it refuses the same messages."""
    mav = M.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    tr = TelemetryTracker(SYSID, LocalFrame(47.0, 8.0, 500.0), airspeed_is_eas=False)
    for m in _bad_telemetry(mav):
        m.pack(mav)
        assert check_message(m) is not None
        assert tr.update(m, 1.0) is False
    assert tr.rejected == 10 and tr.state() is None and tr.hud is None and tr.att is None


def test_a_bogus_ack_result_never_resolves_a_command(bridge):
    fut = bridge.link.command_long(M.MAV_CMD_DO_SET_MODE, 1, 15, timeout_s=1.0, retries=2)
    ack = bridge.mav.command_ack_encode(M.MAV_CMD_DO_SET_MODE, 200, 0, 0, 255, 190)
    bridge.send(bytes(ack.pack(bridge.mav)))
    bridge.settle()
    assert not fut.done() and bridge.link.stats.invalid == 1
    ack = bridge.mav.command_ack_encode(M.MAV_CMD_DO_SET_MODE, 0, 0, 0, 255, 190)
    bridge.send(bytes(ack.pack(bridge.mav)))
    assert fut.result(timeout=3) == M.MAV_RESULT_ACCEPTED


def test_a_nan_param_value_is_dropped(bridge):
    got = []
    bridge.link.add_handler(lambda m, t: got.append(m) if m.get_type() == "PARAM_VALUE" else None)
    pv = bridge.mav.param_value_encode(b"AIRSPEED_MIN", NAN, M.MAV_PARAM_TYPE_REAL32, 1, 0)
    bridge.send(bytes(pv.pack(bridge.mav)))
    pv = bridge.mav.param_value_encode(b"AIRSPEED_MIN", 22.0, M.MAV_PARAM_TYPE_REAL32, 1, 0)
    bridge.send(bytes(pv.pack(bridge.mav)))
    bridge.settle()
    assert [m.param_value for m in got] == [22.0]


def test_one_udp_datagrams_garbage_never_swallows_the_next(bridge):
    bridge.settle()
    n0 = bridge.link.stats.received
    bridge.send(bytes([0xFD, 0xFF, 0x00]) + bytes(range(19)))  # opens a 267-byte frame
    hb = bridge.mav.heartbeat_encode(1, 3, 217, 15, 4)
    for _ in range(10):
        bridge.send(bytes(hb.pack(bridge.mav)))
    bridge.settle()
    assert bridge.link.stats.received - n0 == 10


def test_a_tcp_stream_resynchronises_after_junk():
    """Streams keep their parser state (frames may span reads); pymavlink resynchronises on
    the next start byte after junk, so a stream of heartbeats gets through again."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]
    hub = Hub().start()
    link = MavLink(f"tcp:127.0.0.1:{port}", SYSID, name="tcp")
    conn, _ = srv.accept()
    hub.add(link)
    try:
        mav = M.MAVLink(None, srcSystem=SYSID, srcComponent=1)
        hb = bytes(mav.heartbeat_encode(1, 3, 217, 15, 4).pack(mav))
        junk = bytes([0xFD, 0xFF, 0x00]) + bytes(range(256)) * 4 + bytes([0xFE, 0xFF] * 100)
        conn.sendall(hb + junk)
        for _ in range(40):
            conn.sendall(hb)
            time.sleep(0.005)
        t_end = time.monotonic() + 3
        while time.monotonic() < t_end and link.stats.received < 30:
            time.sleep(0.05)
        # the junk may eat the heartbeats inside one false frame (<= 280 bytes), no more
        assert link.stats.received >= 30, link.stats
        assert link.stats.bad >= 1
    finally:
        hub.close()
        link.close()
        conn.close()
        srv.close()


def _udpin_bridge() -> tuple[Hub, MavLink, int]:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    hub = Hub().start()
    link = MavLink(f"udpin:127.0.0.1:{port}", SYSID, name="udpin")
    hub.add(link)
    return hub, link, port


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.3)
    return s


def _commands_seen(s: socket.socket, seconds: float) -> int:
    n = 0
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        try:
            data = s.recv(65536)
        except TimeoutError:
            continue
        p = M.MAVLink(None)
        n += sum(m.get_type() == "COMMAND_LONG" for m in p.parse_buffer(data) or [])
    return n


def test_udpin_bridge_never_follows_garbage_or_a_stranger_while_the_vehicle_talks():
    hub, link, port = _udpin_bridge()
    vehicle, evil = _sock(), _sock()
    mav = M.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    hb = bytes(mav.heartbeat_encode(1, 3, 217, 15, 4).pack(mav))
    try:
        vehicle.sendto(hb, ("127.0.0.1", port))
        link.wait_heartbeat(3)
        evil.sendto(bytes([0xFD, 0x01, 0, 0, 0, 1, 1, 0, 0, 0, 0xAA, 0xBB]), ("127.0.0.1", port))
        evil.sendto(hb, ("127.0.0.1", port))  # a valid frame, but the vehicle is not silent
        time.sleep(0.2)
        link.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148, timeout_s=0.2, retries=1)
        assert _commands_seen(evil, 0.6) == 0
        assert link.transport.peer_changes == 0
        # the vehicle falls silent past the (shortened) silence limit: a valid sender takes over
        link.transport.peer_silence_s = 0.3
        time.sleep(0.5)
        evil.sendto(hb, ("127.0.0.1", port))
        time.sleep(0.2)
        link.command_long(M.MAV_CMD_REQUEST_MESSAGE, 148, timeout_s=0.2, retries=0)
        assert _commands_seen(evil, 0.6) >= 1
        assert link.transport.peer_changes == 1
    finally:
        hub.close()
        link.close()
        vehicle.close()
        evil.close()


def test_nothing_non_finite_goes_out(bridge):
    with pytest.raises(ValueError, match="p2 must be finite"):
        bridge.link.command_long(M.MAV_CMD_DO_SET_MODE, 1, NAN)
    with pytest.raises(ValueError, match="z must be finite"):
        bridge.link.command_int(M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, z=INF)
    with pytest.raises(ValueError, match="must be finite"):
        bridge.link.send_attitude_target(0, 198, [NAN, 0.0, 0.0, 0.0], 0.5)
    assert bridge.link.pending_commands() == []
    # DO_REPOSITION's yaw may say "current" with NaN (MAVLink's own convention)
    bridge.link.command_int(M.MAV_CMD_DO_REPOSITION, p4=NAN, timeout_s=0.1, retries=0)


def test_turn_rate_stays_finite_at_ninety_degrees_pitch():
    mav = M.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    tr = TelemetryTracker(SYSID, LocalFrame(47.0, 8.0, 500.0), airspeed_is_eas=False)
    g = GOOD
    for m in (
        mav.global_position_int_encode(1, g["lat"], g["lon"], g["alt_mm"], 0, 3000, 0, 0, 0),
        mav.attitude_encode(1, 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.2),
    ):
        m.pack(mav)
        tr.update(m, 1.0)
    assert tr.state().turn_rate_rps == pytest.approx(0.2)


def test_the_bridge_report_counts_the_invalid_messages():
    """What the link dropped shows in the end-of-flight report (``skyform fly``/``sim``'s
    report.json, ``vehicles[].bridge.invalid``), not only in the link's counters."""
    from autopilot_bridge.bridge import Bridge, BridgeConfig
    from planner.core.airframes import airframe
    from planner.core.spec import InitialState, VehicleSpec

    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    port = vehicle.getsockname()[1]
    env = airframe("c172p").envelope
    spec = VehicleSpec(
        "a", SYSID, "c172p", env, InitialState(0, 0, 300, 0, 40), f"udpout:127.0.0.1:{port}"
    )
    origin = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}
    b = Bridge([spec], origin, BridgeConfig(freeze_gc=False)).start()
    try:
        b.link("a").send_heartbeat()  # the bridge speaks first; we answer to where it sent from
        _, bridge_addr = vehicle.recvfrom(4096)
        mav = M.MAVLink(None, srcSystem=SYSID, srcComponent=1)
        bad = _bad_telemetry(mav)
        for m in bad:
            vehicle.sendto(bytes(m.pack(mav)), bridge_addr)
        deadline = time.monotonic() + 3.0
        while b.link("a").stats.invalid < len(bad) and time.monotonic() < deadline:
            time.sleep(0.02)
        (rep,) = b.report()
        assert rep.invalid == len(bad) and rep.received == 0
    finally:
        b.close(loiter=False)
        vehicle.close()
