"""MAVLink 2 signing in the SITL: unsigned, forged and replayed frames are refused and counted."""

from __future__ import annotations

import os
import socket
import time

from tests._sitl import SYSID, ack, mavutil, one_vehicle_spec, served_fleet

M = mavutil.mavlink


def _signed_gcs(host, port, key, link_id=1):
    c = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255, source_component=190)
    c.setup_signing(key, sign_outgoing=True, link_id=link_id)
    return c


def test_signed_vehicle_rejects_unsigned_forged_and_replayed(tmp_path):
    key = os.urandom(32)
    kf = tmp_path / "a.key"
    kf.write_text(key.hex() + "\n")  # 64 hex characters (32 raw bytes also accepted)
    with served_fleet(one_vehicle_spec(str(kf)), speedup=5.0) as fleet:
        host, port = fleet.addresses()["a"]
        good = _signed_gcs(host, port, key)
        good.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = good.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None and hb.get_signed()
        # unsigned injector: its mode change is ignored (no ACK), the vehicle stays in FBWA
        bad = mavutil.mavlink_connection(
            f"udpout:{host}:{port}", source_system=255, source_component=191
        )
        for _ in range(3):
            bad.mav.set_mode_send(SYSID, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15)
            bad.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        assert ack(bad, M.MAV_CMD_DO_SET_MODE, timeout=1.0) is None
        # forged: signed with another key
        forger = _signed_gcs(host, port, os.urandom(32), link_id=2)
        forger.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        # replay: capture a correctly signed frame and send it again verbatim
        capture = []
        rec = mavutil.mavlink.MAVLink(None, 255, 190)
        rec.signing.secret_key = key
        rec.signing.sign_outgoing = True
        rec.signing.link_id = 3
        rec.signing.timestamp = int((time.time() - 1420070400) * 1e5)
        frame = rec.command_long_encode(
            SYSID,
            1,
            M.MAV_CMD_REQUEST_MESSAGE,
            0,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0,
            0,
            0,
            0,
            0,
            0,
        ).pack(rec)
        capture.append(bytes(frame))
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # the GCS speaks (as a real one does every second), so the telemetry stays with it:
        # a valid frame from another port takes over only after the peer's 3 s of silence
        good.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        s.sendto(capture[0], (host, port))  # first copy: valid
        s.sendto(capture[0], (host, port))  # second copy: replay
        s.sendto(capture[0], (host, port))  # third copy: replay
        time.sleep(0.5)
        ep = fleet.vehicles[0].endpoint
        assert fleet.vehicles[0].personality.mode_name() == "FBWA"
        assert ep.signing.unsigned >= 6
        assert ep.signing.forged >= 1
        assert ep.signing.replayed == 2
        # the signed GCS still commands the vehicle, and can read the counters over the link
        good.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 15, 0, 0, 0, 0, 0)
        assert ack(good, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        good.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SEND_BANNER, 0, 0, 0, 0, 0, 0, 0, 0)
        text = None
        t_end = time.time() + 3
        while time.time() < t_end and text is None:
            m = good.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            if m is not None and m.text.startswith("signing:"):
                text = m.text
        assert text is not None and "replay 2" in text and "unsigned" in text
        nv = good.recv_match(
            type="NAMED_VALUE_INT",
            condition="NAMED_VALUE_INT.name=='SIG_RPLY'",
            blocking=True,
            timeout=3,
        )
        assert nv is not None and nv.value == 2
        assert good.mav.signing.goodsig_count > 0  # the vehicle's own frames are signed
        s.close()


def test_unsigned_injector_cannot_redirect_telemetry(tmp_path):
    """A signed vehicle answers only authenticated peers: an injector hears nothing."""
    key = os.urandom(32)
    kf = tmp_path / "a.key"
    kf.write_bytes(key)
    with served_fleet(one_vehicle_spec(str(kf)), speedup=5.0) as fleet:
        host, port = fleet.addresses()["a"]
        good = _signed_gcs(host, port, key)
        good.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert good.recv_match(type="HEARTBEAT", blocking=True, timeout=5) is not None
        bad = mavutil.mavlink_connection(
            f"udpout:{host}:{port}", source_system=255, source_component=191
        )
        for _ in range(5):
            bad.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            time.sleep(0.05)
        # the injector hears no telemetry, the signed GCS keeps receiving it
        assert bad.recv_match(type="ATTITUDE", blocking=True, timeout=1.5) is None
        assert good.recv_match(type="ATTITUDE", blocking=True, timeout=3) is not None
