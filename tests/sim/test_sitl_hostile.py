"""Hostile MAVLink into our SITL (issue 12): what an attacker on loopback found, each refused.

The vehicle is a real one-vehicle fleet stepped in lock step in this process (what a
``skyform sitl`` worker runs), spoken to over UDP on 127.0.0.1 (tests/_mavfuzz.SitlTarget).
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests._mavfuzz import GCS_SYSID, SYSID, SitlTarget, reset_parser

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # isort: skip

M = mavlink
NAN, INF = math.nan, math.inf
DENIED, ACCEPTED = M.MAV_RESULT_DENIED, M.MAV_RESULT_ACCEPTED
# a point 300 m north of the origin (47.0, 8.0), degE7
LAT, LON = 470_027_000, 80_000_000


@pytest.fixture
def sitl():
    t = SitlTarget()
    yield t
    t.close()


def _snapshot(t: SitlTarget) -> dict[str, object]:
    p = t.sv.personality
    return {
        "guided": p.guided_status(t.fleet.time_s),
        "armed": p.armed,
        "params": dict(p.params),
        "rates": {k: s.interval_s for k, s in t.sv.endpoint._sched.items()},
    }


def _assert_flying(t: SitlTarget) -> None:
    t.step(5.0)  # NaN accepted into the simulation killed the worker seconds later
    h = t.health()
    assert h.ok, h.problems
    st = t.sv.vehicle.state()
    assert st.alt_m > 700 and st.airspeed_mps > 20


# (kind, command, params, z): every one of these raised "cannot convert float NaN to integer"
# inside the worker, or was ACKed and poisoned the simulation
BAD_COMMANDS = [
    ("long", M.MAV_CMD_DO_SET_MODE, (1, NAN), 0.0),
    ("long", M.MAV_CMD_DO_SET_MODE, (INF, 15), 0.0),
    ("long", M.MAV_CMD_DO_SET_MODE, (1, INF), 0.0),
    ("long", M.MAV_CMD_DO_SET_MODE, (1, -INF), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_SPEED, (NAN, 35, 0), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_SPEED, (0, 35, NAN), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_SPEED, (0, NAN, 0), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_HEADING, (NAN, 90, 1), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_HEADING, (0, 90, NAN), 0.0),
    ("int", M.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, NAN), 350.0),
    ("long", M.MAV_CMD_DO_CHANGE_SPEED, (NAN, 35, -1), 0.0),
    ("long", M.MAV_CMD_DO_CHANGE_SPEED, (0, NAN, -1), 0.0),
    ("int", M.MAV_CMD_DO_REPOSITION, (-1, NAN, 0, 0), 300.0),
    ("int", M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, 0), NAN),
    ("int", M.MAV_CMD_DO_REPOSITION, (-1, 1, 0, 0), INF),
    ("long", M.MAV_CMD_SET_MESSAGE_INTERVAL, (NAN, 100_000), 0.0),
    ("long", M.MAV_CMD_SET_MESSAGE_INTERVAL, (INF, 100_000), 0.0),
    ("long", M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, NAN), 0.0),
    ("long", M.MAV_CMD_SET_MESSAGE_INTERVAL, (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, INF), 0.0),
    ("long", M.MAV_CMD_GET_MESSAGE_INTERVAL, (NAN,), 0.0),
    ("long", M.MAV_CMD_REQUEST_MESSAGE, (NAN,), 0.0),
    ("long", M.MAV_CMD_REQUEST_MESSAGE, (-INF,), 0.0),
    ("long", M.MAV_CMD_DO_SET_MISSION_CURRENT, (NAN, 0), 0.0),
    ("long", M.MAV_CMD_DO_CHANGE_ALTITUDE, (NAN, 3), 0.0),
    ("long", M.MAV_CMD_DO_CHANGE_ALTITUDE, (300, NAN), 0.0),
    ("long", M.MAV_CMD_COMPONENT_ARM_DISARM, (NAN, NAN), 0.0),
    ("long", M.MAV_CMD_COMPONENT_ARM_DISARM, (0, NAN), 0.0),
]


@pytest.mark.parametrize("kind,command,params,z", BAD_COMMANDS)
def test_non_finite_command_parameters_are_denied_and_change_nothing(
    sitl, kind, command, params, z
):
    before = _snapshot(sitl)
    if kind == "long":
        res = sitl.command(command, *params, 0.0, 0.0, z)
    else:
        res = sitl.command_int(command, *params, x=LAT, y=LON, z=z)
    assert res == DENIED
    assert _snapshot(sitl) == before
    assert sitl.sv.personality.mode_name() == "GUIDED"
    # the same vehicle still takes a valid command and keeps flying
    assert sitl.command_int(M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 35, 0) == ACCEPTED
    _assert_flying(sitl)


def test_nan_arm_disarm_never_disarms_a_flying_px4():
    t = SitlTarget("px4")
    try:
        assert t.command(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN, NAN) == DENIED
        assert t.command(M.MAV_CMD_DO_SET_MODE, 1, 4, NAN) == DENIED
        assert t.command_int(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, x=LAT, y=LON, z=NAN) == DENIED
        assert t.sv.personality.armed and t.sv.personality.mode_name() == "POSCTL"
        _assert_flying(t)
    finally:
        t.close()


def _param_set(t: SitlTarget, name: str, value: float) -> list:
    t.receive()
    msg = t.mav.param_set_encode(SYSID, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    t.send(msg.pack(t.mav))
    t.step(0.1)
    return [m for m in t.receive() if m.get_type() == "PARAM_VALUE" and m.param_id == name]


@pytest.mark.parametrize(
    "name,value",
    [
        ("MAV_GCS_SYSID", NAN),
        ("AIRSPEED_CRUISE", NAN),
        ("AIRSPEED_CRUISE", INF),
        ("AIRSPEED_CRUISE", 1e30),
        ("ROLL_LIMIT_DEG", -INF),
        ("FS_LONG_TIMEOUT", NAN),
        ("WP_LOITER_RAD", NAN),
    ],
)
def test_nan_inf_or_absurd_param_set_is_refused(sitl, name, value):
    before = sitl.sv.personality.params[name]
    answers = _param_set(sitl, name, value)
    if math.isfinite(value):  # out of range: refused, the answer carries the unchanged value
        assert [a.param_value for a in answers] == [pytest.approx(before)]
    else:  # NaN / inf: ignored without an answer, as the real ArduPlane 4.7 does (measured)
        assert answers == []
    assert sitl.sv.personality.params[name] == before
    assert sitl.sv.endpoint.invalid_count == 1
    _assert_flying(sitl)
    assert _param_set(sitl, "AIRSPEED_CRUISE", 33.0)[0].param_value == pytest.approx(33.0)


def test_nan_quaternion_never_commands_a_bank(sitl):
    quiet = SitlTarget()  # the same vehicle left alone: the simulation is deterministic
    try:
        for _ in range(40):  # 2 s of a 20 Hz stream of NaN attitudes
            msg = sitl.mav.set_attitude_target_encode(0, SYSID, 1, 198, [NAN] * 4, 0, 0, 0, 0.5)
            sitl.send(msg.pack(sitl.mav))
            sitl.step(0.05)
            quiet.step(0.05)
        # GUIDED keeps loitering about its entry point, exactly as without the NaNs (the NaN
        # roll used to be clamped to the roll limit: a full right bank)
        assert sitl.sv.vehicle.state().roll_rad == quiet.sv.vehicle.state().roll_rad
    finally:
        quiet.close()
    assert sitl.sv.personality.guided_status(sitl.fleet.time_s)["roll_override"] is False
    assert sitl.sv.personality.invalid == 40
    # a valid -20 deg roll is still flown
    q = [math.cos(math.radians(-10)), math.sin(math.radians(-10)), 0.0, 0.0]
    msg = sitl.mav.set_attitude_target_encode(0, SYSID, 1, 198, q, 0, 0, 0, 0.5)
    for _ in range(60):
        sitl.send(msg.pack(sitl.mav))
        sitl.step(0.05)
    assert -26 < math.degrees(sitl.sv.vehicle.state().roll_rad) < -14


def test_nan_message_interval_does_not_stop_a_stream(sitl):
    gpi = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    assert sitl.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, gpi, NAN) == DENIED
    sitl.receive()
    sitl.step(2.0)
    n = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in sitl.receive())
    assert n >= 18  # still 10 Hz


def test_nan_mission_items_are_refused_with_the_parameter_named(sitl):
    t = sitl
    # a guided "go there" item (current = 2) with NaN latitude: round(NaN) killed the worker
    item = t.mav.mission_item_encode(SYSID, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, NAN, 8.0, 300, 0)
    t.send(item.pack(t.mav))
    t.step(0.1)
    acks = [m for m in t.receive() if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [M.MAV_MISSION_INVALID_PARAM5_X]
    item = t.mav.mission_item_int_encode(SYSID, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, LAT, LON, INF, 0)
    t.send(item.pack(t.mav))
    t.step(0.1)
    acks = [m for m in t.receive() if m.get_type() == "MISSION_ACK"]
    assert [a.type for a in acks] == [M.MAV_MISSION_INVALID_PARAM7]
    _assert_flying(t)


def test_a_garbage_datagram_never_swallows_the_next_ones(sitl):
    # one 22-byte datagram that opens a 267-byte frame: its parser state used to carry over
    sitl.send(bytes([0xFD, 0xFF, 0x00]) + bytes(range(19)))
    sitl.step(0.05)
    results = []
    for _ in range(10):
        results.append(sitl.command(M.MAV_CMD_GET_HOME_POSITION))
    assert results == [ACCEPTED] * 10


def test_a_megabyte_of_junk_then_the_health_check_is_answered(sitl):
    junk = bytes([0xFE]) + bytes([0xFE, 0xFF] * 499) + b"\x01"
    for _ in range(1050):  # 1.05 MB of 0xFE-prefixed junk in 1000-byte datagrams
        sitl.send(junk)
        if _ % 50 == 0:
            sitl.step(0.025)
    sitl.step(0.1)
    assert sitl.command(M.MAV_CMD_GET_HOME_POSITION) == ACCEPTED
    h = sitl.health()
    assert h.ok, h.problems


def _other_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _drain(s: socket.socket) -> list:
    p = M.MAVLink(None)
    out = []
    while True:
        try:
            data = s.recv(65536)
        except BlockingIOError:
            return out
        reset_parser(p)
        out += [m for m in p.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]


def test_garbage_from_another_port_never_redirects_telemetry(sitl):
    evil = _other_socket()
    try:
        # one unparseable 12-byte datagram starting 0xFD used to take all the telemetry
        evil.sendto(bytes([0xFD, 0x01, 0, 0, 0, 1, 1, 0, 0, 0, 0xAA, 0xBB]), sitl.addr)
        sitl.step(3.0)
        got = sitl.receive()
        assert sum(m.get_type() == "HEARTBEAT" for m in got) >= 3
        assert _drain(evil) == []
        # a valid frame from another port while the GCS talks: answered, but no telemetry
        hb = sitl.mav.heartbeat_encode(6, 8, 0, 0, 0)
        for _ in range(3):
            sitl.send(hb.pack(sitl.mav))  # the GCS's own 1 Hz heartbeat
            evil.sendto(hb.pack(sitl.mav), sitl.addr)
            evil.sendto(
                sitl.mav.command_long_encode(
                    SYSID, 1, M.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0
                ).pack(sitl.mav),
                sitl.addr,
            )
            sitl.step(1.0)
        seen = _drain(evil)
        assert {m.get_type() for m in seen} <= {"COMMAND_ACK", "HOME_POSITION"}
        assert sum(m.get_type() == "COMMAND_ACK" for m in seen) == 3
        assert sum(m.get_type() == "HEARTBEAT" for m in sitl.receive()) >= 3
        assert sitl.sv.endpoint.peer_changes == 0
    finally:
        evil.close()


def test_a_gcs_that_moves_port_gets_the_telemetry_after_the_old_one_fell_silent(sitl):
    moved = _other_socket()
    try:
        hb = sitl.mav.heartbeat_encode(6, 8, 0, 0, 0)
        # the old port falls silent; the new one speaks every second
        for _ in range(5):
            moved.sendto(hb.pack(sitl.mav), sitl.addr)
            sitl.step(1.0)
        seen = _drain(moved)
        assert sum(m.get_type() == "HEARTBEAT" for m in seen) >= 1
        assert sitl.sv.endpoint.peer_changes == 1
        sitl.receive()
        sitl.step(2.0)
        assert not any(m.get_type() == "HEARTBEAT" for m in sitl.receive())
    finally:
        moved.close()


def test_a_udpin_vehicle_keeps_its_configured_peer():
    from sim.fleet import Fleet
    from tests._sitl import one_vehicle_spec

    gcs = _other_socket()
    evil = _other_socket()
    spec = one_vehicle_spec()
    link = f"udpin:127.0.0.1:{gcs.getsockname()[1]}"
    fleet = Fleet(spec, links={"a": link})
    try:
        addr = fleet.addresses()["a"]
        mav = M.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
        for _ in range(5):  # a stranger speaking valid MAVLink, the GCS silent
            evil.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), addr)
            fleet.step_until(fleet.time_s + 1.0)
        assert sum(m.get_type() == "HEARTBEAT" for m in _drain(gcs)) >= 4
        assert not any(m.get_type() == "HEARTBEAT" for m in _drain(evil))
    finally:
        fleet.close()
        gcs.close()
        evil.close()


# ------------------------------------------------------------- `skyform sitl` owns its workers
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "formation_c172p_4.yaml"


def _mission_file(tmp_path: Path) -> tuple[Path, list[int]]:
    socks = [_other_socket() for _ in range(4)]
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    text = EXAMPLE.read_text()
    for i, p in enumerate(ports):
        text = text.replace(f"udpout:127.0.0.1:1456{i + 1}", f"udpout:127.0.0.1:{p}")
    path = tmp_path / "m.yaml"
    path.write_text(text)
    return path, ports


def _sitl(path: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mission", "sitl", str(path), "--speedup", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _serving(p: subprocess.Popen) -> list[int]:
    """Wait for the five start-up lines; the worker pids."""
    for _ in range(5):
        assert p.stdout.readline(), p.stderr.read()
    return [int(x) for x in Path(f"/proc/{p.pid}/task/{p.pid}/children").read_text().split()]


def _ports_free(ports: list[int], within_s: float = 5.0) -> bool:
    t_end = time.monotonic() + within_s
    while True:
        try:
            for port in ports:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    s.bind(("127.0.0.1", port))
                finally:
                    s.close()
            return True
        except OSError:
            if time.monotonic() > t_end:
                return False
            time.sleep(0.1)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_second_sitl_on_the_same_ports_exits_2_and_sigterm_stops_every_worker(tmp_path):
    path, ports = _mission_file(tmp_path)
    first = _sitl(path)
    try:
        workers = _serving(first)
        assert len(workers) == 2
        second = _sitl(path)
        try:
            _out, err = second.communicate(timeout=60)
        finally:
            second.kill() if second.poll() is None else None
        assert second.returncode == 2, err
        assert f"cannot bind udp 127.0.0.1:{ports[0]}: Address already in use" in err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        # the first one still serves its vehicles
        c = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        c.settimeout(5)
        mav = M.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
        c.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), ("127.0.0.1", ports[1]))
        assert c.recv(65536)
        c.close()
        first.send_signal(signal.SIGTERM)
        out, err = first.communicate(timeout=30)
    finally:
        first.kill() if first.poll() is None else None
    assert first.returncode == 0, err
    assert "vehicle d: mode FBWA" in out and "Traceback" not in err
    assert not any(_alive(w) for w in workers)
    assert _ports_free(ports, within_s=0.5)


def test_a_dead_worker_is_reported_by_vehicle_and_sitl_exits_3(tmp_path):
    path, ports = _mission_file(tmp_path)
    p = _sitl(path)
    try:
        workers = _serving(p)
        os.kill(workers[0], signal.SIGKILL)  # the worker flying a and c
        out, err = p.communicate(timeout=30)
    finally:
        p.kill() if p.poll() is None else None
    assert p.returncode == 3, (out, err)
    assert (
        f"sitl: vehicles a (sysid 1), c (sysid 3) stopped: SITL worker (pid {workers[0]}) "
        "died, killed by signal 9" in err
    )
    assert "Traceback" not in err
    assert "vehicle b: mode FBWA" in out  # the others were stopped and summarised
    assert not any(_alive(w) for w in workers)
    assert _ports_free(ports, within_s=0.5)


def test_a_killed_sitl_takes_its_workers_with_it(tmp_path):
    path, ports = _mission_file(tmp_path)
    p = _sitl(path)
    try:
        workers = _serving(p)
        p.kill()  # SIGKILL: no handler runs in the parent
        p.communicate(timeout=10)
    finally:
        p.kill() if p.poll() is None else None
    assert _ports_free(ports, within_s=5.0)
    t_end = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < t_end:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


def test_set_targets_refuses_non_finite_targets(sitl):
    v = sitl.sv.vehicle
    before = dict(v.targets)
    for kw in ({"roll_rad": NAN}, {"airspeed_mps": INF}, {"altitude_m": -INF}):
        with pytest.raises(ValueError, match="must be finite"):
            v.set_targets(**kw, heading_rad=0.5)
    assert v.targets == before  # nothing half-set
