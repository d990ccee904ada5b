"""The SITL fleet is deterministic for a seed: lockstep stepping never depends on the clock."""

from __future__ import annotations

from dataclasses import astuple

from planner.core.spec import WindSpec
from sim.fleet import Fleet
from tests._sitl import one_vehicle_spec


def _flown(seed: int) -> tuple:
    spec = one_vehicle_spec(wind=WindSpec(2.0, 3.0, {"sigma_mps": 1.5, "length_m": 200.0}))
    fleet = Fleet(spec, seed=seed)
    try:
        sv = fleet.vehicles[0]
        sv.vehicle.set_targets(turn_rate_rps=0.05)
        fleet.step_until(20.0)
        assert abs(fleet.time_s - 20.0) < fleet.period_s
        return astuple(sv.vehicle.state())
    finally:
        fleet.close()


def test_same_seed_same_flight_other_seed_other_gusts():
    a, b, c = _flown(3), _flown(3), _flown(4)
    assert a == b
    assert a != c
