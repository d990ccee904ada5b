"""Plan output of the formation problems: tracks, the vertical channel and the plan's extras.

:func:`formation_plan` turns a finished run into a :class:`~planner.core.plan.Plan`: each
member's recorded samples (the values its agent checked) become its track, the formation's
altitude changes are added by the vertical channel (:func:`climb_offsets`), and the extras say
what was planned (waypoints, shapes, phases, the structure's reference, planning statistics).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import admissibility_3d
from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track
from planner.core.vertical import altitude_profile, vertical_limits
from planner.core.virtual_structure import VSState
from planner.engine.problem import InfeasibleStartError, RunResult
from planner.problems.rigid_formation.setup import FormationSetup

if TYPE_CHECKING:
    from planner.problems.rigid_formation.problem import FormationProblem

FloatArray = NDArray[np.float64]


class AltitudeProfileError(InfeasibleStartError):
    """No altitude profile reaches the waypoints' altitudes inside every member's envelope:
    the mission cannot be planned as given (the CLI reports it as bad input, exit 2)."""


def formation_plan(
    problem: FormationProblem,
    result: RunResult[VSState],
    planning: dict[str, Any] | None = None,
) -> Plan:
    """The plan of a finished formation run: every member's recorded samples (the values its
    agent checked), the formation's climb, and the extras.

    Args:
        problem: the problem that was run.
        result: the engine's result (shared states, agents).
        planning: planning statistics to add to ``extras['planning']``.
    """
    su = problem.setup
    agents = result.agents
    table = problem.member_table(agents)
    states = result.shared
    ns = len(states)
    if int(table.count[0]) == ns - 1:
        # the final sample starts the backup from the final state (verified at the last step)
        problem.commit_all(agents, states[-1], problem.kernel.backup(states[-1]))
    t = np.array([s.t for s in states])
    pn = np.array([s.north for s in states])[:, None]
    pe = np.array([s.east for s in states])[:, None]
    psi = np.array([s.psi for s in states])[:, None]
    cf, sf = np.cos(psi), np.sin(psi)
    lg = {k: v[:ns] for k, v in table.log.items()}
    north = pn + lg["a"] * cf - lg["b"] * sf
    east = pe + lg["a"] * sf + lg["b"] * cf
    heading = wrap_pi(psi + np.arctan2(lg["y"], lg["x"]))
    dz = climb_offsets(su, t, np.array([s.wp for s in states]), lg["v"], lg["w"])
    vehicles = []
    for i in range(len(su.ids)):
        tr = Track(
            t_s=t,
            north_m=north[:, i],
            east_m=east[:, i],
            up_m=float(su.up_m[i]) + dz,
            heading_rad=heading[:, i],
            airspeed_mps=lg["v"][:, i],
            turn_rate_rps=lg["w"][:, i],
        )
        vehicles.append(su.vehicle_plan(i, tr))
    extras = formation_extras(problem, result, states, planning or {})
    return Plan(su.name, dict(su.origin), su.dt, vehicles, extras)


def climb_offsets(
    su: FormationSetup, t: FloatArray, wp: NDArray[np.int64], v: FloatArray, w: FloatArray
) -> FloatArray:
    """The formation's altitude change at each sample, m (zeros for a level mission).

    Args:
        su: the formation's setup (envelopes, waypoint altitudes, vehicles' ``up_m``).
        t: sample times, s; wp: waypoint flown to at each sample.
        v, w: (samples, members) airspeed (m/s) and turn rate (rad/s) of the planar plan.

    The vertical channel of :mod:`planner.core.vertical`: the leg to waypoint k flies to its
    ``up_m``.  The planar plan does not change; every member's samples are re-checked in 3-D
    (turn plus pull-up load factor, flight-path angle) and the climb is made gentler until
    they pass.

    Raises:
        ValueError: no climb profile passes (a member sits at its stall-in-turn floor), or
            the plan ends before the last altitude is reached.
    """
    z0 = float(np.mean(su.up_m))
    if np.all(np.isnan(su.waypoint_up)):
        return np.zeros_like(t)
    tgt_wp = np.empty(len(su.waypoints))
    cur = z0
    for k, up in enumerate(su.waypoint_up):
        cur = cur if math.isnan(up) else float(up)
        tgt_wp[k] = cur
    target = tgt_wp[np.minimum(wp, len(su.waypoints) - 1)]
    fraction = 0.7
    for _ in range(5):
        c_max, a_max = vertical_limits(su.envelopes, fraction)
        z, c = altitude_profile(t, target, z0, c_max, a_max)
        ok = all(
            bool(admissibility_3d(env, t, v[:, i], w[:, i], c).ok.all())
            for i, env in enumerate(su.envelopes)
        )
        if ok:
            break
        fraction *= 0.5
    else:
        raise AltitudeProfileError(
            "no altitude profile keeps every member inside its envelope in 3-D (the planar "
            "plan leaves no stall margin for a pull-up)"
        )
    if abs(z[-1] - tgt_wp[-1]) > 0.5:
        raise AltitudeProfileError(
            f"the plan ends {abs(z[-1] - tgt_wp[-1]):.0f} m short of the last altitude "
            f"({tgt_wp[-1]:g} m): the legs are too short for the climb at "
            f"{c_max:.2g} m/s; add a waypoint or a longer leg"
        )
    return z - z0


def formation_extras(
    problem: FormationProblem,
    result: RunResult[VSState],
    states: list[VSState],
    planning: dict[str, Any],
) -> dict[str, Any]:
    """The plan's extras: ``offsets``, ``formation`` (waypoints, shapes, phases, the structure's
    reference, offsets per waypoint) and ``planning`` (statistics of the run, plus
    ``planning``).

    Args:
        problem: the problem that was run; result: its result; states: its shared states.
        planning: statistics to merge into ``planning``.
    """
    su = problem.setup
    offsets_by_wp = []
    for w in range(len(su.waypoints)):
        f = problem.target_phase(w)
        offsets_by_wp.append(
            {
                vid: {
                    "forward_m": float(su.phases[f, i, 0] + su.centre[0]),
                    "right_m": float(su.phases[f, i, 1] + su.centre[1]),
                }
                for i, vid in enumerate(su.ids)
            }
        )
    u = [s.u for s in states]
    stats = dict(result.traffic.per_step())
    stats.update(
        steps=len(states) - 1,
        fallback_steps=result.fallback_steps,
        candidates=len(problem.candidates(states[0])),
        turn_rate_rate_step_rps2=problem.delta,
        turn_rate_rate_max_rps2=problem.beta,
        formation_turn_rate_limit_rps=problem.u_lim / 0.85,
        max_abs_structure_turn_rate_rps=float(np.max(np.abs(u))),
        waypoints_reached=int(states[-1].wp),
        completed=bool(states[-1].wp >= len(su.waypoints)),
    )
    stats.update(planning)
    guide = [problem.guide_point(s) for s in states]
    ref = {
        "t_s": [s.t for s in states],
        "guide_north_m": [g[0] for g in guide],
        "guide_east_m": [g[1] for g in guide],
        "north_m": [s.north for s in states],
        "east_m": [s.east for s in states],
        "heading_rad": [s.psi for s in states],
        "airspeed_mps": [s.v for s in states],
        "turn_rate_rps": u,
    }
    formation: dict[str, Any] = {
        "type": su.mission_type,
        "waypoints": [{"north_m": float(a), "east_m": float(b)} for a, b in su.waypoints],
        "acceptance_radius_m": su.acceptance_radius,
        "cruise_mps": su.cruise,
        "min_separation_m": su.min_separation,
        "shapes": list(su.shapes),
        "phases": [
            {
                vid: {
                    "forward_m": float(p[i, 0] + su.centre[0]),
                    "right_m": float(p[i, 1] + su.centre[1]),
                }
                for i, vid in enumerate(su.ids)
            }
            for p in su.phases
        ],
        "structure_centre": {"forward_m": su.centre[0], "right_m": su.centre[1]},
        "reference": ref,
    }
    if su.reconfigurable:
        formation["reference"]["progress"] = [s.s for s in states]
        formation["reference"]["phase"] = [s.phase for s in states]
    formation["offsets_by_waypoint"] = offsets_by_wp
    return {"offsets": list(su.shapes), "formation": formation, "planning": stats}
