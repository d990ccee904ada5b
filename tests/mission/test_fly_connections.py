"""Connection strings: every kind pymavlink opens, checked with one located line when malformed.

``skyform validate`` and ``skyform fly`` share :func:`autopilot_bridge.connection.parse_connection`
(a string that validates is one ``fly`` can open), and ``fly`` answers a link it cannot open
(refused TCP port, unresolvable host, missing serial device) with exit 2 and one line naming
it.  A telemetry radio is a serial port: the last test flies over a real pseudo-terminal
(``/dev/pts/N,57600``, pyserial at both ends of the kernel's tty layer) bridged to a SITL
vehicle's UDP port, as a radio modem bridges its serial side to the air.
"""

from __future__ import annotations

import json
import os
import select
import socket
import subprocess
import threading
from pathlib import Path

import pytest
from _cli import run_cli

from autopilot_bridge.connection import parse_connection

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("udpin:127.0.0.1:14550", "udpin"),
        ("udpout:127.0.0.1:14550", "udpout"),
        ("udp:0.0.0.0:14550", "udpin"),
        ("udpbcast:127.255.255.255:14550", "udpbcast"),
        ("tcp:127.0.0.1:5760", "tcp"),
        ("tcpin:127.0.0.1:5760", "tcpin"),
        ("tcp:localhost:5760", "tcp"),
        ("/dev/ttyUSB0", "serial"),
        ("/dev/ttyUSB0,57600", "serial"),
        ("/dev/serial/by-id/usb-3DR_Radio-if00,921600", "serial"),
        ("COM3,57600", "serial"),
    ],
)
def test_every_pymavlink_kind_parses(text, kind):
    c = parse_connection(text)
    assert c.kind == kind and c.text == text
    if kind == "serial":
        assert c.baud in (57600, 921600, 115200)
    else:
        assert 1 <= c.port <= 65535 and c.host


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("tcp:127.0.0.1", "tcp:HOST:PORT"),
        ("udpin:127.0.0.1:0", "PORT 1-65535"),
        ("udpout:127.0.0.1:99999", "PORT 1-65535"),
        ("tcp::5760", "tcp:HOST:PORT"),
        ("tcp:exa mple:5760", "spaces"),
        ("tcp:ex$ample:5760", "not a host name"),
        ("serial:/dev/ttyUSB0:57600", "unknown scheme 'serial'"),
        ("/dev/ttyUSB0,57601", "baud rate"),
        ("/dev/ttyUSB0:57600", "serial device must be a path"),
        ("/dev/ttyUSB0,fast", "baud rate"),
        ("localhost", "expected SCHEME:HOST:PORT"),
        ("", "empty"),
    ],
)
def test_malformed_strings_say_what_is_wrong(text, says):
    with pytest.raises(ValueError, match=None) as e:
        parse_connection(text)
    assert says in str(e.value)
    assert "\n" not in str(e.value)


def _one_vehicle_mission(path: Path, link: str) -> Path:
    path.write_text(
        f"""name: one_ship
origin: {{lat_deg: 46.9125, lon_deg: 7.4990, alt_m: 510.0}}
vehicles:
  - id: a
    sysid: 1
    airframe: c172p
    initial: {{north_m: 0, east_m: 0, up_m: 300, heading_deg: 0, airspeed_mps: 40}}
    link: "{link}"
mission:
  type: rigid_formation
  dt_s: 0.5
  duration_max_s: 300
  cruise_mps: 40
  acceptance_radius_m: 150
  waypoints:
    - {{north_m: 3000, east_m: 0}}
  offsets:
    a: {{forward_m: 0, right_m: 0}}
"""
    )
    return path


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, timeout=timeout, cwd=None)


def test_validate_names_the_field_of_a_bad_link(tmp_path):
    m = _one_vehicle_mission(tmp_path / "m.yaml", "/dev/ttyUSB0,57601")
    r = _cli("validate", str(m))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "vehicles.0.link" in lines[0] and "baud rate" in lines[0]
    assert "Traceback" not in r.stderr


def _closed_tcp_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    return int(port)


@pytest.mark.parametrize(
    "link",
    [
        "tcp:127.0.0.1:CLOSED",  # a port closed just before the run (a stable test id)
        "udpout:no-such-host.invalid:14550",
        "/dev/ttyNOSUCHDEVICE,57600",
    ],
)
def test_fly_refuses_a_link_it_cannot_open(tmp_path, link):
    link = link.replace("CLOSED", str(_closed_tcp_port()))
    m = _one_vehicle_mission(tmp_path / "m.yaml", link)
    r = _cli("fly", str(m), "--timeout", "2")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and "vehicles.0.link" in lines[0] and link.split(",")[0] in lines[0]
    assert not (tmp_path / "out").exists()


class PtyRadio:
    """A pseudo-terminal whose far side is a UDP peer: bytes written to the tty go out as
    datagrams to ``udp_port``; datagrams coming back are written to the tty."""

    def __init__(self, udp_port: int) -> None:
        self.master, self.slave = os.openpty()
        self.device = os.ttyname(self.slave)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.peer = ("127.0.0.1", udp_port)
        self._stop = threading.Event()
        self.bytes_up = self.bytes_down = 0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.master, self.sock], [], [], 0.1)
            if self.master in r:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                self.bytes_up += len(data)
                self.sock.sendto(data, self.peer)
            if self.sock in r:
                data, _ = self.sock.recvfrom(65535)
                self.bytes_down += len(data)
                os.write(self.master, data)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(2)
        for fd in (self.master, self.slave):
            os.close(fd)
        self.sock.close()


@pytest.mark.sitl
def test_fly_over_a_serial_radio(tmp_path):
    from _ports import free_udp_ports
    from _sitl import cruising_fleet

    (port,) = free_udp_ports(1)
    sitl_mission = _one_vehicle_mission(tmp_path / "sitl.yaml", f"udpout:127.0.0.1:{port}")
    radio = PtyRadio(port)
    try:
        m = _one_vehicle_mission(tmp_path / "fly.yaml", f"{radio.device},57600")
        assert parse_connection(f"{radio.device},57600").kind == "serial"
        with cruising_fleet(sitl_mission):
            r = _cli("fly", str(m))
            assert r.returncode == 0, r.stdout + r.stderr
            assert "checks passed" in r.stdout
            out = tmp_path / "out"
            r = _cli("fly", str(m), "--confirm", "--duration", "8", "--out", str(out))
            assert r.returncode == 0, r.stdout + r.stderr
        rep = json.loads((out / "report.json").read_text())
        assert rep["compliant"] and rep["complete"]
        assert rep["vehicles"][0]["samples"] > 50  # telemetry came back over the tty
        assert rep["setpoints"]["a"]["count"] >= 70
        assert radio.bytes_up > 3000 and radio.bytes_down > 10000  # both ways over the tty
    finally:
        radio.close()
