"""sim.relay.UdpRelay: a lossy radio on loopback, both directions, with cuts."""

from __future__ import annotations

import itertools
import socket
import time

import pytest

from sim.relay import LinkImpairment, UdpRelay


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


class _Clock:
    """A simulation clock the test advances by hand (the lock-step driver's role)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _settle() -> None:
    time.sleep(0.02)  # loopback delivery into the socket buffer


def test_pumped_on_a_simulation_clock_delays_in_simulated_seconds():
    ground, vehicle = _pair()
    clock = _Clock()
    r = UdpRelay(ground.getsockname()[1], impairment=LinkImpairment(delay_s=0.5), clock=clock)
    try:
        vehicle.sendto(b"a", ("127.0.0.1", r.vehicle_port))
        _settle()
        r.pump()  # admitted at t = 0, due at 0.5 s of simulation time
        clock.t = 0.49
        r.pump()
        _settle()
        assert _drain(ground) == []
        clock.t = 0.5
        r.pump()
        _settle()
        assert _drain(ground) == [b"a"]
    finally:
        r.close()


def test_duplicates_and_reorders_what_it_is_told_to():
    ground, vehicle = _pair()
    clock = _Clock()
    imp = LinkImpairment(duplicate=0.25, reorder=0.2, reorder_s=0.05, seed=3)
    r = UdpRelay(ground.getsockname()[1], impairment=imp, clock=clock)
    try:
        for i in range(400):
            vehicle.sendto(b"%d" % i, ("127.0.0.1", r.vehicle_port))
            if i % 50 == 49:
                _settle()
            r.pump()
            clock.t += 0.01
        clock.t += 1.0
        _settle()
        r.pump()
        _settle()
        got = [int(x) for x in _drain(ground)]
        assert len(got) == 400 + r.stats.duplicated["down"]
        assert 60 < r.stats.duplicated["down"] < 140
        assert 50 < r.stats.reordered["down"] < 120
        # held-back datagrams arrive after later ones: the sequence is out of order
        inversions = sum(1 for a, b in itertools.pairwise(got) if b < a)
        assert inversions > 30 and sorted(set(got)) == list(range(400))
    finally:
        r.close()


def test_fades_drop_both_directions_for_their_whole_length():
    ground, vehicle = _pair()
    clock = _Clock()
    imp = LinkImpairment(burst_s=2.0, burst_every_s=5.0, seed=11)
    r = UdpRelay(ground.getsockname()[1], impairment=imp, clock=clock, gap_report_s=1.0)
    peer = ("127.0.0.1", r.gside.getsockname()[1])
    try:
        sent = []
        vehicle.sendto(b"hello", ("127.0.0.1", r.vehicle_port))  # the relay learns the vehicle
        _settle()
        r.pump()
        for k in range(2000):  # 200 s at 10 Hz, both directions
            clock.t = 0.1 * (k + 1)
            vehicle.sendto(b"d", ("127.0.0.1", r.vehicle_port))
            ground.sendto(b"u", peer)
            sent.append(clock.t)
            if k % 100 == 99:
                _settle()
            r.pump()
        r.close()
        fades = r.stats.fades
        # about 200 / 7 fades of ~2 s: the long-run loss is burst_s / (burst_s + every)
        assert 15 < len(fades) < 45
        assert 0.15 < imp.mean_loss < 0.35
        lost = r.stats.dropped["down"] / 2000
        assert abs(lost - imp.mean_loss) < 0.1 and r.stats.dropped["up"] == r.stats.dropped["down"]
        in_fade = sum(1 for t in sent if any(a <= t < b for a, b in fades))
        assert in_fade == r.stats.dropped["down"]  # every loss is a fade's, nothing else
        long_fades = [(a, b) for a, b in fades if b - a > 1.3]
        assert long_fades and len([g for g in r.stats.gaps if g[0] == "down"]) >= len(long_fades)
    finally:
        r.close()


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"loss": 1.5}, "loss"),
        ({"loss": float("nan")}, "loss"),
        ({"delay_s": -0.1}, "delay_s"),
        ({"delay_s": float("inf")}, "delay_s"),
        ({"jitter_s": float("nan")}, "jitter_s"),
        ({"duplicate": 2}, "duplicate"),
        ({"reorder": -1}, "reorder"),
        ({"burst_every_s": 0}, "burst_every_s"),
    ],
)
def test_impairments_are_validated_naming_the_field(kw: dict, field: str):
    with pytest.raises(ValueError, match=field):
        LinkImpairment(**kw)
