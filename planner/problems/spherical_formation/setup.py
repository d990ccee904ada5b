"""The spherical formation's setup: sphere, orbits, leader, graph, delays, gains and wind, SI,
from a MissionSpec; and the shared virtual state (the virtual leader)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.spec import MissionSpec, VehicleSpec
from planner.core.wind import WindField
from planner.problems.spherical_formation.network import DelayModel

FloatArray = NDArray[np.float64]

#: The name of the virtual leader in ``communication.edges``.
LEADER = "leader"
#: Controllers: the seed's delay-aware design and the delay-free comparison.
CONTROLLERS = ("delay_aware", "delay_free")


@dataclass(frozen=True)
class Gains:
    """Formation and guidance gains (SI).

    Attributes:
        k: consensus gain of the phase references, 1/s.
        k_theta: phase tracking gain, 1/s.
        k_radial: radial (orbit) error gain, 1/s.
        k_heading: heading error gain, 1/s.
        k_up: altitude (sphere) error gain, 1/s.
        rate_band: largest relative deviation of a reference phase rate from Omega_0.
    """

    k: float = 0.1
    k_theta: float = 0.03
    k_radial: float = 0.1
    k_heading: float = 0.5
    k_up: float = 0.05
    rate_band: float = 0.15


@dataclass(frozen=True)
class SphereSetup:
    """Everything the spherical formation problem needs, SI.

    Attributes:
        name, origin: mission name and origin.
        vehicles: vehicle specs, mission order.
        centre: sphere centre (north, east, up), m.
        radius: sphere radius, m.
        polar: (N,) polar angle (latitude) of each vehicle's orbit, rad.
        pattern: (N,) formation phases psi*_i, rad.
        leader_phase: psi_0(0), rad.
        leader_rate: Omega_0, rad/s (positive = clockwise seen from above = right turns).
        edges: (from, to) index pairs, the leader is -1.
        delay: the delay model.
        controller: one of :data:`CONTROLLERS`.
        gains: the gains.
        wind: the wind field.
        dt: sample period, s.
        duration: planned time, s.
        min_separation: smallest 3-D distance the plan must keep between any two vehicles,
            between samples too (0: not checked), m.
    """

    name: str
    origin: dict[str, float]
    vehicles: tuple[VehicleSpec, ...]
    centre: tuple[float, float, float]
    radius: float
    polar: FloatArray
    pattern: FloatArray
    leader_phase: float
    leader_rate: float
    edges: tuple[tuple[int, int], ...]
    delay: DelayModel
    controller: str
    gains: Gains
    wind: WindField
    dt: float
    duration: float
    min_separation: float = 0.0

    @property
    def orbit_radius(self) -> FloatArray:
        """R_i = rho cos phi_i, m."""
        return self.radius * np.cos(self.polar)

    @property
    def orbit_up(self) -> FloatArray:
        """U_i = C_up + rho sin phi_i, m."""
        return self.centre[2] + self.radius * np.sin(self.polar)


@dataclass(frozen=True)
class LeaderState:
    """The shared virtual state: the virtual leader at one sample.

    Attributes:
        step: sample index.
        t_s: time, s.
        phase: psi_0, rad (unwrapped).
    """

    step: int
    t_s: float
    phase: float


def setup_from_spec(spec: MissionSpec, controller: str | None = None) -> SphereSetup:
    """SphereSetup of a validated mission (``type: spherical_formation``, SI task dict).

    ``controller`` overrides the mission's (for the delay comparison)."""
    t = spec.task
    ids = [v.id for v in spec.vehicles]
    index = {vid: i for i, vid in enumerate(ids)}
    index[LEADER] = -1
    sph = t["sphere"]
    orbits = t["orbits"]
    comm = t["communication"]
    d = comm.get("delay") or {}
    gains = Gains(**(t.get("gains") or {}))
    return SphereSetup(
        name=spec.name,
        origin=dict(spec.origin),
        vehicles=tuple(spec.vehicles),
        centre=(float(sph["north_m"]), float(sph["east_m"]), float(sph["up_m"])),
        radius=float(sph["radius_m"]),
        polar=np.array([orbits[v]["polar_rad"] for v in ids], dtype=float),
        pattern=np.array([orbits[v]["phase_rad"] for v in ids], dtype=float),
        leader_phase=float(t["leader"]["phase_rad"]),
        leader_rate=float(t["leader"]["rate_rps"]),
        edges=tuple((index[a], index[b]) for a, b in comm["edges"]),
        delay=DelayModel(
            float(d.get("min_s", 0.0)),
            float(d.get("max_s", 1.0)),
            float(d.get("period_s", 7.0)),
            int(d.get("seed", 0)),
        ),
        controller=controller or str(t.get("controller", "delay_aware")),
        gains=gains,
        wind=WindField.from_spec(spec.wind),
        dt=float(t["dt_s"]),
        duration=float(t["duration_max_s"]),
        min_separation=float(t.get("min_separation_m", 0.0)),
    )
