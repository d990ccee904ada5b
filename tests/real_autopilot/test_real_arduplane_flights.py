"""Acceptance flights against the real ArduPlane SITL through ``skyform fly --confirm``.

The real autopilot (``../shared/ardupilot/arduplane`` or ``$SKYFORM_ARDUPLANE``; skipped with
the reason where it is absent) flies its built-in ``plane`` model, one process per vehicle,
taken off with its own TAKEOFF mode and handed to ``skyform fly`` in GUIDED
(tests/_real_ardupilot.py says how).  Everything is judged from what the real autopilot
reported: ``fly``'s report (its tlog, the autopilot's telemetry over the lossy link) and, for
the vehicle whose link is cut, the tlog recorded on the autopilot's own second channel.

* a 3-vehicle rigid formation climbing 30 m, then turning 90 degrees, over UDP with 5 % of the
  datagrams lost each way: compliant, flown airspeed never below v_min, flown radius >= r_min,
  altitude within 5 m of the plan once level, pairwise-distance RMS <= 10 % of the spacing;
* the same mission with two vehicles on ArduPilot's TCP port and the third on a UDP radio cut
  both ways mid-flight: the two go on in formation; the third, unreachable, loiters on its own
  at the altitude last commanded, on a circle the envelope admits (ArduPlane's fallback loiter
  point, kept next to the aircraft by the bridge while the link was up).  Its flight is held to
  the envelope before and after the lapse of the last roll override, when ArduPlane flies alone
  (its hand-over to the loiter turned inside r_min in about 1 flight in 5 until the loiter
  circled the way the aircraft turns).  The same flight mirrored (a left turn) checks that
  ArduPlane flies the counter-clockwise loiter it is asked for.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from sim.arduplane import MISSING_REASON, find_arduplane

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(find_arduplane() is None, reason=MISSING_REASON),
]

os.environ.setdefault("MAVLINK20", "1")

SLOTS = {"a": (0.0, 0.0), "b": (-40.0, -40.0), "c": (-40.0, 40.0)}
SPACING_M = 40.0 * math.sqrt(2.0)
#: climb 30 m on the first leg, then a 90 degree right turn at the second waypoint
WAYPOINTS = [
    {"north_m": 600.0, "east_m": 0.0, "up_m": 100.0},
    {"north_m": 900.0, "east_m": 0.0},
    {"north_m": 900.0, "east_m": 700.0},
]
#: the same mission mirrored: a 90 degree left turn, c (the inner vehicle) on the left
SLOTS_LEFT = {k: (f, -r) for k, (f, r) in SLOTS.items()}
WAYPOINTS_LEFT = [{**w, "east_m": -w["east_m"]} for w in WAYPOINTS]
START_UP_M = 70.0
AIRFRAME = "ardupilot_plane"


def _airframe() -> str:
    from planner.core.airframes import AIRFRAMES

    if AIRFRAME not in AIRFRAMES:
        pytest.fail(f"airframe {AIRFRAME!r} missing from planner.core.airframes")
    return AIRFRAME


def _plan(flight):
    from mission.planfile import read_plan

    return read_plan(str(flight.out / "plan.json"))


def _check_mission_shape(plan) -> None:
    """The plan really climbs >= 30 m and turns 90 degrees (what the issue asks to fly)."""
    for vp in plan.vehicles:
        tr = vp.track
        assert tr.up_m.max() - tr.up_m[0] >= 30.0 - 0.5
        turn = np.degrees(np.unwrap(tr.heading_rad))
        assert turn.max() - turn[0] >= 89.0


def _compliance_ok(rep: dict, vid: str) -> None:
    res = rep["compliance"]["vehicles"][vid]
    bad = {n: c for n, c in res["checks"].items() if not c["ok"]}
    assert not bad, f"{vid}: {bad}"
    # flown airspeed never below v_min, flown radius never under r_min: applied, not vacuous
    assert res["checks"]["airspeed_min"]["applied"]
    assert res["checks"]["airspeed_min"]["worst_margin"] >= 0.0
    assert res["checks"]["turn_radius"]["applied"]
    assert res["checks"]["turn_radius"]["worst_margin"] >= 0.0


def test_formation_climb_and_turn_over_a_lossy_link(tmp_path):
    from _real_ardupilot import fly_formation

    flight = fly_formation(
        tmp_path,
        slots=SLOTS,
        waypoints=WAYPOINTS,
        airframe=_airframe(),
        start_up_m=START_UP_M,
        link="udp",
        loss=0.05,
    )
    assert flight.returncode == 0, flight.stdout + flight.stderr
    rep = flight.report
    assert rep is not None and rep["compliant"] and rep["complete"], flight.stdout
    plan = _plan(flight)
    _check_mission_shape(plan)
    for vid in SLOTS:
        _compliance_ok(rep, vid)
        alt = rep["altitude"][vid]
        assert alt["level_samples"] > 100
        assert alt["level_max_abs_m"] <= 5.0, (vid, alt)
        assert rep["setpoints"][vid]["admissible"]
    form = rep["formation"]
    assert form["pairs"] == 3 and form["spacing_m"] == pytest.approx(SPACING_M, rel=0.05)
    print(f"formation RMS {form['rms_m']:.2f} m of {form['spacing_m']:.0f} m spacing")
    assert form["rms_m"] <= 0.10 * form["spacing_m"]
    # the relays really lost datagrams both ways, and the flight still flew
    for r in flight.relays.values():
        assert r.stats.dropped["down"] > 50 and r.stats.dropped["up"] > 20
    # the autopilots' own record (SERIAL1) saw GUIDED all along the plan
    from autopilot_bridge.replay import load_flight

    for sysid, path in flight.observed.items():
        f = load_flight(str(path), dict(plan.origin), airspeed_is_eas=True)
        ft = f.tracks[sysid]
        assert any(m == "GUIDED" for _t, m in ft.modes)


def _kasa_circle(n: np.ndarray, e: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle (centre north, centre east, radius) through points."""
    a = np.column_stack([n, e, np.ones_like(n)])
    b = n * n + e * e
    (cn2, ce2, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    cn, ce = cn2 / 2, ce2 / 2
    return float(cn), float(ce), float(math.sqrt(c + cn * cn + ce * ce))


@pytest.mark.parametrize("turn", ["right", "left"])
def test_link_cut_both_ways_loiters_at_the_commanded_altitude(tmp_path, turn):
    """c's link is cut both ways at plan time 60 s, mid-way through the 40 s turn: it loiters
    on its own, on ArduPlane's fallback circle, turning the way it turned (the left-turn flight
    asks for, and must fly, a counter-clockwise loiter: DO_REPOSITION p4 = 1)."""
    from _real_ardupilot import fly_formation

    from autopilot_bridge.replay import load_flight
    from autopilot_bridge.tlog import read_tlog
    from mission.verify.flown import ComplianceLimits, FlownSeries, verify_flight
    from planner.core.airframes import airframe

    cut_at = 60.0
    flight = fly_formation(
        tmp_path,
        slots=SLOTS if turn == "right" else SLOTS_LEFT,
        waypoints=WAYPOINTS if turn == "right" else WAYPOINTS_LEFT,
        airframe=_airframe(),
        start_up_m=START_UP_M,
        link={"a": "tcp", "b": "tcp", "c": "udp"},
        cut=("c", cut_at),
        observe_after_s=25.0,
    )
    rep = flight.report
    assert rep is not None, flight.stdout + flight.stderr
    # c was lost (telemetry), the others finished: exit 1 for the loss, every sample compliant
    assert flight.returncode == 1, flight.stdout + flight.stderr
    assert [e["vehicle"] for e in rep["losses"]] == ["c"]
    assert rep["losses"][0]["kind"] == "telemetry"
    assert rep["compliant"], flight.stdout
    for vid in ("a", "b"):
        _compliance_ok(rep, vid)
        assert rep["altitude"][vid]["level_max_abs_m"] <= 5.0
    assert rep["formation"]["lost"]["c"] == pytest.approx(cut_at + 1.5, abs=1.5)
    assert rep["formation"]["rms_m"] <= 0.10 * rep["formation"]["spacing_m"]
    assert flight.relays["c"].stats.dropped["up"] > 0  # the failsafe's commands were lost

    # what the bridge last told c before the cut: its altitude target and fallback loiter
    alt_cmd = loiter = None
    for rec in read_tlog(str(flight.out / "flight.tlog")):
        m = rec.msg
        if rec.t_s > flight.cut_unix_s:
            break
        if m.get_type() == "COMMAND_INT" and m.target_system == 3:
            if m.command == 43001:
                alt_cmd = float(m.z)
            elif m.command == 192:
                loiter = (m.x * 1e-7, m.y * 1e-7, float(m.param3), float(m.param4))
    assert alt_cmd is not None and loiter is not None
    # what c itself reported on its own channel after the cut
    plan = _plan(flight)
    f = load_flight(str(flight.observed[3]), dict(plan.origin), airspeed_is_eas=True)
    ft = f.tracks[3]
    tr = ft.track
    after = ft.t_record_s >= flight.cut_unix_s + 15.0  # the loiter captured
    assert np.sum(after) > 100
    alt_amsl = tr.up_m[after] + plan.origin["alt_m"]
    assert np.max(np.abs(alt_amsl - alt_cmd)) <= 5.0, (alt_cmd, alt_amsl.min(), alt_amsl.max())
    cn, ce, r = _kasa_circle(tr.north_m[after], tr.east_m[after])
    env = airframe(AIRFRAME).envelope
    ln, le, _ = f.origin.to_local(loiter[0], loiter[1], plan.origin["alt_m"])
    off = math.hypot(cn - ln, ce - le)
    way = "counter-clockwise" if loiter[3] else "clockwise"
    print(f"fallback loiter r {r:.0f} m (asked {loiter[2]:.0f}, {way}), centre off {off:.0f} m")
    assert r >= env.r_min_m
    assert off <= 0.25 * loiter[2]
    # the loiter asked turns the way c turned, and ArduPlane flies it that way
    assert bool(loiter[3]) == (turn == "left")
    w_after = np.median(tr.turn_rate_rps[after])
    assert (w_after < 0) == (turn == "left"), w_after
    # c's flight inside the envelope: hard up to the moment ArduPlane's last roll override
    # (from before the cut) lapses, 3 s after the cut; after that ArduPlane flies on its own
    env_limits = ComplianceLimits.from_envelope(env)
    lapse_unix_s = flight.cut_unix_s + 3.0

    def series(keep):
        return FlownSeries.from_arrays(
            tr.t_s[keep],
            tr.north_m[keep],
            tr.east_m[keep],
            tr.airspeed_mps[keep],
            climb_rate_mps=ft.climb_mps[keep],
            roll_rad=ft.roll_rad[keep],
            turn_rate_rps=tr.turn_rate_rps[keep],
        )

    commanded = (ft.t_record_s >= flight.mark_unix_s) & (ft.t_record_s < lapse_unix_s)
    res = verify_flight(series(commanded), env_limits)
    assert res.compliant, res.lines()
    on_its_own = ft.t_record_s >= lapse_unix_s - 1.0  # overlap: the checks' smoothing windows
    res = verify_flight(series(on_its_own), env_limits)
    print("on its own:", "; ".join(res.lines()))
    # ArduPlane on its own, its hand-over from the lapsed roll override included: until the
    # fallback loiter circled the way the aircraft turns, this turned inside r_min in about 1
    # flight in 5 (3 of ~14, by 21-32 m, 2-3 s after the cut); since, 14 of 14 (+60..+65 m)
    assert res.compliant, res.lines()
