"""The ArduPlane GUIDED profiles against the real SITL over UDP loopback."""

from __future__ import annotations

import dataclasses
import math
import time

import pytest
from _bridge_sitl import (
    SPEEDUP,
    RunningFleet,
    fly_for,
    flying,
    free_port,
    heading_rate,
    mission,
)

from autopilot_bridge.bridge import Bridge, BridgeConfig
from autopilot_bridge.link import (
    CommandError,
    CommandTimeoutError,
    Hub,
    LinkConfig,
    MavLink,
)
from autopilot_bridge.profile import PrepareError, ProfileConfig, Setpoint
from autopilot_bridge.tlog import read_tlog

W = math.radians(3.0)  # standard rate turn


@pytest.mark.sitl
@pytest.mark.parametrize("profile", ["ardupilot", "ardupilot-heading"])
def test_guided_stream_follows_turn_rate_speed_and_altitude(tmp_path, profile):
    spec = mission(2)
    log = tmp_path / "f.tlog"
    with flying(spec, profile, tlog=log) as (_rf, b):
        assert {s.mode for s in b.states().values()} == {"GUIDED"}
        assert all(s.armed for s in b.states().values())
        samples: list[tuple[float, float]] = []

        def sp(_t: float) -> dict[str, Setpoint]:
            return {"v0": Setpoint(40.0, W, 300.0), "v1": Setpoint(44.0, 0.0, 320.0)}

        def sample(t: float) -> None:
            s = b.state("v0")
            if t > 8.0:  # after roll-in
                samples.append((s.time_boot_s, s.heading_rad))

        fly_for(b, 24.0, sp, sample)
        w = heading_rate(samples)
        assert w == pytest.approx(W, rel=0.10), f"{profile}: flew {math.degrees(w):.2f} deg/s"
        v1 = b.state("v1")
        assert v1.airspeed_mps == pytest.approx(44.0, abs=1.0)
        assert v1.up_m == pytest.approx(320.0, abs=10.0)
        assert abs(v1.roll_rad) < math.radians(5)
        rep = {r.id: r for r in b.report()}
        assert rep["v0"].rejections == () and rep["v1"].rejections == ()
        assert rep["v0"].timeouts == 0
        # the bridge itself confirms the effect through telemetry
        assert rep["v1"].tracking["airspeed_mps"] < 2.0  # includes the 40 -> 44 m/s transient
        if profile == "ardupilot":
            assert rep["v0"].tracking["roll_deg"] < 2.0
        else:
            assert "roll_deg" not in rep["v0"].tracking  # no bank is commanded
    # ACKed commands are coalesced, not streamed: far fewer than the attitude/heading stream
    counts: dict[str, int] = {}
    for r in read_tlog(log):
        if r.msg.get_srcSystem() == 255 and r.msg.get_type() in (
            "COMMAND_INT",
            "SET_ATTITUDE_TARGET",
        ):
            key = r.msg.get_type()
            if key == "COMMAND_INT":
                key = f"CMD_{r.msg.command}"
            counts[key] = counts.get(key, 0) + 1
    # 24 sim s at 10 Hz for two vehicles: ~480 stream messages
    if profile == "ardupilot":
        assert counts["SET_ATTITUDE_TARGET"] > 300
    else:
        assert 20 < counts["CMD_43002"] < 300
    assert counts.get("CMD_43000", 0) < 60, counts
    assert counts.get("CMD_43001", 0) < 60, counts


@pytest.mark.sitl
def test_out_of_range_speed_is_refused_with_its_ack():
    spec = mission(1)
    with flying(spec) as (_rf, b):
        link = b.link("v0")
        t_end = time.monotonic() + 5
        while link.pending_commands() and time.monotonic() < t_end:  # prepare's hold targets
            time.sleep(0.01)  # (ACKs name only the command id: one in flight per id)
        fut = link.command_int(43000, p1=0.0, p2=200.0)  # above AIRSPEED_MAX
        with pytest.raises(CommandError) as e:
            link.command_wait(fut, 43000)
        # FAILED on ArduPlane 4.6+, DENIED on 4.3-4.5 (the reference notes): never ACCEPTED
        assert e.value.result in (2, 4)
        assert "answered MAV_RESULT_" in str(e.value)
        # the profile records refusals instead of failing the stream
        b.submit({"v0": Setpoint(70.0, 0.0, 300.0)})  # v_max of c172p is 55
        time.sleep(1.0)
        assert any(c == 43000 and r in (2, 4) for _, c, r in b.profile("v0").rejections)


def test_ack_timeout_is_bounded_with_retries():
    """A vehicle that is not there: commands retry a bounded number of times, then fail."""
    hub = Hub().start()
    link = hub.add(
        MavLink(f"udpout:127.0.0.1:{free_port()}", 9, LinkConfig(ack_timeout_s=0.1, retries=2))
    )
    try:
        t0 = time.monotonic()
        fut = link.command_int(43000, p2=30.0)
        with pytest.raises(CommandTimeoutError, match="after 3 attempts"):
            fut.result(timeout=5)
        dt = time.monotonic() - t0
        assert 0.28 < dt < 1.0
        assert link.stats.retries == 2 and link.stats.timeouts == 1
    finally:
        hub.stop()
        link.close()
        hub.close()


def test_prepare_missing_vehicle_is_a_clear_error():
    spec = mission(1)
    b = Bridge.from_mission(spec, BridgeConfig(profile_config=ProfileConfig(prepare_timeout_s=0.5)))
    with b:
        t0 = time.monotonic()
        with pytest.raises(PrepareError, match="no HEARTBEAT from sysid 1"):
            b.prepare()
        assert time.monotonic() - t0 < 2.0
        assert b.status()["v0"].value == "failed"


@pytest.mark.sitl
def test_wrong_autopilot_is_refused():
    spec = mission(1)
    with flying(spec, "px4", prepare=False) as (_rf, b):
        with pytest.raises(PrepareError, match="expected PX4"):
            b.prepare(timeout_s=5)


@pytest.mark.sitl
def test_envelope_parameters_are_checked():
    """The SITL's AIRSPEED_MIN/MAX and roll limit come from its envelope; a bridge whose
    envelope is wider is told exactly which setpoints the autopilot would refuse."""
    spec = mission(1)
    with flying(spec, prepare=False) as (_rf, b):
        b.link("v0").send_heartbeat()  # the SITL answers once it heard us
        assert b.check_envelopes(timeout_s=3) == {"v0": []}
    wide = dataclasses.replace(
        spec.vehicles[0],
        envelope=spec.vehicles[0].envelope.with_overrides(
            v_min_mps=29.0, bank_max_rad=math.radians(50)
        ),
    )
    rf = RunningFleet(spec)
    b = Bridge(
        [wide],
        spec.origin,
        BridgeConfig(profile_config=ProfileConfig(time_scale=SPEEDUP)),
    )
    try:
        with b:
            b.link("v0").send_heartbeat()
            (problems,) = b.check_envelopes(timeout_s=3).values()
    finally:
        rf.close()
    assert len(problems) == 2, problems
    # the SITL's AIRSPEED_MIN is the EAS of the c172p's 30 m/s TAS at 800 m, rounded down (28)
    assert (
        "v_min 29 m/s (27.9 m/s EAS at 800 m) is below the autopilot's AIRSPEED_MIN 28 m/s"
        in (problems[0])
    )
    assert "bank_max 50 deg exceeds the autopilot's roll limit 35 deg" in problems[1]
