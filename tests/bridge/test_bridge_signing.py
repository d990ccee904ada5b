"""MAVLink 2 signing: key files, pymavlink peers, and the signed SITL refusing an injector."""

from __future__ import annotations

import math
import socket
import time

import pytest
from _bridge_sitl import fly_for, flying, mission
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.profile import Setpoint
from autopilot_bridge.signing import (
    SigningKeyError,
    TimestampStore,
    apply_signing,
    load_key,
    now_timestamp,
)
from autopilot_bridge.tlog import read_tlog
from planner.core.envelope import G0_MPS2

KEY = bytes(range(32))


def test_key_files(tmp_path):
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex().upper() + "\n")
    assert load_key(raw) == KEY and load_key(hexf) == KEY
    bad = tmp_path / "bad.key"
    bad.write_text("not a key")
    with pytest.raises(SigningKeyError, match="32 raw bytes or 64 hex") as e:
        load_key(bad)
    assert "not a key" not in str(e.value)  # never echo key material
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_key(tmp_path / "missing.key")


def test_timestamp_store_never_goes_back(tmp_path):
    st = TimestampStore.for_key(tmp_path / "k.key")
    assert st.load() == 0
    future = now_timestamp() + 10**9
    st.save(future)
    st.save(5)  # a lower value never overwrites
    assert st.load() == future
    assert st.initial() == future + 1


def _pair(key_a: bytes, key_b: bytes | None):
    a = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    b = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    b.robust_parsing = True
    apply_signing(a, key_a, link_id=3)
    if key_b is not None:
        apply_signing(b, key_b)
    return a, b


def test_signing_between_two_pymavlink_peers():
    a, b = _pair(KEY, KEY)
    frame = bytes(a.heartbeat_encode(6, 8, 0, 0, 4).pack(a))
    assert frame[2] & mavlink.MAVLINK_IFLAG_SIGNED and frame[-13] == 3
    (m,) = b.parse_buffer(frame)
    assert m.get_type() == "HEARTBEAT" and b.signing.goodsig_count == 1
    (again,) = b.parse_buffer(frame)  # replayed: same timestamp
    assert again.get_type() == "BAD_DATA"
    _, c = _pair(KEY, bytes(32))
    (forged,) = c.parse_buffer(frame)
    assert forged.get_type() == "BAD_DATA" and c.signing.badsig_count == 1
    unsigned = bytes(
        mavlink.MAVLink(None, 255, 190)
        .heartbeat_encode(6, 8, 0, 0, 4)
        .pack(mavlink.MAVLink(None, 255, 190))
    )
    (u,) = b.parse_buffer(unsigned)
    assert u.get_type() == "BAD_DATA" and b.signing.reject_count == 0  # no callback: refused


@pytest.mark.sitl
def test_signed_flight_rejects_unsigned_injector(tmp_path):
    keyf = tmp_path / "fleet.key"
    keyf.write_text(KEY.hex())
    spec = mission(1, keys={0: str(keyf)})
    log = tmp_path / "f.tlog"
    with flying(spec, tlog=log) as (rf, b):
        ep = rf.vehicle("v0").endpoint
        assert b.state("v0").mode == "GUIDED"  # the signed DO_SET_MODE was accepted
        w = math.radians(3)
        fly_for(b, 6.0, lambda _t: {"v0": Setpoint(40.0, w, 300.0)})
        assert b.state("v0").roll_rad == pytest.approx(math.atan(40 * w / G0_MPS2), abs=0.05)
        before = ep.status()["signing"]
        assert before["accepted"] > 50 and before["unsigned"] == 0 and before["forged"] == 0
        host, port = ep.listen_address
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        inj = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)  # MAVLink 2, unsigned
        forger = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        apply_signing(forger, bytes(32), link_id=7)  # signed with the wrong key
        try:
            for _ in range(5):
                for c in (inj, forger):
                    for m in (
                        c.command_long_encode(
                            1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 12, 0, 0, 0, 0, 0
                        ),  # LOITER
                        c.set_attitude_target_encode(
                            0, 1, 1, 198, [math.cos(0.4), math.sin(0.4), 0, 0], 0, 0, 0, 0
                        ),
                    ):
                        sock.sendto(bytes(m.pack(c)), (host, port))
                b.submit({"v0": Setpoint(40.0, w, 300.0)})
                time.sleep(0.02)
        finally:
            sock.close()
        fly_for(b, 1.0, lambda _t: {"v0": Setpoint(40.0, w, 300.0)})
        after = ep.status()["signing"]
        assert after["unsigned"] >= 10 and after["forged"] >= 10
        assert rf.vehicle("v0").personality.mode == 15  # still GUIDED
        fly_for(b, 2.0, lambda _t: {"v0": Setpoint(40.0, w, 300.0)})
        assert b.state("v0").mode == "GUIDED"
        assert b.status()["v0"].value == "active"
        assert b.link("v0").stats.bad == 0  # every frame from the SITL checked out
    # every frame the bridge sent was signed; the timestamp was persisted beside the key
    ours = [r.msg for r in read_tlog(log) if r.msg.get_srcSystem() == 255]
    assert ours and all(m.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED for m in ours)
    assert TimestampStore.for_key(keyf).load() > now_timestamp() - 10**7
