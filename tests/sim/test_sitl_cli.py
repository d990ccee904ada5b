"""`skyform sitl` as a subprocess: serves the vehicles, stops at --duration and on Ctrl-C."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from _ports import formation_on_free_ports

from tests._sitl import mavutil

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "formation_c172p_4.yaml"


def _start(args: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mission", "sitl", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_listening(p: subprocess.Popen, n: int) -> list[str]:
    lines = []
    while len(lines) < n + 1:
        line = p.stdout.readline()
        assert line, p.stderr.read()
        lines.append(line)
    return lines


def test_sitl_cli_serves_every_vehicle_and_stops_at_duration(tmp_path):
    path, ports = formation_on_free_ports(tmp_path, "m.yaml")
    p = _start([str(path), "--speedup", "10", "--duration", "40"])
    try:
        lines = _wait_listening(p, 4)
        listen = [
            int(m.group(1)) for m in (re.search(r"udp 127.0.0.1:(\d+)", x) for x in lines) if m
        ]
        assert listen == ports
        c = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ports[2]}", source_system=255)
        c.mav.heartbeat_send(6, 8, 0, 0, 0)
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_srcSystem() == 3
        assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        out, err = p.communicate(timeout=30)
    finally:
        p.kill() if p.poll() is None else None
    assert p.returncode == 0, err
    assert "stopped at t = 40.0 s" in out
    assert re.search(r"vehicle c: mode FBWA, rx [1-9]", out), out


def test_sitl_cli_stops_cleanly_on_ctrl_c(tmp_path):
    path, _ = formation_on_free_ports(tmp_path, "m.yaml")
    p = _start([str(path), "--speedup", "2"])
    try:
        _wait_listening(p, 4)
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=20)
    finally:
        p.kill() if p.poll() is None else None
    assert p.returncode == 0, err
    assert "Traceback" not in err
    assert "vehicle d: mode FBWA" in out


def test_sitl_cli_bad_mission_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(EXAMPLE.read_text().replace("udpout:127.0.0.1:14562", "tcp:127.0.0.1:14562"))
    p = _start([str(bad), "--duration", "1"])
    _out, err = p.communicate(timeout=30)
    assert p.returncode == 2
    assert "link" in err and "Traceback" not in err
