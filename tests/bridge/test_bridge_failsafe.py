"""Failsafe against the real SITL: cut links and a stopped planner end in a DO_REPOSITION loiter."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from _bridge_sitl import fly_for, flying, heading_rate, mission, wait_sim

from autopilot_bridge.ardupilot import (
    FALLBACK_PERIOD_S,
    LOITER_FACTOR_FLOOR,
    LOITER_ROLL_IN_S,
    ArduPlaneGuided,
)
from autopilot_bridge.bridge import Bridge, BridgeConfig
from autopilot_bridge.failsafe import Failsafe, FailsafeConfig, VehicleStatus
from autopilot_bridge.profile import ProfileConfig, Setpoint
from planner.core.airframes import airframe
from planner.core.envelope import G0_MPS2
from planner.core.loiter import safe_loiter_plan, tangent_loiter_centre
from sim.fleet import Fleet

W = math.radians(3.0)


def _guided_point(rf, vid):
    """Where the SITL's guided loiter is centred (north, east) and its radius."""
    p = rf.vehicle(vid).personality
    return p._guided_center, p._guided_radius


@pytest.mark.sitl
def test_cut_links_loiter_the_cut_vehicles_and_the_others_carry_on():
    spec = mission(3)
    with flying(spec) as (rf, b):

        def sp(_t: float) -> dict[str, Setpoint]:
            return {v: Setpoint(40.0, W, 300.0) for v in ("v0", "v1", "v2")}

        fly_for(b, 4.0, sp)
        # v1: downlink cut (the bridge hears nothing; its commands still reach the aircraft)
        b.link("v1").rx_enabled = False
        cut_v = rf.fleet.time_s
        # v2: gone altogether: every packet dropped both ways
        st2 = b.state("v2")  # v2's last telemetry before its link dies both ways
        b.link("v2").rx_enabled = False
        b.link("v2").tx_enabled = False
        samples: list[tuple[float, float]] = []

        def sample(t: float) -> None:
            s = b.state("v0")
            if t > 3.0:
                samples.append((s.time_boot_s, s.heading_rad))

        fly_for(b, 14.0, sp, sample)
        status = b.status()
        assert status == {
            "v0": VehicleStatus.ACTIVE,
            "v1": VehicleStatus.LOST,
            "v2": VehicleStatus.LOST,
        }
        losses = {ev.vehicle: ev for ev in b.losses()}
        assert set(losses) == {"v1", "v2"}
        # v2 heard nothing after the cut, yet loiters next to where it was cut, about
        # ArduPlane's own fallback point that the bridge kept moving with it (not about where
        # it entered GUIDED, 4 s and 160 m back), on a circle the envelope admits
        c2, r2 = _guided_point(rf, "v2")
        env = airframe("c172p").envelope
        assert r2 >= env.r_min_m
        assert b.profile("v2").fallback_sent >= 1
        assert math.hypot(c2[0] - st2.north_m, c2[1] - st2.east_m) < r2 + 6.0 * 40.0
        assert math.hypot(c2[0] - 0.0, c2[1] - 200.0) > 100.0
        here = rf.vehicle("v2").vehicle.state()
        assert math.hypot(here.north_m - c2[0], here.east_m - c2[1]) == pytest.approx(r2, rel=0.25)
        for ev in losses.values():
            assert ev.kind == "telemetry" and ev.loitered
            # declared after 1.5 s of silence (vehicle time), not much later
            lag = ev.vehicle_t_s - cut_v
            assert 1.35 <= lag < 2.5, lag  # the last position came up to 0.1 s before the cut
        # v1 heard the DO_REPOSITION: it loiters on a feasible circle joined on a tangent where
        # the loiter takes over (its last telemetry dead-reckoned over its age, the roll
        # override's hold and a roll-in, turning as the last roll sent turns it, W; clockwise
        # since W turns right; tangent_loiter_centre)
        center, radius = _guided_point(rf, "v1")
        st = b.state("v1")  # the downlink is cut: the last telemetry, as the failsafe saw it
        ahead = losses["v1"].vehicle_t_s - st.time_boot_s
        ahead += ArduPlaneGuided.override_hold_s + LOITER_ROLL_IN_S
        want = tangent_loiter_centre(
            st.north_m, st.east_m, st.course_rad, st.groundspeed_mps, W, radius, ahead,
        )  # fmt: skip
        assert rf.vehicle("v1").personality._guided_ccw is False
        assert math.hypot(center[0] - want[0], center[1] - want[1]) < 5.0
        env = airframe("c172p").envelope
        assert radius >= env.r_min_m
        # ArduPlane's own L1 captures it: 2 x the smallest admissible radius (LOITER_FACTOR_FLOOR)
        want_r = safe_loiter_plan(env, 40.0, LOITER_FACTOR_FLOOR).radius_m
        assert radius == pytest.approx(want_r, rel=0.05)
        assert rf.vehicle("v1").personality.mode == 15
        # the link comes back: the loiter is then acknowledged (retried until it is)
        b.link("v1").rx_enabled = True
        wait_sim(rf, 3.0)
        time.sleep(0.5)
        rep = {r.id: r for r in b.report()}
        assert rep["v1"].loiter_acked is True
        assert rep["v2"].loiter_acked is False and rep["v2"].timeouts >= 1
        # the survivor kept flying its setpoints through all of this
        assert heading_rate(samples) == pytest.approx(W, rel=0.10)


@pytest.mark.sitl
def test_planner_stop_sends_every_vehicle_to_a_loiter():
    spec = mission(2)
    with flying(spec) as (rf, b):
        fly_for(b, 3.0, lambda _t: {v: Setpoint(40.0, W, 300.0) for v in ("v0", "v1")})
        stop_v = rf.fleet.time_s  # the last setpoint went out at most 0.1 s before
        positions = {v: (s.north_m, s.east_m) for v, s in b.states().items()}
        wait_sim(rf, 2.0)  # the planner is silent
        assert set(b.status().values()) == {VehicleStatus.LOST}
        for ev in b.poll_losses():
            assert ev.kind == "planner" and "planner stopped" in ev.reason
            assert 0.9 - 1e-9 <= ev.vehicle_t_s - stop_v < 1.5  # 25 ms steps in floats
        time.sleep(0.3)
        for v in ("v0", "v1"):
            center, _ = _guided_point(rf, v)
            # loiter centre: a radius to the right of the track a few seconds past the stop point
            d = math.hypot(center[0] - positions[v][0], center[1] - positions[v][1])
            r = safe_loiter_plan(airframe("c172p").envelope, 40.0, LOITER_FACTOR_FLOOR).radius_m
            assert 0.95 * r <= d <= math.hypot(r, 40.0 * 8.0), (d, r)
        assert all(r.loiter_acked for r in b.report())


@pytest.mark.sitl
def test_planner_that_never_starts_is_caught():
    spec = mission(1)
    with flying(spec, start_grace_s=1.0, sim_clock=False) as (rf, b):  # the wall-clock path
        wait_sim(rf, 1.6)
        time.sleep(0.3)
        (ev,) = b.losses()
        assert ev.kind == "planner" and "no setpoint within" in ev.reason


def test_failsafe_decisions():
    fs = Failsafe(FailsafeConfig(), time_scale=2.0)
    assert fs.check(10.0, 9.5, 9.9, 0.0, True) is None
    assert fs.check(10.0, 9.0, 9.9, 0.0, True)[0] == "telemetry"  # 1 s wall = 2 s vehicle
    assert fs.check(10.0, 9.9, 9.0, 0.0, True)[0] == "planner"
    assert fs.check(10.0, 9.9, 9.9, 0.0, False)[0] == "mode"
    assert fs.check(1.0, 0.9, None, 0.0, True) is None
    assert fs.check(3.0, 2.9, None, 0.0, True)[0] == "planner"  # grace 5 s vehicle time
    with pytest.raises(ValueError):
        FailsafeConfig(telemetry_timeout_s=0)


@pytest.mark.sitl
def test_lockstep_vehicle_clock_failsafe_follows_simulation_time():
    """With the fleet's clock as the vehicle clock, a paused simulation is not a lost link,
    and planner silence is measured in simulated seconds however fast the steps run."""
    spec = mission(1)
    fleet = Fleet(spec)
    cfg = BridgeConfig(profile_config=ProfileConfig(), vehicle_clock=lambda: fleet.time_s)
    b = Bridge.from_mission(spec, cfg)
    free = threading.Event()
    free.set()
    done = threading.Event()

    def free_run() -> None:  # answer prepare's handshake, then hand the clock to the test
        while free.is_set():
            fleet.step_period()
            time.sleep(0.001)
        done.set()

    th = threading.Thread(target=free_run, daemon=True)
    try:
        b.start()
        th.start()
        b.prepare(timeout_s=10)
        free.clear()
        done.wait(5)
        t = fleet.time_s
        for _ in range(20):  # 2 s of lock-step flight with setpoints
            b.submit({"v0": Setpoint(40.0, W, 300.0)})
            t += 0.1
            fleet.step_until(t)
            time.sleep(0.01)
        time.sleep(1.0)  # simulation paused for a wall second: nothing is lost
        assert b.status()["v0"] == VehicleStatus.ACTIVE and b.losses() == []
        t_stop = t - 0.1  # simulated time of the last setpoint
        while not b.losses() and t < t_stop + 3.0:  # no setpoints now, as fast as it steps
            t += 0.025
            fleet.step_until(t)
            time.sleep(0.002)  # the hub reads the telemetry of the step
            b.check_failsafe()  # exact in simulated time (the hub checks every 20 ms wall)
        (ev,) = b.losses()
        assert 1.0 < ev.vehicle_t_s - t_stop <= 1.1
        assert ev.kind == "planner" and "no setpoint for 1.0 s" in ev.reason
    finally:
        free.clear()
        b.close(loiter=False)
        fleet.close()


def _side_of_track(st, centre) -> float:
    """> 0 when ``centre`` (north, east) lies right of ``st``'s course, < 0 left, metres."""
    dn, de = centre[0] - st.north_m, centre[1] - st.east_m
    return -dn * math.sin(st.course_rad) + de * math.cos(st.course_rad)


@pytest.mark.sitl
def test_each_loiter_circles_the_way_its_aircraft_turns():
    """A left turn hands over to a counter-clockwise loiter (DO_REPOSITION p4 = 1), a right
    turn to a clockwise one: both ArduPlane's own fallback after a two-way cut and the bridge's
    failsafe loiter (issue 11: a clockwise circle joined from a left turn made real ArduPlane
    reverse its bank and capture inside r_min)."""
    spec = mission(2)
    with flying(spec) as (rf, b):

        def sp(_t: float) -> dict[str, Setpoint]:
            return {"v0": Setpoint(40.0, -W, 300.0), "v1": Setpoint(40.0, W, 300.0)}

        fly_for(b, 4.0, sp)
        st0 = b.state("v0")
        b.link("v0").rx_enabled = False  # v0's link dies both ways: only its fallback is left
        b.link("v0").tx_enabled = False
        p0 = rf.vehicle("v0").personality
        assert p0._guided_ccw is True  # the fallback points sent while it turned left
        c0, r0 = _guided_point(rf, "v0")
        assert _side_of_track(st0, c0) < -0.5 * r0
        fly_for(b, 2.0, sp)
        st1 = b.state("v1")
        stop_v = rf.fleet.time_s
        wait_sim(rf, 2.0)  # now the planner goes silent: v1's failsafe loiter
        time.sleep(0.3)
        assert rf.fleet.time_s > stop_v + 1.5
        p1 = rf.vehicle("v1").personality
        assert p1._guided_ccw is False
        c1, r1 = _guided_point(rf, "v1")
        assert _side_of_track(st1, c1) > 0.5 * r1
        # and v0, its override lapsed, circles counter-clockwise about its fallback point
        here = rf.vehicle("v0").vehicle.state()
        assert math.hypot(here.north_m - c0[0], here.east_m - c0[1]) == pytest.approx(r0, rel=0.3)


def test_the_loiter_direction_follows_the_turn_and_holds_when_straight():
    from planner.core.loiter import STRAIGHT_BANK_RAD, loiter_direction_ccw

    g = G0_MPS2
    w_straight = 0.9 * g * math.tan(STRAIGHT_BANK_RAD) / 40.0
    assert loiter_direction_ccw(-0.05, 40.0, g, False) is True
    assert loiter_direction_ccw(0.05, 40.0, g, True) is False
    assert loiter_direction_ccw(-w_straight, 40.0, g, False) is False  # straight: kept
    assert loiter_direction_ccw(w_straight, 40.0, g, True) is True
    assert loiter_direction_ccw(math.nan, 40.0, g, True) is True
    # the centre lies left of the course for a counter-clockwise circle, right for clockwise
    cw = tangent_loiter_centre(0.0, 0.0, 0.0, 40.0, 0.0, 500.0, 0.0)
    ccw = tangent_loiter_centre(0.0, 0.0, 0.0, 40.0, 0.0, 500.0, 0.0, ccw=True)
    assert cw == pytest.approx((0.0, 500.0)) and ccw == pytest.approx((0.0, -500.0))


@pytest.mark.sitl
def test_a_downlink_cut_keeps_the_fallback_point_moving_with_the_aircraft():
    """Downlink gone, uplink up: no ACK comes back, yet the roll stream goes on until the
    failsafe, so each fallback DO_REPOSITION supersedes the unanswered one instead of waiting
    for it (a point held back behind the aircraft made our SITL capture inside r_min)."""
    spec = mission(1)
    with flying(spec) as (rf, b):

        def sp(_t: float) -> dict[str, Setpoint]:
            return {"v0": Setpoint(40.0, 0.0, 300.0)}

        fly_for(b, 4.0, sp)
        b.link("v0").rx_enabled = False
        p = rf.vehicle("v0").personality
        t0 = rf.fleet.time_s
        fly_for(b, 0.3, sp)
        first = p._guided_center
        while rf.fleet.time_s < t0 + 1.3:
            time.sleep(0.02)
        last = p._guided_center
        # flying north at 40 m/s: the point moved on with it (held back, it would not move):
        # one or two refreshes in the 1 s window, 20 or 40 m, by where the vehicle's own phase
        # puts them (a single refresh measures 19.996 m: the bound is one refresh, less 25 %)
        moved = math.hypot(last[0] - first[0], last[1] - first[1])
        assert 0.75 * 40.0 * FALLBACK_PERIOD_S < moved < 80.0, moved


@pytest.mark.sitl
def test_fallback_refreshes_of_vehicles_engaged_together_are_spread_over_the_period():
    """Engaged in one go, every vehicle used to refresh its fallback point in the same hub tick
    (100 vehicles: a 20-120 ms stall that held back the planner's batches); each now keeps a
    phase of its own, so the first refreshes of 4 vehicles are tens of ms apart."""
    spec = mission(4)
    with flying(spec, prepare=False) as (rf, b):
        sent: dict[str, list[float]] = {v.id: [] for v in spec.vehicles}

        class Tap:
            def __init__(self, vid: str) -> None:
                self.vid = vid

            def record(self, frame: bytes, t_unix_s: float | None = None) -> None:
                # an outgoing COMMAND_INT (75) DO_REPOSITION (192: its command field at 28)
                if t_unix_s is None and frame[7] == 75 and frame[8] == 0:
                    if int.from_bytes(frame[10 + 28 : 10 + 30], "little") == 192:
                        sent[self.vid].append(rf.fleet.time_s)

        for v in spec.vehicles:
            b.link(v.id).recorder = Tap(v.id)
        b.prepare(timeout_s=30)
        t_engaged = rf.fleet.time_s

        def sp(_t: float) -> dict[str, Setpoint]:
            return {v.id: Setpoint(40.0, 0.0, 300.0) for v in spec.vehicles}

        fly_for(b, 1.5, sp)
        firsts = sorted(s[0] for s in sent.values() if s)
        assert len(firsts) == 4, sent
        assert firsts[0] - t_engaged < FALLBACK_PERIOD_S + 0.1  # each within one period
        gaps = np.diff(firsts)
        assert gaps.min() > 0.035, firsts  # golden-ratio phases: >= 73 ms apart for sysids 1-4
