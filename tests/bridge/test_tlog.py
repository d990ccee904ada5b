"""tlogs: written by the bridge from real UDP traffic, read back by pymavlink and mavlogdump.py."""

from __future__ import annotations

import json
import shutil
import socket
import struct
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.link import Hub, MavLink
from autopilot_bridge.signing import apply_signing
from autopilot_bridge.tlog import TlogError, TlogStats, TlogWriter, read_tlog

MAVLOGDUMP = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")


def _peer():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.02)
    return s, s.getsockname()[1]


def _fly_some_traffic(path: Path, signed: bool) -> TlogWriter:
    """A bridge link and a pymavlink peer (a vehicle stand-in speaking MAVLink 2) over UDP."""
    sock, port = _peer()
    veh = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    veh.robust_parsing = True
    w = TlogWriter(path)
    hub = Hub().start()
    link = MavLink(f"udpout:127.0.0.1:{port}", 7, recorder=w)
    if signed:  # both sides: a signing bridge refuses the unsigned answers of a peer
        link.setup_signing(bytes(range(32)), link_id=1)
        apply_signing(veh, bytes(range(32)))
    hub.add(link)
    try:
        addr = None
        t_end = time.monotonic() + 1.2
        futs = []
        while time.monotonic() < t_end:
            try:
                data, addr = sock.recvfrom(65535)
                for m in veh.parse_buffer(data) or []:
                    if m.get_type() == "COMMAND_INT":
                        sock.sendto(
                            bytes(veh.command_ack_encode(m.command, 0, 0, 0, 255, 190).pack(veh)),
                            addr,
                        )
            except TimeoutError:
                pass
            if addr is not None:
                for m in (
                    veh.heartbeat_encode(1, 3, 129, 15, 4),
                    veh.global_position_int_encode(
                        1000, 470000000, 80000000, 800000, 300000, 4000, 0, 0, 900
                    ),
                ):
                    sock.sendto(bytes(m.pack(veh)), addr)
                if len(futs) < 5 and (not futs or futs[-1].done()):  # one in flight per id
                    futs.append(link.command_int(43000, p2=30.0 + len(futs)))
        # SETUP_SIGNING carries the key: sent, but never recorded
        link.send(link.mav.setup_signing_encode(7, 1, bytes(range(32)), 0))
        assert [f.result(2) for f in futs] == [0] * 5
    finally:
        hub.stop()
        link.close()
        hub.close()
        sock.close()
    return w


@pytest.mark.parametrize("signed", [False, True])
def test_round_trip_pymavlink_and_mavlogdump(tmp_path, signed):
    path = tmp_path / "flight.tlog"
    w = _fly_some_traffic(path, signed)
    assert not path.exists() and w.part_path.exists()  # nothing under the final name yet
    w.close()
    assert path.exists() and not w.part_path.exists()

    st = TlogStats()
    ours = list(read_tlog(path, st))
    assert st.notes() == [] and st.records == w.records == len(ours)
    types = Counter(r.msg.get_type() for r in ours)
    assert types["SETUP_SIGNING"] == 0
    assert types["COMMAND_INT"] >= 5 and types["COMMAND_ACK"] >= 5
    assert types["GLOBAL_POSITION_INT"] > 5 and types["HEARTBEAT"] > 5
    if signed:
        assert all(r.msg.get_msgbuf()[2] & 1 for r in ours if r.msg.get_srcSystem() == 255)
    times = [r.t_s for r in ours]
    assert times == sorted(times) and abs(times[-1] - time.time()) < 30

    # pymavlink's own tlog reader
    c = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    theirs = Counter()
    speeds = []
    while (m := c.recv_match(blocking=False)) is not None:
        if m.get_type() == "BAD_DATA":
            continue
        theirs[m.get_type()] += 1
        if m.get_type() == "COMMAND_INT":
            speeds.append(m.param2)
            assert m.target_system == 7 and m.command == 43000
    c.close()
    assert theirs == types
    assert speeds[:5] == [30.0, 31.0, 32.0, 33.0, 34.0]

    # mavlogdump.py as shipped with pymavlink
    out = subprocess.run(
        [sys.executable, MAVLOGDUMP, "--format", "json", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    dumped = Counter(
        json.loads(line)["meta"]["type"] for line in out.stdout.splitlines() if line.startswith("{")
    )
    assert dumped == types


def _frame(mav, msg) -> bytes:
    return bytes(msg.pack(mav))


def test_reader_copes_with_foreign_logs(tmp_path):
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=1)
    t = int(time.time() * 1e6)
    rec = []
    for i in range(10):
        rec.append(
            struct.pack(">Q", t + i * 100_000) + _frame(mav, mav.heartbeat_encode(1, 3, 129, 15, 4))
        )
    # an unknown message id (a newer dialect): well-framed, skipped
    unknown = bytes([0xFD, 4, 0, 0, 9, 3, 1, 0x21, 0x43, 0x05, 1, 2, 3, 4, 0x55, 0xAA])
    rec.insert(3, struct.pack(">Q", t + 250_000) + unknown)
    # a bad CRC
    bad = bytearray(_frame(mav, mav.heartbeat_encode(1, 3, 129, 15, 4)))
    bad[-1] ^= 0xFF
    rec.insert(5, struct.pack(">Q", t + 450_000) + bytes(bad))
    # garbage between records
    rec.insert(7, b"\x00garbage garbage garbage\x00")
    # truncated last record
    rec.append(
        struct.pack(">Q", t + 2_000_000) + _frame(mav, mav.heartbeat_encode(1, 3, 129, 15, 4))[:7]
    )
    p = tmp_path / "foreign.tlog"
    p.write_bytes(b"".join(rec))
    st = TlogStats()
    got = list(read_tlog(p, st))
    assert [r.msg.get_type() for r in got] == ["HEARTBEAT"] * 10
    assert st.unknown == 1 and st.bad_crc == 1 and len(st.resyncs) == 1
    assert st.truncated_at is not None and st.truncated_at > 0
    assert len(st.notes()) == 4


def test_not_a_tlog(tmp_path):
    p = tmp_path / "x.tlog"
    p.write_text("hello, this is not a telemetry log at all\n" * 3)
    with pytest.raises(TlogError) as e:
        list(read_tlog(p))
    assert e.value.offset == 0 and "byte 0" in str(e.value)
    p.write_bytes(b"")
    with pytest.raises(TlogError, match="empty"):
        list(read_tlog(p))


def test_writer_refuses_setup_signing(tmp_path):
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    apply_signing(mav, bytes(32))
    w = TlogWriter(tmp_path / "a.tlog")
    w.record(_frame(mav, mav.setup_signing_encode(1, 1, bytes(32), 0)))
    w.record(_frame(mav, mav.heartbeat_encode(6, 8, 0, 0, 4)))
    w.close()
    assert [r.msg.get_type() for r in read_tlog(tmp_path / "a.tlog")] == ["HEARTBEAT"]
