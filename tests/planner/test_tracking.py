"""The reference tracker: feedback that never leaves the envelope."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.core.airframes import airframe
from planner.core.envelope import admissibility
from planner.core.frames import wrap_pi
from planner.core.plan import Track
from planner.tracking import Measured, Tracker, reference_at, reference_crab


def _straight_track(v: float = 40.0, n: int = 601, dt: float = 0.1) -> Track:
    t = np.arange(n) * dt
    return Track(
        t_s=t,
        north_m=v * t,
        east_m=np.zeros(n),
        up_m=np.full(n, 300.0),
        heading_rad=np.zeros(n),
        airspeed_mps=np.full(n, v),
        turn_rate_rps=np.zeros(n),
    )


def test_reference_interpolates_heading_on_the_circle() -> None:
    tr = _straight_track()
    h = np.full(len(tr), math.pi - 0.01)
    h[300:] = -math.pi + 0.01
    tr2 = Track(tr.t_s, tr.north_m, tr.east_m, tr.up_m, h, tr.airspeed_mps, tr.turn_rate_rps)
    _, _, _, heading, _, _ = reference_at(tr2, float(tr.t_s[299] + 0.05))
    assert abs(abs(heading) - math.pi) < 0.02


def test_on_reference_gives_the_reference() -> None:
    env = airframe("c172p").envelope
    tr = _straight_track()
    trk = Tracker(env, tr)
    sp = trk.update(Measured(10.0, 400.0, 0.0, 0.0, 0.0, 40.0))
    assert abs(sp.airspeed_mps - 40.0) < 1e-6
    assert abs(sp.turn_rate_rps) < 1e-9


def _crosswind_circle(wind_east: float = 5.0, n: int = 3001, dt: float = 0.1) -> Track:
    """A 600 m clockwise circle flown at 40 m/s over the ground in a steady easterly-blowing
    wind, as the planners write it: ground positions, the **air** heading and airspeed."""
    t = np.arange(n) * dt
    rate = 40.0 / 600.0
    th = rate * t
    north, east = 600.0 * np.cos(th), 600.0 * np.sin(th)
    course = th + math.pi / 2
    ground = 40.0 * np.exp(1j * course)
    air = ground - 1j * wind_east
    return Track(
        t_s=t,
        north_m=north,
        east_m=east,
        up_m=np.full(n, 300.0),
        heading_rad=np.angle(air),
        airspeed_mps=np.abs(air),
        turn_rate_rps=np.gradient(np.unwrap(np.angle(air)), t),
    )


def test_reference_crab_is_course_minus_air_heading() -> None:
    tr = _crosswind_circle()
    for k in (100, 777, 2000):
        t = float(tr.t_s[k] + 0.03)
        course = 40.0 / 600.0 * t + math.pi / 2
        want = float(wrap_pi(course - reference_at(tr, t)[3]))
        assert abs(reference_crab(tr, t) - want) < 2e-3
    assert reference_crab(_straight_track(), 3.0) == 0.0


def test_on_the_ground_path_in_wind_needs_no_correction() -> None:
    """A vehicle exactly on the reference in a crosswind (its course is the path's, its heading
    crabbed) gets the reference's own turn rate: the tracker compares course with course (with
    the air heading it saw a ~7 deg course error and flew ~20 m off the path to cancel it)."""
    env = airframe("c172p").envelope
    tr = _crosswind_circle()
    trk = Tracker(env, tr)
    k = 1234
    t = float(tr.t_s[k])
    course = 40.0 / 600.0 * t + math.pi / 2
    m = Measured(t, float(tr.north_m[k]), float(tr.east_m[k]), course, 0.0, 40.0)
    sp = trk.update(m)
    assert abs(sp.cross_error_m) < 1e-6 and abs(sp.along_error_m) < 1e-6
    assert abs(sp.turn_rate_rps - float(tr.turn_rate_rps[k])) < 2e-3 * 0.35


def test_closes_cross_track_error_in_the_right_direction() -> None:
    env = airframe("c172p").envelope
    trk = Tracker(env, _straight_track())
    right = trk.update(Measured(10.0, 400.0, 80.0, 0.0, 0.0, 40.0))  # 80 m right of the line
    assert right.cross_error_m > 0 and right.turn_rate_rps < 0
    trk2 = Tracker(env, _straight_track())
    behind = trk2.update(Measured(10.0, 350.0, 0.0, 0.0, 0.0, 40.0))  # 50 m behind
    assert behind.along_error_m > 0 and behind.airspeed_mps > 40.0


def test_closed_loop_kinematic_vehicle_converges() -> None:
    """A unicycle flying the setpoints converges onto a straight reference from 150 m off."""
    env = airframe("c172p").envelope
    tr = _straight_track(n=3001)
    trk = Tracker(env, tr)
    n, e, h, v = -60.0, 150.0, math.radians(30), 40.0
    dt = 0.1
    for k in range(2500):
        sp = trk.update(Measured(k * dt, n, e, h, h, v))
        v = sp.airspeed_mps
        h += sp.turn_rate_rps * dt
        n += v * math.cos(h) * dt
        e += v * math.sin(h) * dt
    assert abs(sp.cross_error_m) < 2.0
    assert abs(sp.along_error_m) < 5.0


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-800, 800),
            st.floats(-800, 800),
            st.floats(-math.pi, math.pi),
            st.floats(20, 70),
        ),
        min_size=5,
        max_size=60,
    ),
    st.sampled_from(["c172p", "J3Cub"]),
)
def test_setpoints_always_admissible(measurements, name) -> None:
    """Whatever the measured errors, the command stream passes the envelope check."""
    env = airframe(name).envelope
    tr = _straight_track(v=env.v_min_mps + 0.5 * (env.v_max_mps - env.v_min_mps))
    trk = Tracker(env, tr)
    t, v, w = [], [], []
    for k, (dn, de, course, vm) in enumerate(measurements):
        tk = 0.1 * k
        sp = trk.update(Measured(tk, float(tr.north_m[k]) + dn, de, course, course, vm))
        t.append(tk)
        v.append(sp.airspeed_mps)
        w.append(sp.turn_rate_rps)
    # the first command may jump from nothing; rates are checked between commands
    adm = admissibility(env, t, v, w)
    assert adm.all_ok, adm.worst()


def test_autopilot_gains_keep_feedback_off_the_speed_limits() -> None:
    from planner.tracking import AUTOPILOT_GAINS

    env = airframe("c172p").envelope
    tr = _straight_track(v=32.0)  # the reference 2 m/s above v_min
    g = AUTOPILOT_GAINS
    assert g.speed_margin_mps > 0
    trk = Tracker(env, tr, g)
    # far ahead of the reference: the feedback wants to slow down hard, but stops at
    # v_min + margin (31 m/s), not at v_min; the reference itself (32) is above that
    for k in range(200):
        t = 0.1 * k
        sp = trk.update(Measured(t, 32.0 * t + 200.0, 0.0, 0.0, 0.0, 32.0))
    assert sp.airspeed_mps == pytest.approx(env.v_min_mps + g.speed_margin_mps)
    # a reference below v_min + margin is flown as it is (the plan's own speed)
    slow = _straight_track(v=30.5)
    trk = Tracker(env, slow, g)
    for k in range(200):
        t = 0.1 * k
        sp = trk.update(Measured(t, 30.5 * t + 200.0, 0.0, 0.0, 0.0, 30.5))
    assert sp.airspeed_mps == pytest.approx(30.5, abs=1e-6)


def test_a_slower_aircraft_is_never_asked_for_a_turn_tighter_than_r_min() -> None:
    # far off to the left of a straight reference, the feedback wants a hard right turn; the
    # command speed is the reference's 40 m/s but the aircraft flies 30 m/s (e.g. accelerating
    # back onto a plan): the autopilot banks for the turn rate at 30 m/s, so the turn rate must
    # be admissible there, not only at 40 m/s (before: 40/250 rad/s, a 188 m turn at 30 m/s)
    env = airframe("c172p").envelope
    tr = _straight_track()
    last = None
    for k in range(200):  # let the rate limit ramp the turn rate up to its cap
        trk = Tracker(env, tr, last=last)
        sp = trk.update(Measured(10.0 + 0.1 * k, 400.0, -900.0, 0.0, 0.0, 30.0))
        last = sp
        assert 30.0 / abs(sp.turn_rate_rps or 1e-9) >= env.r_min_m * (1 - 1e-6)
    assert abs(last.turn_rate_rps) > 0.9 * 30.0 / env.r_min_m  # it does turn, at the limit
