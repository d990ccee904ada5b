"""The PX4 offboard profile (mavsdk 4 asyncio, raw connection) against the SITL's PX4 model."""

from __future__ import annotations

import math
import time

import pytest
from _bridge_sitl import fly_for, flying, heading_rate, mission, wait_sim

from autopilot_bridge.failsafe import VehicleStatus
from autopilot_bridge.profile import Setpoint

W = math.radians(3.0)


@pytest.mark.sitl
def test_px4_offboard_follows_turn_rate_speed_and_altitude():
    spec = mission(2)
    with flying(spec, "px4", personality="px4") as (_rf, b):
        assert {s.mode for s in b.states().values()} == {"OFFBOARD"}
        samples: list[tuple[float, float]] = []

        def sample(t: float) -> None:
            if t > 8.0:
                s = b.state("v0")
                samples.append((s.time_boot_s, s.heading_rad))

        fly_for(
            b,
            24.0,
            lambda _t: {"v0": Setpoint(40.0, W, 300.0), "v1": Setpoint(44.0, 0.0, 320.0)},
            sample,
        )
        assert heading_rate(samples) == pytest.approx(W, rel=0.10)
        v1 = b.state("v1")
        assert v1.airspeed_mps == pytest.approx(44.0, abs=1.0)
        assert v1.up_m == pytest.approx(320.0, abs=10.0)
        assert b.status() == {"v0": VehicleStatus.ACTIVE, "v1": VehicleStatus.ACTIVE}
        rep = {r.id: r for r in b.report()}
        assert rep["v0"].tracking["roll_deg"] < 2.0
        assert rep["v1"].tracking["airspeed_mps"] < 2.0  # includes the 40 -> 44 m/s transient


@pytest.mark.sitl
def test_px4_planner_stop_loiters_and_mavsdk_resends_are_cut():
    spec = mission(1)
    with flying(spec, "px4", personality="px4") as (rf, b):
        fly_for(b, 3.0, lambda _t: {"v0": Setpoint(40.0, W, 300.0)})
        wait_sim(rf, 1.6)
        time.sleep(0.1)
        (ev,) = b.losses()
        assert ev.kind == "planner" and ev.loitered
        time.sleep(0.3)
        assert b.state("v0").mode == "AUTO.LOITER"  # DO_REPOSITION, acknowledged
        assert b.report()[0].loiter_acked is True
        # mavsdk keeps resending the last offboard setpoint at 20 Hz; the bridge drops them
        p = rf.vehicle("v0").personality
        t_sp = p._sp_t
        time.sleep(0.5)
        assert p._sp_t == t_sp


@pytest.mark.sitl
def test_px4_own_offboard_loss_is_seen_as_leaving_guided():
    """Uplink cut: PX4 leaves OFFBOARD by itself after COM_OF_LOSS_T (1 s); the bridge sees the
    mode change through the still-working downlink and releases the vehicle."""
    spec = mission(1)
    with flying(spec, "px4", personality="px4") as (rf, b):
        fly_for(b, 2.0, lambda _t: {"v0": Setpoint(40.0, 0.0, 300.0)})
        b.link("v0").tx_enabled = False
        cut_v = rf.fleet.time_s
        fly_for(b, 3.0, lambda _t: {"v0": Setpoint(40.0, 0.0, 300.0)})  # planner still runs
        (ev,) = b.losses()
        assert ev.kind == "mode" and not ev.loitered
        # COM_OF_LOSS_T = 1 s counts from the last setpoint, up to one stream period before the cut
        assert 0.8 <= ev.vehicle_t_s - cut_v < 2.5
        assert b.state("v0").mode == "AUTO.LOITER"


@pytest.mark.sitl
def test_px4_link_signs_mavsdk_traffic_too(tmp_path):
    """mavsdk's frames leave through the bridge's link, so a signed PX4 accepts them."""
    keyf = tmp_path / "k.key"
    keyf.write_bytes(bytes(range(32)))
    spec = mission(1, keys={0: str(keyf)})
    with flying(spec, "px4", personality="px4", tlog=tmp_path / "f.tlog") as (rf, b):
        assert b.state("v0").mode == "OFFBOARD"  # offboard.start() was mavsdk's, signed by us
        fly_for(b, 2.0, lambda _t: {"v0": Setpoint(40.0, W, 300.0)})
        sig = rf.vehicle("v0").endpoint.status()["signing"]
        assert sig["accepted"] > 20 and sig["unsigned"] == sig["forged"] == sig["replayed"] == 0
