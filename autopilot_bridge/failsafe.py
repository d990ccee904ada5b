"""Failsafe: a vehicle whose telemetry or setpoints stop is sent to a safe loiter and marked lost.

ArduPlane's GUIDED_CHANGE_* targets never expire (a companion that dies leaves the aircraft
flying its last heading, speed and altitude indefinitely), so the bridge must itself command a
safe state.  Each bridge tick :class:`Failsafe` checks every active vehicle:

* telemetry: no GLOBAL_POSITION_INT for more than ``telemetry_timeout_s`` (1.5 s default);
* planner watchdog: no setpoint for that vehicle for more than ``planner_timeout_s`` (the
  planner stopped, crashed or dropped the vehicle); also armed right after ``prepare`` with
  ``start_grace_s`` so a planner that never starts is caught;
* mode: the autopilot left the guided mode (a pilot took over): the vehicle is released without
  a loiter command, because fighting the pilot is worse than losing the formation.

A lost vehicle gets :meth:`AutopilotProfile.safe_loiter` (GUIDED_CHANGE_SPEED to an admissible
loiter speed + DO_REPOSITION with an admissible radius; ArduPlane: a circle joined on a tangent
just past its last known position, :func:`planner.core.loiter.tangent_loiter_centre`, resent
unchanged on retries while no newer position arrives); until that is acknowledged it is retried
every ``loiter_retry_s`` (a cut link may come back), and when positions arrive again before it
got through (a radio fade ended) it is redrawn at once from where the aircraft is now, so the
loiter it finally accepts is not a hard turn away from the one it flew meanwhile.  The other
vehicles carry on: nothing here touches them.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class VehicleStatus(enum.Enum):
    """Where a vehicle is in the bridge's life cycle."""

    IDLE = "idle"  #: link open, not (yet) prepared
    ACTIVE = "active"  #: prepared and streaming setpoints
    LOST = "lost"  #: failsafe fired: loitering (or released to a pilot)
    FAILED = "failed"  #: prepare failed (missing, wrong autopilot, refused)
    DONE = "done"  #: the bridge closed normally and left it loitering


@dataclass(frozen=True)
class FailsafeConfig:
    """Failsafe thresholds, in vehicle seconds (divided by the profile's ``time_scale``).

    Attributes:
        telemetry_timeout_s: telemetry silence that marks a vehicle lost.
        planner_timeout_s: setpoint silence that marks a vehicle lost.
        start_grace_s: time after ``prepare`` for the first setpoint.
        loiter_retry_s: resend the loiter command this often until it is ACKed.
        release_on_mode_change: a vehicle leaving the guided mode is released (not loitered).
    """

    telemetry_timeout_s: float = 1.5
    planner_timeout_s: float = 1.0
    start_grace_s: float = 5.0
    loiter_retry_s: float = 2.0
    release_on_mode_change: bool = True

    def __post_init__(self) -> None:
        for name in ("telemetry_timeout_s", "planner_timeout_s", "start_grace_s", "loiter_retry_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be > 0, got {v}")


@dataclass(frozen=True)
class LossEvent:
    """Why and where a vehicle was lost.

    Attributes:
        vehicle: mission vehicle id.
        sysid: MAVLink system id.
        t_s: monotonic time of the decision, s.
        reason: one line: what stopped.
        kind: 'telemetry', 'planner', 'mode' or 'command'.
        position_m: last known local (north, east, up), m, or None.
        loitered: a loiter command was sent (False when released to a pilot).
        vehicle_t_s: the bridge's ``vehicle_clock`` at the decision, s (None without one).
    """

    vehicle: str
    sysid: int
    t_s: float
    reason: str
    kind: str
    position_m: tuple[float, float, float] | None
    loitered: bool
    vehicle_t_s: float | None = None


class Failsafe:
    """The decision part: given times, say which vehicles are lost and why (no I/O).

    Args:
        config: thresholds.
        time_scale: vehicle seconds per wall second.
    """

    def __init__(self, config: FailsafeConfig, time_scale: float = 1.0) -> None:
        self.config = config
        self.scale = time_scale

    def check(
        self,
        now: float,
        last_position_s: float | None,
        last_setpoint_s: float | None,
        active_since_s: float,
        in_guided: bool,
    ) -> tuple[str, str] | None:
        """(kind, reason) when a vehicle must be declared lost at ``now``, else None."""
        c = self.config
        if not in_guided:
            return "mode", "autopilot left the guided mode"
        ref = last_position_s if last_position_s is not None else active_since_s
        silent = (now - ref) * self.scale
        if silent > c.telemetry_timeout_s:
            return "telemetry", (
                f"no telemetry for {silent:.1f} s (limit {c.telemetry_timeout_s:g} s)"
            )
        if last_setpoint_s is None:
            idle = (now - active_since_s) * self.scale
            if idle > c.start_grace_s:
                return "planner", f"planner sent no setpoint within {c.start_grace_s:g} s"
            return None
        quiet = (now - last_setpoint_s) * self.scale
        if quiet > c.planner_timeout_s:
            return "planner", (
                f"planner stopped: no setpoint for {quiet:.1f} s (limit {c.planner_timeout_s:g} s)"
            )
        return None
