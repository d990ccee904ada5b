"""Per-step controllers of the closed-loop runner (:func:`mission.flight.fly_sim`) and link cuts.

Most missions are flown by one :class:`planner.tracking.Tracker` per vehicle along its planned
track.  A mission type whose task module gives a flight controller
(:meth:`mission.tasks.base.MissionTask.flight_controller`) is flown by it instead, from every
vehicle's measured state: ``leader_follower``'s control graph
(:class:`mission.tasks.leader_follower.LeaderFollowerFlight`). :func:`flight_controller` asks
the task registry (:data:`mission.tasks.TASKS`); nothing here names a mission type.

Link cuts (:func:`link_cuts`): the cuts the mission's type schedules (``leader_follower``'s
``losses``) and ``FlightOptions.cut_links`` cut a vehicle's downlink at a plan time; the bridge
then hears nothing from it, its failsafe declares it lost (telemetry timeout on the vehicle
clock) and commands the DO_REPOSITION loiter, which still reaches the aircraft.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from mission.tasks import TASKS
from mission.tasks.base import FlightController
from planner.core.plan import Plan
from planner.core.spec import MissionSpec


def link_cuts(spec: MissionSpec, cut_links: Mapping[str, float] | None) -> dict[str, float]:
    """Vehicle id -> plan time (s) at which its link is cut.

    ``cut_links`` None: the cuts the mission's type schedules
    (:meth:`mission.tasks.base.MissionTask.scheduled_link_cuts`: a ``leader_follower``'s
    ``losses``, none for the other types); otherwise exactly ``cut_links``.

    Raises:
        ValueError: an unknown vehicle id or a negative / non-finite time.
    """
    if cut_links is None:
        task = TASKS.get(str(spec.task.get("type", "")))
        cuts = task.scheduled_link_cuts(spec.task) if task is not None else {}
    else:
        cuts = {str(k): float(v) for k, v in cut_links.items()}
    ids = {v.id for v in spec.vehicles}
    for vid, t in cuts.items():
        if vid not in ids:
            raise ValueError(f"cut_links: unknown vehicle id {vid!r}")
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"cut_links: time of {vid!r} must be finite and >= 0, got {t!r}")
    return cuts


def flight_controller(spec: MissionSpec, plan: Plan) -> FlightController | None:
    """The per-step controller of the mission's type, as its task module says
    (:meth:`mission.tasks.base.MissionTask.flight_controller`); None: one tracker per vehicle.

    Args:
        spec: the mission (SI).
        plan: its plan.
    """
    task = TASKS.get(str(spec.task.get("type", "")))
    return task.flight_controller(spec, plan) if task is not None else None
