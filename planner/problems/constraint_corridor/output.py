"""The corridor plan: every member's track from the recorded (s, V) samples and the plan's
``corridor`` extras (paths, corners, bounds, the reference and its slacks)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track
from planner.problems.constraint_corridor.bounds import interp_knots
from planner.problems.constraint_corridor.timing import TimingState

if TYPE_CHECKING:
    from planner.engine.problem import RunResult
    from planner.problems.constraint_corridor.problem import CorridorProblem


def corridor_plan(
    problem: CorridorProblem,
    result: RunResult[TimingState],
    planning: dict[str, Any] | None = None,
) -> Plan:
    """The plan of a finished run: the final sample is the start of the backup from the final
    state (verified at the last step); ``planning`` adds to the plan's planning statistics.

    Args:
        problem: the corridor problem that was run.
        result: its run (shared states, agents, traffic).
        planning: extra planning statistics (CPU time, ...), or None.
    """
    su = problem.setup
    table = problem.table(result.agents)
    states = result.shared
    for a in result.agents:  # final sample: the backup from the last state
        if len(table.log_s[a.index]) == len(states) - 1:
            a.commit(states[-1], np.array([problem.kernel.backup_a(states[-1].s, states[-1].v)]))
    t = np.array([x.t for x in states])
    s = np.array(table.log_s[0])
    v = np.array(table.log_v[0])
    geo = problem.samples(s, v)
    vehicles = []
    for i in range(len(su.ids)):
        tr = Track(
            t_s=t,
            north_m=geo["n"][i],
            east_m=geo["e"][i],
            up_m=np.full(t.size, float(su.up_m[i])),
            heading_rad=wrap_pi(geo["phi"][i]),
            airspeed_mps=geo["v"][i],
            turn_rate_rps=geo["w"][i],
        )
        vehicles.append(su.vehicle_plan(i, tr))
    dist = {
        vid: p.distance_to_polyline(geo["n"][i], geo["e"][i]).tolist()
        for i, (vid, p) in enumerate(zip(su.ids, su.paths, strict=True))
    }
    spacing = []
    for sp in su.spacing:
        d = np.hypot(geo["n"][sp.i] - geo["n"][sp.j], geo["e"][sp.i] - geo["e"][sp.j])
        spacing.append(
            {
                "between": [su.ids[sp.i], su.ids[sp.j]],
                "distance_m": d.tolist(),
                "min_m": interp_knots(s, sp.s_m, sp.min_m).tolist(),
                "max_m": interp_knots(s, sp.s_m, sp.max_m).tolist(),
            }
        )
    bands = [problem.band(x) for x in s]
    stats: dict[str, Any] = dict(result.traffic.per_step())
    stats.update(
        steps=len(states) - 1,
        fallback_steps=result.fallback_steps,
        candidates=int(problem.grid_a.size + 2),
        timing_accel_limit_mps2=problem.a_lim,
        path_length_m=su.sync.end,
        completed=bool(states[-1].s >= su.sync.end),
    )
    stats.update(planning or {})
    corridor = {
        "type": "constraint_corridor",
        "paths": {
            vid: [{"north_m": float(a), "east_m": float(b)} for a, b in p.pts]
            for vid, p in zip(su.ids, su.paths, strict=True)
        },
        "corners": {
            vid: [
                {
                    "waypoint": c.vertex,
                    "turn_deg": math.degrees(c.turn_rad),
                    "radius_m": c.radius_m,
                    "ramp_m": c.ramp_m,
                }
                for c in p.corners
            ]
            for vid, p in zip(su.ids, su.paths, strict=True)
        },
        "bounds": {
            "corridor": [
                {"s_m": float(a), "half_width_m": float(b)}
                for a, b in zip(su.corridor_s, su.corridor_m, strict=True)
            ],
            "corridor_by_vehicle": {
                vid: [
                    {"s_m": float(a), "half_width_m": float(b)}
                    for a, b in zip(*su.corridor_by_vehicle[i], strict=True)
                ]
                for i, vid in enumerate(su.ids)
            },
            "spacing": [
                {
                    "between": [su.ids[sp.i], su.ids[sp.j]],
                    "knots": [
                        {"s_m": float(a), "min_m": float(b), "max_m": float(c)}
                        for a, b, c in zip(sp.s_m, sp.min_m, sp.max_m, strict=True)
                    ],
                }
                for sp in su.spacing
            ],
        },
        "reference": {
            "t_s": t.tolist(),
            "s_m": s.tolist(),
            "path_speed_mps": v.tolist(),
            "band_low_mps": [b[0] for b in bands],
            "band_high_mps": [b[1] for b in bands],
            "corridor_m": interp_knots(s, su.corridor_s, su.corridor_m).tolist(),
            "distance_to_path_m": dist,
            "spacing": spacing,
        },
    }
    return Plan(
        su.name, dict(su.origin), su.dt, vehicles, {"corridor": corridor, "planning": stats}
    )
