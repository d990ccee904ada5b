"""Plan output of a radar deception: the UAVs' tracks, the phantom's, and the plan's extras."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track, VehiclePlan
from planner.engine.problem import RunResult
from planner.problems.radar_deception.agent import DeceptionAgent
from planner.problems.radar_deception.phantom import PhantomState

if TYPE_CHECKING:
    from planner.problems.radar_deception.problem import RadarDeceptionProblem

FloatArray = NDArray[np.float64]


def deception_plan(
    problem: RadarDeceptionProblem,
    result: RunResult[PhantomState],
    planning: dict[str, Any] | None = None,
) -> Plan:
    """The plan of a finished radar-deception run: every UAV's recorded samples (the values it
    checked), plus the extras ``phantom``, ``radars``, ``goal``, ``los_residual_rad``,
    ``range_ratio``, ``traffic`` and ``planning``.

    Args:
        problem: the problem that was run.
        result: the engine's result (phantom states, agents).
        planning: planning statistics for ``extras['planning']`` (omitted when empty).
    """
    agents = [a for a in result.agents if isinstance(a, DeceptionAgent)]
    ptrack = phantom_track(result.shared)
    vplans = []
    los: dict[str, float] = {}
    ratio_r: dict[str, list[float]] = {}
    ratio_v: dict[str, list[float]] = {}
    conv: dict[str, float] = {}
    for a in agents:
        tr = a.track()
        vid = a.vehicle.id
        vplans.append(VehiclePlan(vid, a.vehicle.sysid, a.vehicle.airframe, a.env, tr))
        los[vid] = float(np.max(los_residual_rad(tr, a.radar, ptrack)))
        rr = np.array(a.samples)[:, 7]
        vv = np.array(a.samples)[:, 9] / ptrack.airspeed_mps  # ground speed (no wind: air)
        ratio_r[vid], ratio_v[vid] = rr.tolist(), vv.tolist()
        conv[vid] = float(abs(rr[-1] - vv[-1]))
    final = result.shared[-1]
    traffic = result.traffic
    extras: dict[str, Any] = {
        "phantom": {
            "id": "phantom",
            "envelope": problem.phantom_env.to_dict(),
            **ptrack.to_dict(),
        },
        "radars": [
            {"north_m": float(r[0]), "east_m": float(r[1]), "up_m": float(r[2])}
            for r in problem.radars
        ],
        "goal": {
            "north_m": problem.goal.north_m,
            "east_m": problem.goal.east_m,
            "radius_m": problem.goal.radius_m,
            "reached": problem.goal_reached(final),
            "t_s": final.t_s,
        },
        "los_residual_rad": {"max": max(los.values(), default=0.0), "per_vehicle": los},
        "range_ratio": {
            "note": "r_i/R_i (= lam_i) and V_i/V per vehicle and sample (seed Fig. 18)",
            "r_over_R": ratio_r,
            "v_over_V": ratio_v,
            "final_abs_diff": conv,
        },
        "traffic": {
            "steps": traffic.steps,
            **traffic.per_step(),
            "fallback_steps": result.fallback_steps,
        },
    }
    if planning:
        extras["planning"] = dict(planning)
    return Plan(problem.name, dict(problem.origin), problem.dt_s, vplans, extras)


def phantom_track(states: Sequence[PhantomState]) -> Track:
    """The phantom's samples as a :class:`~planner.core.plan.Track`."""
    a = np.array(
        [
            (s.t_s, s.north_m, s.east_m, s.up_m, s.heading_rad, s.airspeed_mps, s.turn_rate_rps)
            for s in states
        ]
    )
    return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], np.asarray(wrap_pi(a[:, 4])), a[:, 5], a[:, 6])


def los_residual_rad(track: Track, radar: FloatArray, phantom: Track) -> FloatArray:
    """Angle between radar->UAV and radar->phantom per sample, rad."""
    r = np.asarray(radar, dtype=float)
    a = np.stack([track.north_m - r[0], track.east_m - r[1], track.up_m - r[2]], axis=1)
    b = np.stack([phantom.north_m - r[0], phantom.east_m - r[1], phantom.up_m - r[2]], axis=1)
    cr = np.linalg.norm(np.cross(a, b), axis=1)
    dt = np.sum(a * b, axis=1)
    return np.arctan2(cr, dt)
