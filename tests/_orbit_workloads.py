"""Orbit missions built in code for the tests and the benchmarks: ``ring_spec`` (the circular
formation's scaling workload) and ``sphere_spec`` (the spherical formation's).  Test helpers
only: the planner never builds example missions."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.core.airframes import airframe
from planner.core.spec import InitialState, MissionSpec, VehicleSpec, WindSpec
from planner.core.wind import WindField
from planner.problems.spherical_formation.setup import LEADER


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


def sphere_spec(
    n: int,
    airframe_name: str = "c172p",
    radius_m: float = 1200.0,
    polar_deg: Sequence[float] = (30.0, 15.0, 0.0, -15.0),
    wind: Any = None,
    controller: str = "delay_aware",
    duration_s: float = 300.0,
    dt_s: float = 0.1,
    delay_max_s: float = 1.0,
    phase_error_deg: float = 20.0,
    up_offset_m: float = 60.0,
    rate_dps: float | None = None,
    seed: int = 0,
) -> MissionSpec:
    """A spherical formation of ``n`` identical airframes: orbit ``k`` at ``polar_deg[k % L]``,
    the vehicles sharing an orbit evenly spread in phase, a chain graph ``leader -> u0 -> u1 ->
    ...`` plus ``u_{n-1} -> u1`` (a directed cycle), delays in ``[0, delay_max_s]``.  Vehicles
    start on their orbit circle (horizontally) with phase errors up to ``phase_error_deg``,
    ``up_offset_m`` below or above their orbit altitude, flying the tangent at the leader rate.
    ``wind``: a :class:`planner.core.spec.WindSpec` or None."""
    af = airframe(airframe_name)
    rng = np.random.default_rng(seed)
    levels = len(polar_deg)
    per_level = [sum(1 for k in range(n) if k % levels == lv) for lv in range(levels)]
    centre = (0.0, 0.0, 1200.0)
    field_ = WindField.from_spec(wind)
    cos_p = np.cos(np.radians(np.asarray(polar_deg, dtype=float)))
    if rate_dps is None:
        # the middle of the feasible ground-speed band of the largest and smallest orbits
        wmax = field_.bound(0.0, 3000.0)
        lo = (af.envelope.v_min_mps * 1.15 + wmax) / (radius_m * float(np.min(cos_p)))
        hi = (af.envelope.v_max_mps * 0.9 - wmax) / (radius_m * float(np.max(cos_p)))
        rate = 0.5 * (lo + hi)
    else:
        rate = math.radians(rate_dps)
    vehicles = []
    orbits: dict[str, dict[str, float]] = {}
    for k in range(n):
        lv = k % levels
        slot = k // levels
        phi = math.radians(polar_deg[lv])
        star = 2.0 * math.pi * slot / per_level[lv]
        r = radius_m * math.cos(phi)
        up = centre[2] + radius_m * math.sin(phi)
        th = star + math.radians(phase_error_deg) * float(rng.uniform(-1.0, 1.0))
        pn, pe = centre[0] + r * math.cos(th), centre[1] + r * math.sin(th)
        gt = r * rate
        gn, ge = -math.sin(th) * gt, math.cos(th) * gt
        wn, we = field_.at(up, 0.0)
        an, ae = gn - wn, ge - we
        vid = f"u{k}"
        orbits[vid] = {"polar_rad": phi, "phase_rad": star}
        vehicles.append(
            VehicleSpec(
                id=vid,
                sysid=1 + k % 254,
                airframe=airframe_name,
                envelope=af.envelope,
                initial=InitialState(
                    pn,
                    pe,
                    up + (up_offset_m if k % 2 else -up_offset_m),
                    math.atan2(ae, an),
                    math.hypot(an, ae),
                ),
                link=f"udpout:127.0.0.1:{20000 + k}",
            )
        )
    edges = [[LEADER, "u0"]] + [[f"u{k}", f"u{k + 1}"] for k in range(n - 1)]
    if n > 2:
        edges.append([f"u{n - 1}", "u1"])
    task = {
        "type": "spherical_formation",
        "dt_s": dt_s,
        "duration_max_s": duration_s,
        "sphere": {
            "north_m": centre[0],
            "east_m": centre[1],
            "up_m": centre[2],
            "radius_m": radius_m,
        },
        "leader": {"phase_rad": 0.0, "rate_rps": rate},
        "orbits": orbits,
        "communication": {
            "edges": edges,
            "delay": {"min_s": 0.0, "max_s": delay_max_s, "period_s": 7.0, "seed": seed},
        },
        "controller": controller,
    }
    return MissionSpec(
        name=f"sphere_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=wind,
        task=task,
    )
