"""The formation problem's setup: :class:`FormationSetup` and building it from a mission.

Everything here is read once, before planning: the slots of every phase shape (relative to the
structure centre), the waypoints and their altitudes, the sample period and the start state of
the structure fitted to the vehicles' initial states (:func:`fit_start`).  Shared by the rigid
formation, the reconfiguration and the leader-follower virtual leader.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.spec import MissionSpec
from planner.engine.problem import InfeasibleStartError, TeamSetup, team_fields

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FormationSetup(TeamSetup):
    """Everything a formation problem needs, in SI units.

    Attributes (besides :class:`~planner.engine.problem.TeamSetup`'s team):
        phases: (P, N, 2) slot (forward_m, right_m) of each vehicle in each phase shape.
        shape_phase: phase index of each mission shape (len S; rigid: [0]).
        shape_from_wp: ``from_waypoint`` of each mission shape (rigid: [0]).
        waypoints: (W, 2) north/east of the reference point's waypoints, m.
        waypoint_up: (W,) altitude the formation flies to on the leg to each waypoint (its mean
            altitude, vehicles keeping their vertical offsets), m; NaN keeps the previous one.
        dt: sample period, s.
        duration_max: time limit, s.
        cruise: team-goal speed, m/s.
        acceptance_radius: waypoint acceptance radius, m.
        wind: (north, east) steady wind, m/s.
        reconfigurable: True when shapes change (3 shared controls instead of 2).
        min_separation: the minimum member separation guaranteed, m (0 = not checked).
        start: (north, east, heading, speed) of the structure centre at t = 0.
        centre: the structure centre in the mission's slot frame (forward_m, right_m): the
            kinematics use slots relative to it (the centroid keeps the lever arms short);
            ``phases`` are relative to it, the mission's reference point is at ``-centre``.
        mission_type: the mission's ``type``.
        shapes: the mission's shapes as given (for the plan's extras).
    """

    phases: FloatArray
    shape_phase: tuple[int, ...]
    shape_from_wp: tuple[int, ...]
    waypoints: FloatArray
    waypoint_up: FloatArray
    dt: float
    duration_max: float
    cruise: float
    acceptance_radius: float
    wind: tuple[float, float]
    reconfigurable: bool
    min_separation: float
    start: tuple[float, float, float, float]
    centre: tuple[float, float]
    mission_type: str
    shapes: tuple[dict[str, Any], ...]


def slots_array(ids: Sequence[str], offsets: dict[str, Any]) -> FloatArray:
    """(N, 2) slot (forward_m, right_m) of each vehicle of ``ids``, in that order, from a
    mission's ``offsets`` mapping (id -> {forward_m, right_m}), m."""
    return np.array(
        [[float(offsets[i]["forward_m"]), float(offsets[i]["right_m"])] for i in ids],
        dtype=float,
    )


def fit_start(
    spec: MissionSpec, slots: FloatArray, tol_m: float | None = None
) -> tuple[float, float, float, float]:
    """Reference point (north, east), heading and speed that fit the vehicles to their slots.

    Raises:
        InfeasibleStartError: naming the vehicle whose heading, airspeed or position does not
            match a common straight flight with the slots.
    """
    vs = spec.vehicles
    h = np.array([v.initial.heading_rad for v in vs])
    spd = np.array([v.initial.airspeed_mps for v in vs])
    psi = math.atan2(float(np.mean(np.sin(h))), float(np.mean(np.cos(h))))
    v0 = float(np.mean(spd))
    for v in vs:
        dh = abs(float(wrap_pi(v.initial.heading_rad - psi)))
        if dh > math.radians(1.0):
            raise InfeasibleStartError(
                f"vehicle {v.id!r}: initial heading differs from the formation's "
                f"{math.degrees(psi):.2f} deg by {math.degrees(dh):.2f} deg (limit 1 deg)"
            )
        if abs(v.initial.airspeed_mps - v0) > 0.01 * v0:
            raise InfeasibleStartError(
                f"vehicle {v.id!r}: initial airspeed {v.initial.airspeed_mps:g} m/s differs from "
                f"the formation's common {v0:g} m/s by more than 1 %"
            )
    c, s = math.cos(psi), math.sin(psi)
    pos = np.array([[v.initial.north_m, v.initial.east_m] for v in vs])
    world = np.stack([slots[:, 0] * c - slots[:, 1] * s, slots[:, 0] * s + slots[:, 1] * c], 1)
    ref = pos - world
    p0 = np.median(ref, axis=0)  # robust: one misplaced vehicle does not drag the others
    if tol_m is None:
        d = np.hypot(*(slots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
        spacing = float(np.min(d[d > 0])) if np.any(d > 0) else 1.0
        tol_m = 0.05 * spacing
    errs = np.hypot(*(ref - p0).T)
    i = int(np.argmax(errs))
    if errs[i] > tol_m:
        raise InfeasibleStartError(
            f"vehicle {vs[i].id!r}: initial position is {float(errs[i]):.3g} m from its slot "
            f"(tolerance {tol_m:.3g} m, 5 % of the smallest spacing)"
        )
    p0 = ref.mean(axis=0)  # all inside the tolerance: the least-squares fit
    return float(p0[0]), float(p0[1]), psi, v0


def setup_from_spec(
    spec: MissionSpec,
    phases: FloatArray,
    shape_phase: Sequence[int],
    shape_from_wp: Sequence[int],
    shapes: Sequence[dict[str, Any]],
    reconfigurable: bool,
    min_separation: float,
) -> FormationSetup:
    """Common part of the rigid and reconfiguration builders."""
    task = spec.task
    phases = np.asarray(phases, dtype=float)
    start = fit_start(spec, phases[0])
    centre = phases.reshape(-1, 2).mean(axis=0)
    c, s = math.cos(start[2]), math.sin(start[2])
    start = (
        start[0] + centre[0] * c - centre[1] * s,
        start[1] + centre[0] * s + centre[1] * c,
        start[2],
        start[3],
    )
    wind = (spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0)
    return FormationSetup(
        **team_fields(spec),
        phases=phases - centre,
        shape_phase=tuple(shape_phase),
        shape_from_wp=tuple(shape_from_wp),
        waypoints=np.array([[w["north_m"], w["east_m"]] for w in task["waypoints"]], float),
        waypoint_up=np.array(
            [math.nan if w.get("up_m") is None else w["up_m"] for w in task["waypoints"]], float
        ),
        dt=float(task["dt_s"]),
        duration_max=float(task["duration_max_s"]),
        cruise=float(task["cruise_mps"]),
        acceptance_radius=float(task["acceptance_radius_m"]),
        wind=wind,
        reconfigurable=reconfigurable,
        min_separation=float(min_separation),
        start=start,
        centre=(float(centre[0]), float(centre[1])),
        mission_type=str(task["type"]),
        shapes=tuple(shapes),
    )


def min_spacing(slots: FloatArray) -> float:
    """Smallest pairwise distance between slots (inf for one vehicle), m."""
    n = slots.shape[0]
    if n < 2:
        return math.inf
    i, j = np.triu_indices(n, 1)
    return float(np.min(np.hypot(*(slots[i] - slots[j]).T)))
