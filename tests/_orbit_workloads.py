"""Orbit missions built in code for the tests and the benchmarks (``ring_spec``: the circular
formation's scaling workload).  Test helpers only: the planner never builds example missions."""

from __future__ import annotations

import math

from planner.core.airframes import airframe
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec


def ring_spec(
    n: int,
    per_orbit: int = 6,
    airframe_name: str = "c172p",
    dt_s: float = 0.1,
    duration_s: float = 2400.0,
    wind_east_mps: float = 0.0,
) -> MissionSpec:
    """``n`` identical airframes joining ``ceil(n / per_orbit)`` clockwise orbits (radii 900 m,
    1200 m, ...) from a ring 1.5 km outside the outer orbit, evenly spaced, flying clockwise."""
    af = airframe(airframe_name)
    n_orb = math.ceil(n / per_orbit)
    radii = [900.0 + 300.0 * o for o in range(n_orb)]
    r0 = radii[-1] + 1500.0
    vehicles = []
    for k in range(n):
        b = 2.0 * math.pi * k / n
        vehicles.append(
            VehicleSpec(
                id=f"u{k}",
                sysid=1 + k % 254,
                airframe=airframe_name,
                envelope=af.envelope,
                initial=InitialState(
                    r0 * math.cos(b), r0 * math.sin(b), 300.0, b + 0.5 * math.pi, af.cruise_mps
                ),
                link=f"udpout:127.0.0.1:{20000 + k}",
            )
        )
    orbits = [
        {
            "radius_m": radii[o],
            "airspeed_mps": af.cruise_mps,
            "direction": "cw",
            "phase_rad": 0.0,
            "vehicles": [v.id for v in vehicles[o::n_orb]],
            "phases_rad": None,
        }
        for o in range(n_orb)
    ]
    task = {
        "type": "circular_formation",
        "dt_s": dt_s,
        "duration_max_s": duration_s,
        "min_separation_m": 100.0,
        "centre": {"north_m": 0.0, "east_m": 0.0},
        "orbits": orbits,
        "settle_s": 30.0,
    }
    return MissionSpec(
        name=f"ring_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=WindSpec(0.0, wind_east_mps) if wind_east_mps else None,
        task=task,
    )
