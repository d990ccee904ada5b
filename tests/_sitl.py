"""Helpers for the SITL tests: a one-vehicle fleet served from a thread, and a pymavlink GCS."""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # mavutil speaks MAVLink 1 unless told (no signing)
from pymavlink import mavutil
from pymavlink.quaternion import QuaternionBase

from mission.schema import load_mission
from planner.core.airframes import AIRFRAMES
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from sim.fleet import Fleet

mavutil.set_dialect("ardupilotmega")  # re-read MAVLINK20 if mavutil was imported before

ORIGIN = {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}
SYSID = 7


def one_vehicle_spec(
    key_file: str | None = None, wind: WindSpec | None = None, airframe: str = "c172p"
) -> MissionSpec:
    env = AIRFRAMES[airframe].envelope
    v = VehicleSpec(
        "a",
        SYSID,
        airframe,
        env,
        InitialState(0, 0, 300, 0.0, 40.0),
        "udpout:127.0.0.1:0",
        key_file,
    )
    return MissionSpec("t", ORIGIN, (v,), wind, {})


@contextmanager
def served_fleet(spec: MissionSpec, speedup: float = 10.0, **kw: object) -> Iterator[Fleet]:
    """Run the fleet paced at ``speedup`` in a thread for the duration of the block."""
    fleet = Fleet(spec, **kw)  # type: ignore[arg-type]
    stop = threading.Event()
    th = threading.Thread(target=fleet.run, args=(speedup, math.inf, stop.is_set), daemon=True)
    th.start()
    try:
        yield fleet
    finally:
        stop.set()
        th.join(timeout=10)
        fleet.close()


def connect(fleet: Fleet, vid: str = "a", **kw: object) -> mavutil.mavfile:
    """A GCS (sysid 255) connected to the vehicle, after its first heartbeat."""
    host, port = fleet.addresses()[vid]
    c = mavutil.mavlink_connection(
        f"udpout:{host}:{port}", source_system=255, source_component=190, **kw
    )
    c.mav.heartbeat_send(
        mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
    )
    hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
    assert hb is not None, "no heartbeat from the SITL vehicle"
    return c


def ack(c: mavutil.mavfile, command: int, timeout: float = 3.0) -> int | None:
    """Wait for the COMMAND_ACK of ``command``; its result or None."""
    t_end = time.time() + timeout
    while time.time() < t_end:
        m = c.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if m is not None and m.command == command:
            return int(m.result)
    return None


def command_long(c: mavutil.mavfile, command: int, *params: float) -> int | None:
    p = (list(params) + [0.0] * 7)[:7]
    c.mav.command_long_send(SYSID, 1, command, 0, *p)
    return ack(c, command)


def command_int(
    c,
    command: int,
    *params: float,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
    frame: int = mavutil.mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
) -> int | None:
    p = (list(params) + [0.0] * 4)[:4]
    c.mav.command_int_send(SYSID, 1, frame, command, 0, 0, *p, x, y, z)
    return ack(c, command)


def set_mode(c: mavutil.mavfile, mode: int) -> int | None:
    """DO_SET_MODE (acknowledged); ArduPlane 4.7 changes mode on SET_MODE but never ACKs it."""
    return command_long(
        c,
        mavutil.mavlink.MAV_CMD_DO_SET_MODE,
        mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mode,
    )


def send_roll(c: mavutil.mavfile, roll_rad: float, type_mask: int = 198) -> None:
    q = QuaternionBase([roll_rad, 0.0, 0.0]).q
    c.mav.set_attitude_target_send(0, SYSID, 1, type_mask, [float(x) for x in q], 0, 0, 0, 0.5)


def drain(c: mavutil.mavfile, types: tuple[str, ...]) -> list:
    out = []
    while True:
        m = c.recv_match(type=list(types), blocking=False)
        if m is None:
            return out
        out.append(m)


@contextmanager
def cruising_fleet(
    mission: Path, only: list[str] | None = None, setup: Callable[[Fleet], None] | None = None
) -> Iterator[Fleet]:
    """The mission file's fleet cruising (wings level, an autopilot mode) at real time, in a thread.

    mission: the mission YAML; only: vehicle ids to serve (all when None); setup: called with
    the fleet before it runs.  Used by test_flight_fly and test_fly_connections."""
    fleet = Fleet(load_mission(mission), only=only, initial_mode="CRUISE")
    if setup is not None:
        setup(fleet)
    stop = threading.Event()
    th = threading.Thread(
        target=fleet.run, kwargs={"speedup": 1.0, "should_stop": stop.is_set}, daemon=True
    )
    th.start()
    try:
        yield fleet
    finally:
        stop.set()
        th.join(10)
        fleet.close()
