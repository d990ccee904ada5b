"""JsbsimVehicle: trim at the initial state, wind without a start-up transient, inner loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.core.frames import LocalFrame
from planner.core.spec import InitialState, WindSpec
from sim.fleet import model_root
from sim.vehicle import JsbsimVehicle, TrimError

ORG = LocalFrame(47.0, 8.0, 500.0)


def test_trimmed_at_initial_state_in_wind():
    init = InitialState(100.0, -50.0, 300.0, math.radians(30), 40.0)
    v = JsbsimVehicle("c172p", init, ORG, WindSpec(4.0, -3.0))
    s0 = v.state()
    assert abs(s0.north_m - 100) < 0.01 and abs(s0.east_m + 50) < 0.01 and abs(s0.up_m - 300) < 0.01
    assert abs(s0.airspeed_mps - 40) < 1e-6 and abs(s0.heading_rad - math.radians(30)) < 1e-6
    assert abs(s0.wind_north_mps - 4) < 1e-9 and abs(s0.wind_east_mps + 3) < 1e-9
    v.step(240)
    s = v.state()
    assert abs(s.airspeed_mps - 40) < 0.1 and abs(s.climb_rate_mps) < 0.2  # no transient
    # ground velocity = air velocity + wind
    vn = 40 * math.cos(math.radians(30)) + 4
    ve = 40 * math.sin(math.radians(30)) - 3
    assert abs(s.groundspeed_mps - math.hypot(vn, ve)) < 0.3
    assert s.stall_flag == 0.0 and 0.9 < s.nz_g < 1.1


@pytest.mark.parametrize("model,v_mps", [("c172p", 40.0), ("J3Cub", 25.0), ("skywalker_x8", 18.0)])
def test_inner_loop_turn_rate_speed_altitude(model, v_mps):
    v = JsbsimVehicle(model, InitialState(0, 0, 300, 0, v_mps), ORG, root_dir=model_root(model))
    h0 = v.state().alt_m
    w = math.radians(6.0)
    v.set_targets(turn_rate_rps=w, airspeed_mps=v_mps + 3)
    rates, speeds, alts = [], [], []
    for _ in range(60 * 10):
        v.step(12)
        s = v.state()
        if s.t_s > 30:
            rates.append(s.turn_rate_rps)
            speeds.append(s.airspeed_mps)
        alts.append(s.alt_m)
    assert abs(np.mean(rates) - w) < 0.03 * w
    assert np.max(np.abs(np.array(speeds) - (v_mps + 3))) < 1.0
    assert np.max(np.abs(np.array(alts) - h0)) < 10.0
    v.set_targets(heading_rad=math.radians(90))
    v.step(120 * 40)
    assert abs(v.state().heading_rad - math.radians(90)) < math.radians(2)


def test_untrimmable_and_unknown_models_fail_clearly():
    with pytest.raises(TrimError, match="cannot trim J3Cub"):
        JsbsimVehicle("J3Cub", InitialState(0, 0, 300, 0, 90.0), ORG)
    with pytest.raises(ValueError, match="no_such_plane"):
        JsbsimVehicle("no_such_plane", InitialState(0, 0, 300, 0, 40.0), ORG)


def test_time_and_altitude_varying_wind_is_the_planner_field():
    from planner.core.wind import WindField

    wind = WindSpec(2.0, 1.0, variation=((1.5, -0.5, 60.0, 0.5),), gradient=(0.01, 0.0, 300.0))
    field = WindField.from_spec(wind)
    v = JsbsimVehicle("c172p", InitialState(0, 0, 300, 0, 40.0), ORG, wind)
    s0 = v.state()
    assert np.allclose((s0.wind_north_mps, s0.wind_east_mps), field.at(300.0, 0.0), atol=1e-9)
    v.set_targets(altitude_m=ORG.alt_m + 350.0)
    for _ in range(4):
        v.step(120 * 7)
        s = v.state()
        # the wind was written at the last control step (at most 1/40 s earlier)
        t_ctl = s.t_s - (s.t_s % (3 * v.dt_s))
        want = field.at(s.alt_m - ORG.alt_m, t_ctl)
        assert np.allclose((s.wind_north_mps, s.wind_east_mps), want, atol=0.05), (s.t_s, want)
        assert abs(s.airspeed_mps - 40.0) < 1.5  # a gentle 1.6 m/s, 60 s gust is held
