"""The circular formation's setup: orbits, centre path, wind and team, SI, from a MissionSpec."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.spec import MissionSpec
from planner.core.wind import WindField
from planner.engine.problem import TeamSetup, team_fields
from planner.problems.circular_formation.orbit import CentrePath

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OrbitSpec:
    """One orbit of the formation (SI).

    Attributes:
        radius: R, m.
        speed: U, speed over the ground relative to the centre, m/s.
        rate: signed angular rate, rad/s (+ clockwise).
        phase0: bearing of the virtual leader at t = 0, rad.
        members: vehicle indices on this orbit.
        offsets: slot bearing offset of each member from the leader, rad.
    """

    radius: float
    speed: float
    rate: float
    phase0: float
    members: tuple[int, ...]
    offsets: tuple[float, ...]

    @property
    def direction(self) -> str:
        """``cw`` or ``ccw``."""
        return "cw" if self.rate > 0 else "ccw"


@dataclass(frozen=True)
class CircularSetup(TeamSetup):
    """Everything the circular problem needs, SI units.

    Attributes (besides :class:`~planner.engine.problem.TeamSetup`'s team):
        initial: (N, 4) north, east, heading, airspeed at t = 0.
        dt, duration_max: sample period and time limit, s.
        settle_s: planning continues this long after the last vehicle joined, s.
        min_separation: guaranteed minimum horizontal distance, m.
        centre: the orbit centre's motion.
        wind: the mission's wind field.
        orbits: the orbits.
        holding_speed, holding_radius: holding-circle speed (m/s) and radius (m), or None to
            choose (the smallest radius admissible forever for every vehicle, +10 %).
        join_min_s, join_max_s: shortest and longest join blend tried, s.
        retry_s: period of the join attempts, s.
    """

    initial: FloatArray
    dt: float
    duration_max: float
    settle_s: float
    min_separation: float
    centre: CentrePath
    wind: WindField
    orbits: tuple[OrbitSpec, ...]
    holding_speed: float | None = None
    holding_radius: float | None = None
    join_min_s: float = 60.0
    join_max_s: float = 900.0
    retry_s: float = 2.0


def setup_from_spec(spec: MissionSpec) -> CircularSetup:
    """MissionSpec (type ``circular_formation``, SI task dict) -> setup."""
    task = spec.task
    ids = [v.id for v in spec.vehicles]
    index = {vid: i for i, vid in enumerate(ids)}
    orbits = []
    for o in task["orbits"]:
        members = tuple(index[v] for v in o["vehicles"])
        sgn = 1.0 if o.get("direction", "cw") == "cw" else -1.0
        given = o.get("phases_rad")
        if given:
            offsets = tuple(float(given[v]) for v in o["vehicles"])
        else:
            m = len(members)
            offsets = tuple(-sgn * 2.0 * math.pi * k / m for k in range(m))
        speed = float(o["airspeed_mps"])
        radius = float(o["radius_m"])
        orbits.append(
            OrbitSpec(
                radius=radius,
                speed=speed,
                rate=sgn * speed / radius,
                phase0=float(o.get("phase_rad", 0.0)),
                members=members,
                offsets=offsets,
            )
        )
    c = task["centre"]
    wps = tuple(complex(w["north_m"], w["east_m"]) for w in task.get("centre_waypoints") or [])
    cspeed = float(task.get("centre_speed_mps") or 0.0)
    blend = task.get("centre_blend_s")
    centre = CentrePath(
        complex(c["north_m"], c["east_m"]),
        wps,
        cspeed,
        float(blend) if blend else max(30.0, 20.0 * cspeed),
    )
    hold = task.get("holding") or {}
    vs = spec.vehicles
    return CircularSetup(
        **team_fields(spec),
        initial=np.array(
            [
                [v.initial.north_m, v.initial.east_m, v.initial.heading_rad, v.initial.airspeed_mps]
                for v in vs
            ]
        ),
        dt=float(task["dt_s"]),
        duration_max=float(task["duration_max_s"]),
        settle_s=float(task.get("settle_s", 60.0)),
        min_separation=float(task["min_separation_m"]),
        centre=centre,
        wind=WindField.from_spec(spec.wind),
        orbits=tuple(orbits),
        holding_speed=hold.get("airspeed_mps"),
        holding_radius=hold.get("radius_m"),
        join_max_s=float(task.get("join_time_max_s", 900.0)),
    )
