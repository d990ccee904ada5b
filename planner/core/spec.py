"""Plain planner inputs: what the mission layer hands the planner (no pydantic, no files).

The mission layer (:mod:`mission.schema`) validates YAML and converts it to these frozen
dataclasses; the planner, sim and bridge consume only these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from planner.core.envelope import Envelope


@dataclass(frozen=True)
class InitialState:
    """A vehicle's state at t = 0, local frame.

    Attributes:
        north_m, east_m, up_m: position, m.
        heading_rad: heading clockwise from true north, rad.
        airspeed_mps: true airspeed, m/s.
    """

    north_m: float
    east_m: float
    up_m: float
    heading_rad: float
    airspeed_mps: float


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of a mission.

    Attributes:
        id: unique name.
        sysid: MAVLink system id, 1-254, unique.
        airframe: airframe name ("custom" for an explicit envelope).
        envelope: limits after overrides.
        initial: state at t = 0.
        link: the bridge's connection string (e.g. ``udpout:127.0.0.1:14561``).
        signing_key_file: path of a 32-byte key (or hex) for MAVLink 2 signing, or None.
    """

    id: str
    sysid: int
    airframe: str
    envelope: Envelope
    initial: InitialState
    link: str
    signing_key_file: str | None = None


@dataclass(frozen=True)
class WindSpec:
    """Steady wind (the direction it blows towards), plus optional turbulence and an optional
    deterministic spatiotemporal part (see :mod:`planner.core.wind`).

    Attributes:
        north_mps, east_mps: wind velocity, m/s.
        turbulence: turbulence settings (problem/sim specific), empty for none.
        variation: sinusoidal terms ``(north_mps, east_mps, period_s, phase_rad)`` added to the
            steady wind, each ``(north, east) * sin(2 pi t / period + phase)``; empty for none.
        gradient: ``(north_per_s, east_per_s, ref_up_m)``: the wind changes by
            ``(north_per_s, east_per_s) * (up - ref_up_m)`` with altitude (shear); None for none.
    """

    north_mps: float = 0.0
    east_mps: float = 0.0
    turbulence: dict[str, Any] = field(default_factory=dict)
    variation: tuple[tuple[float, float, float, float], ...] = ()
    gradient: tuple[float, float, float] | None = None

    @property
    def steady(self) -> bool:
        """True when the wind is the same everywhere at all times (no variation, no gradient)."""
        return not self.variation and self.gradient is None


@dataclass(frozen=True)
class MissionSpec:
    """A validated mission.

    Attributes:
        name: mission name.
        origin: {"lat_deg", "lon_deg", "alt_m"}.
        vehicles: vehicles in file order.
        wind: wind or None.
        task: the ``mission`` block as a plain dict (``type`` plus its parameters, SI units,
            already validated by the mission schema).
        source: path of the mission file ('' when built in code).
    """

    name: str
    origin: dict[str, float]
    vehicles: tuple[VehicleSpec, ...]
    wind: WindSpec | None
    task: dict[str, Any]
    source: str = ""
