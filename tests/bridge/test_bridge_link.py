"""Link internals that must match pymavlink exactly."""

from __future__ import annotations

import math
import random
import socket

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.link import MavLink
from autopilot_bridge.signing import apply_signing


def test_fast_attitude_frames_are_byte_identical_to_pymavlink():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2)
    link = MavLink(f"udpout:127.0.0.1:{rx.getsockname()[1]}", 3)
    ref = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rng = random.Random(1)
    try:
        for i in range(400):  # includes zero roll / zero time: MAVLink 2 payload truncation
            phi = 0.0 if i % 7 == 0 else rng.uniform(-1.2, 1.2)
            q = [math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0]
            t = 0 if i % 5 == 0 else rng.randrange(2**32)
            mask = rng.choice([198, 134, 7])
            thrust = 0.0 if i % 2 else rng.random()
            ref.seq = link.mav.seq
            want = bytes(
                ref.set_attitude_target_encode(t, 3, 1, mask, q, 0, 0, 0, thrust).pack(ref)
            )
            link.send_attitude_target(t, mask, q, thrust)
            assert rx.recv(512) == want
        # signed links take pymavlink's encoder: the frame carries a valid signature
        apply_signing(link.mav, bytes(range(32)))
        peer = mavlink.MAVLink(None)
        apply_signing(peer, bytes(range(32)))
        link.send_attitude_target(1, 198, [1.0, 0.0, 0.0, 0.0])
        (m,) = peer.parse_buffer(rx.recv(512))
        assert m.get_type() == "SET_ATTITUDE_TARGET" and peer.signing.goodsig_count == 1
    finally:
        link.close()
        rx.close()
