"""PX4 personality: PX4 heartbeat and modes, OFFBOARD by attitude setpoints, 1 s loss failsafe."""

from __future__ import annotations

import math
import time

import numpy as np

from sim.personality import px4_custom_mode
from tests._sitl import (
    SYSID,
    ack,
    connect,
    drain,
    mavutil,
    one_vehicle_spec,
    send_roll,
    served_fleet,
)

M = mavutil.mavlink


def test_px4_offboard_attitude_and_loss_failsafe():
    # 2x real time: a starved sender under CI load must not look like an offboard loss
    with served_fleet(one_vehicle_spec(), speedup=2.0, personality="px4") as fleet:
        c = connect(fleet)
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.custom_mode == px4_custom_mode(3)
        # OFFBOARD without a setpoint stream is refused
        c.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
        assert ack(c, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_TEMPORARILY_REJECTED
        send_roll(c, math.radians(20), type_mask=7)  # attitude + thrust, as MAVSDK sends
        time.sleep(0.05)
        c.mav.command_long_send(SYSID, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
        assert ack(c, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
        pers = fleet.vehicles[0].personality
        t_sim = fleet.time_s + 10.0  # 10 s simulated of a 20 deg right bank
        t_end = time.time() + 30.0
        att = []
        while fleet.time_s < t_sim and time.time() < t_end:
            send_roll(c, math.radians(20), type_mask=7)
            time.sleep(0.02)
            att += drain(c, ("ATTITUDE",))
        assert pers.mode_name() == "OFFBOARD"
        late = [m.roll for m in att if m.time_boot_ms > att[-1].time_boot_ms - 3000]
        assert abs(float(np.median(late)) - math.radians(20)) < math.radians(2), late[-5:]
        # stop streaming: after COM_OF_LOSS_T (1 s) the vehicle holds (AUTO.LOITER)
        t_lost = fleet.time_s + 2.0
        t_end = time.time() + 20.0
        while fleet.time_s < t_lost and time.time() < t_end:
            time.sleep(0.05)
        assert fleet.vehicles[0].personality.mode_name() == "AUTO.LOITER"
        drain(c, ("HEARTBEAT",))  # queued ones are from before the failsafe
        hb = c.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        assert hb.custom_mode == px4_custom_mode(4, 3)
        # GUIDED_CHANGE_* is ArduPlane only here
        c.mav.command_long_send(SYSID, 1, M.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 0, 40, 0, 0, 0, 0, 0)
        assert ack(c, M.MAV_CMD_GUIDED_CHANGE_SPEED) == M.MAV_RESULT_UNSUPPORTED
