"""sim.relay.UdpRelay: a lossy radio on loopback, both directions, with cuts."""

from __future__ import annotations

import socket
import time

import pytest

from sim.relay import UdpRelay


def _pair() -> tuple[socket.socket, socket.socket]:
    out = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # room for the burst
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.2)
        out.append(s)
    return out[0], out[1]


def _drain(s: socket.socket) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(s.recvfrom(65535)[0])
        except (TimeoutError, BlockingIOError):
            return out


def test_relays_both_ways_and_loses_what_it_is_told_to():
    ground, vehicle = _pair()
    with UdpRelay(ground.getsockname()[1], loss=0.3, seed=7) as r:
        for i in range(400):
            vehicle.sendto(b"down%d" % i, ("127.0.0.1", r.vehicle_port))
        time.sleep(0.3)
        got = _drain(ground)
        assert 200 < len(got) < 360 and len(got) == r.stats.forwarded["down"]
        assert r.stats.dropped["down"] == 400 - len(got)
        # the ground station answers whoever sent: the relay takes it back to the vehicle
        peer = ("127.0.0.1", r.gside.getsockname()[1])
        for i in range(400):
            ground.sendto(b"up%d" % i, peer)
        time.sleep(0.3)
        back = _drain(vehicle)
        assert 200 < len(back) < 360 and back[0].startswith(b"up")


def test_a_cut_drops_everything_until_restored_and_delay_delays():
    ground, vehicle = _pair()
    with UdpRelay(ground.getsockname()[1], delay_s=0.15) as r:
        r.cut()
        vehicle.sendto(b"x", ("127.0.0.1", r.vehicle_port))
        time.sleep(0.3)
        assert _drain(ground) == [] and r.stats.dropped["down"] == 1
        r.restore()
        t0 = time.monotonic()
        vehicle.sendto(b"y", ("127.0.0.1", r.vehicle_port))
        data, _ = ground.recvfrom(100)
        assert data == b"y" and time.monotonic() - t0 >= 0.14


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError):
        UdpRelay(14550, loss=1.5)
    with pytest.raises(ValueError):
        UdpRelay(14550, delay_s=-1)
