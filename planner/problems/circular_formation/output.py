"""The circular formation's plan: ground tracks (frame motion + centre) and the ``circular``
extras (orbits, holding circles, joins, the closest approach), and the slot phase error of a
circular plan."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track

if TYPE_CHECKING:
    from planner.engine.problem import RunResult
    from planner.problems.circular_formation.problem import (
        CircularAgent,
        CircularFormationProblem,
        OrbitClock,
    )

FloatArray = NDArray[np.float64]


def circular_plan(
    problem: CircularFormationProblem,
    agents: list[CircularAgent],
    result: RunResult[OrbitClock],
    planning: dict[str, Any] | None = None,
) -> Plan:
    """The plan of a finished run: air heading, airspeed and turn rate of every vehicle over its
    ground track, and the extras ``circular``, ``planning`` and (when not calm) ``wind``.

    Args:
        problem: the circular formation problem that was run.
        agents: its agents (mission order) as the run left them.
        result: its run (traffic).
        planning: extra planning statistics (CPU time, ...), or None.
    """
    su = problem.setup
    ns = agents[0].count
    t = np.arange(ns) * problem.dt_s
    cz = problem.centre_z[:ns]
    vehicles = []
    for a in agents:
        i = a.index
        g = cz + a.z[:ns]
        tr = Track(
            t_s=t,
            north_m=g.real.copy(),
            east_m=g.imag.copy(),
            up_m=np.full(ns, float(su.up_m[i])),
            heading_rad=np.asarray(wrap_pi(a.psi[:ns])),
            airspeed_mps=a.v[:ns].copy(),
            turn_rate_rps=a.w[:ns].copy(),
        )
        vehicles.append(su.vehicle_plan(i, tr))
    zs = np.stack([a.z[:ns] for a in agents])
    if problem.n > 1:
        ii, jj = np.triu_indices(problem.n, 1)
        dmin = float(np.min(np.abs(zs[ii] - zs[jj])))
    else:
        dmin = math.inf
    joined = [a.join_end is not None and a.join_end <= t[-1] + 1e-9 for a in agents]
    stats: dict[str, Any] = dict(result.traffic.per_step())
    stats.update(
        steps=ns - 1,
        fallback_steps=0,
        candidates=1,
        completed=bool(all(joined)),
        vehicles_joined=int(sum(joined)),
        join_attempts=int(sum(a.attempts for a in agents)),
        contract_updates=int(sum(a.updates for a in agents)),
        transits=int(sum(a.transits for a in agents)),
    )
    stats.update(planning or {})
    circular = {
        "type": "circular_formation",
        "min_separation_m": problem.d_sep,
        "min_distance_m": dmin,
        "holding": {"radius_m": problem.holding_radius, "airspeed_mps": problem.holding_speed},
        "centre": {"north_m": cz.real.tolist(), "east_m": cz.imag.tolist()},
        "orbits": [
            {
                "radius_m": o.radius,
                "speed_mps": o.speed,
                "rate_rps": o.rate,
                "direction": o.direction,
                "phase0_rad": o.phase0,
                "members": {su.ids[i]: off for i, off in zip(o.members, o.offsets, strict=True)},
            }
            for o in su.orbits
        ],
        "vehicles": {
            su.ids[a.index]: {
                "orbit": problem.orbit_of[a.index],
                "join_start_t_s": a.join_start,
                "joined_t_s": a.join_end if joined[k] else None,
                "holding_centre_north_m": problem.initial_contracts[a.index].term.c.real,
                "holding_centre_east_m": problem.initial_contracts[a.index].term.c.imag,
            }
            for k, a in enumerate(agents)
        },
    }
    extras: dict[str, Any] = {"circular": circular, "planning": stats}
    wind = su.wind.plan_extras()
    if wind is not None:
        extras["wind"] = wind
    return Plan(su.name, dict(su.origin), su.dt, vehicles, extras)


def slot_phase_error(plan: Plan) -> dict[str, FloatArray]:
    """Per vehicle: wrapped bearing error (rad) of its ground position from its slot's bearing
    about the centre, from a circular plan's extras."""
    circ = plan.extras["circular"]
    cz = np.asarray(circ["centre"]["north_m"]) + 1j * np.asarray(circ["centre"]["east_m"])
    out = {}
    for o in circ["orbits"]:
        for vid, off in o["members"].items():
            v = next(x for x in plan.vehicles if x.id == vid)
            tr = v.track
            z = tr.north_m + 1j * tr.east_m - cz[: len(tr)]
            want = o["phase0_rad"] + off + o["rate_rps"] * tr.t_s
            out[vid] = np.asarray(wrap_pi(np.angle(z) - want))
    return out
