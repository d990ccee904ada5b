"""Real ground-station clients against ``skyform sitl`` (the CLI, as a subprocess, loopback only).

* MAVProxy (the ``MAVProxy`` package, driven through its stdin): mode change, forced disarm and
  arm, ``param show``, ``wp list``, ``guided LAT LON ALT``; each checked in MAVProxy's own
  output and in what the vehicle reported (MAVProxy's telemetry log, and the summary
  ``skyform sitl`` prints when it stops).
* MAVSDK (``mavsdk.asyncio``, the native 4.x binding): it discovers the autopilot, sees home,
  a GPS fix with satellites, ``health.is_armable``, and ArduPilot's parameter types.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from _ports import free_udp_ports

from planner.core.atmosphere import tas_to_eas
from tests._sitl import mavutil

M = mavutil.mavlink
ORIGIN = (46.9125, 7.4990, 510.0)
#: the c172p's v_min 30 m/s TAS as the EAS ArduPlane holds (INT16: rounded down) at 810 m
AIRSPEED_MIN_EAS = math.floor(tas_to_eas(30.0, 810.0))
MISSION = """\
name: clients
origin: {{lat_deg: {lat}, lon_deg: {lon}, alt_m: {alt}}}
vehicles:
  - id: a
    sysid: 1
    airframe: c172p
    initial: {{north_m: 0, east_m: 0, up_m: 300, heading_deg: 0, airspeed_mps: 40}}
    link: udpout:127.0.0.1:{port}
mission:
  type: rigid_formation
  dt_s: 0.5
  duration_max_s: 600
  cruise_mps: 40
  acceptance_radius_m: 150
  waypoints:
    - {{north_m: 2000, east_m: 0}}
    - {{north_m: 4000, east_m: 0}}
  offsets:
    a: {{forward_m: 0, right_m: 0}}
"""


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[tuple[int, subprocess.Popen[str]]]:
    """``skyform sitl`` serving one c172p at real time; yields (port, process)."""
    (port,) = free_udp_ports(1)
    lat, lon, alt = ORIGIN
    mission = tmp_path / "clients.yaml"
    mission.write_text(MISSION.format(lat=lat, lon=lon, alt=alt, port=port))
    p = subprocess.Popen(
        [sys.executable, "-m", "mission", "sitl", str(mission), "--processes", "1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = p.stdout.readline()  # type: ignore[union-attr]
        assert f"listening on udp 127.0.0.1:{port}" in line, line + p.stderr.read()  # type: ignore[union-attr]
        assert p.stdout.readline().startswith("sitl: 1 vehicles")  # type: ignore[union-attr]
        yield port, p
    finally:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


def _stop(p: subprocess.Popen[str]) -> str:
    """Ctrl-C ``skyform sitl``; its summary output."""
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=20)
    assert p.returncode == 0, err
    return out


class MavProxy:
    """MAVProxy as a user runs it, its console read from stdout in a thread."""

    def __init__(self, port: int, state_dir: Path) -> None:
        exe = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
        assert exe is not None, "MAVProxy is not installed (pip install MAVProxy)"
        self.lines: list[str] = []
        self.state_dir = state_dir
        self.p = subprocess.Popen(
            [sys.executable, exe, f"--master=udpout:127.0.0.1:{port}", "--nowait",
             f"--state-basedir={state_dir}", "--target-system=1"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            cwd=state_dir,
            start_new_session=True,  # its own process group: MAVProxy forks a helper process
        )  # fmt: skip
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.p.stdout:  # type: ignore[union-attr]
            self.lines.append(line.rstrip())

    def expect(self, pattern: str, timeout_s: float = 15.0, start: int = 0) -> re.Match[str]:
        """The first console line from ``start`` on matching ``pattern`` (fails on timeout)."""
        rx = re.compile(pattern)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for line in self.lines[start:]:
                m = rx.search(line)
                if m is not None:
                    return m
            time.sleep(0.1)
        raise AssertionError(f"MAVProxy never printed {pattern!r}; last lines: {self.lines[-15:]}")

    def run(self, command: str, pattern: str, timeout_s: float = 15.0) -> re.Match[str]:
        """Type ``command``; the first new console line matching ``pattern``."""
        start = len(self.lines)
        self.p.stdin.write(command + "\n")  # type: ignore[union-attr]
        self.p.stdin.flush()  # type: ignore[union-attr]
        return self.expect(pattern, timeout_s, start)

    def close(self) -> None:
        """Stop this MAVProxy and the helper it forked (its process group, which is ours)."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.p.pid, sig)
            try:
                self.p.wait(5)
                break
            except subprocess.TimeoutExpired:
                continue
        time.sleep(0.2)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.p.pid, signal.SIGKILL)  # a helper that outlived its parent


def test_mavproxy_drives_skyform_sitl(sitl, tmp_path: Path) -> None:
    port, proc = sitl
    mp = MavProxy(port, tmp_path)
    try:
        mp.expect(r"Detected vehicle 1:1", 20)
        mp.expect(r"Received 1401 parameters", 30)  # the real table (MAVFTP is NAKed)
        mp.run("mode LOITER", r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED")
        mp.expect(r"Mode LOITER")
        mp.run("disarm force", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"DISARMED")
        mp.run("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED")
        mp.expect(r"\bARMED", start=len(mp.lines) - 5)
        m = mp.run("param show AIRSPEED_MIN", r"AIRSPEED_MIN\s+(\S+)")
        # the c172p's envelope (not ArduPilot's trainer), as EAS at its 810 m AMSL
        assert float(m.group(1)) == AIRSPEED_MIN_EAS
        mp.run("wp list", r"Requesting 1 waypoints")
        m = mp.expect(r"^16 0 ([-\d.]+) ([-\d.]+) ([-\d.]+) .*cur=0 auto=1")
        assert [round(float(x), 4) for x in m.groups()] == [46.9125, 7.499, 510.0]  # home
        mp.run("mode GUIDED", r"Mode GUIDED")
        mp.run("guided 46.92 7.50 350", r"Guided \(46.92, 7.5\) 350.0 frame 3")
        mp.expect(r"Got COMMAND_ACK: DO_REPOSITION: ACCEPTED")
        m = mp.run("status HEARTBEAT", r"HEARTBEAT \{(.*)\}")
        assert "base_mode : 217" in m.group(1) and "custom_mode : 15" in m.group(1)
        time.sleep(2.0)  # a few POSITION_TARGET_GLOBAL_INT into the log
    finally:
        mp.close()
    # the vehicle's side of it, as it reported it to MAVProxy (MAVProxy's telemetry log)
    log = mavutil.mavlink_connection(str(tmp_path / "mav.tlog"))
    seen: dict[str, list] = {}
    while (msg := log.recv_match(blocking=False)) is not None:
        if msg.get_srcSystem() == 1:
            seen.setdefault(msg.get_type(), []).append(msg)
    hb = seen["HEARTBEAT"]
    assert any(not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED for h in hb)  # the forced disarm
    assert hb[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED and hb[-1].custom_mode == 15
    assert {h.custom_mode for h in hb} >= {5, 12, 15}  # FBWA at start, LOITER, GUIDED
    pv = [v for v in seen["PARAM_VALUE"] if v.param_id == "AIRSPEED_MIN"]
    assert pv and pv[-1].param_type == M.MAV_PARAM_TYPE_INT16
    assert pv[-1].param_value == AIRSPEED_MIN_EAS
    assert seen["MISSION_COUNT"][-1].count == 1
    tgt = seen["POSITION_TARGET_GLOBAL_INT"][-1]  # the guided point and its altitude
    assert (round(tgt.lat_int * 1e-7, 4), round(tgt.lon_int * 1e-7, 4)) == (46.92, 7.5)
    assert abs(tgt.alt - (ORIGIN[2] + 350.0)) < 0.5
    # and what skyform sitl says when it stops
    assert re.search(r"vehicle a: mode GUIDED, rx [1-9]", _stop(proc))


def test_mavsdk_sees_home_gps_and_armable(sitl) -> None:
    port, proc = sitl
    from mavsdk.asyncio import Configuration, Mavsdk
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.component_type import ComponentType

    async def session() -> dict[str, object]:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as m:
            await m.add_any_connection(f"udpout://127.0.0.1:{port}")
            system = await m.first_autopilot(timeout_s=15.0)
            assert system is not None, "MAVSDK found no autopilot"
            tel = TelemetryAsync(system)
            health = home = gps = None
            end = time.monotonic() + 20.0
            while time.monotonic() < end:  # health starts all False until SYS_STATUS arrives
                health, home, gps = await tel.health(), await tel.home(), await tel.gps_info()
                if health.is_armable and health.is_home_position_ok and gps.num_satellites:
                    break
                await asyncio.sleep(0.2)
            prm = ParamAsync(system)
            types: dict[str, object] = {"AIRSPEED_MIN int": await prm.get_param_int("AIRSPEED_MIN")}
            try:  # INT16 on ArduPlane: a float read is refused, as on the real autopilot
                await prm.get_param_float("AIRSPEED_MIN")
                types["AIRSPEED_MIN float"] = "read"
            except Exception as e:
                types["AIRSPEED_MIN float"] = str(e)
            types["AIRSPEED_CRUISE float"] = await prm.get_param_float("AIRSPEED_CRUISE")
            return {
                "health": health,
                "home": home,
                "gps": gps,
                "armed": await tel.armed(),
                "types": types,
            }

    got = asyncio.run(session())
    health, home, gps = got["health"], got["home"], got["gps"]
    assert health.is_armable, health  # type: ignore[attr-defined]
    assert health.is_home_position_ok and health.is_global_position_ok, health  # type: ignore[attr-defined]
    assert got["armed"] is True
    assert abs(home.latitude_deg - ORIGIN[0]) < 1e-6  # type: ignore[attr-defined]
    assert abs(home.longitude_deg - ORIGIN[1]) < 1e-6  # type: ignore[attr-defined]
    assert abs(home.absolute_altitude_m - ORIGIN[2]) < 0.1  # type: ignore[attr-defined]
    assert gps.num_satellites >= 6 and int(gps.fix_type) >= 3, gps  # type: ignore[attr-defined]
    types = got["types"]
    assert types["AIRSPEED_MIN int"] == AIRSPEED_MIN_EAS, types
    assert types["AIRSPEED_CRUISE float"] == pytest.approx(tas_to_eas(40.0, 810.0), abs=0.01)
    assert "WRONG_TYPE" in str(types["AIRSPEED_MIN float"]), types
    assert re.search(r"vehicle a: mode FBWA, rx [1-9]", _stop(proc))
