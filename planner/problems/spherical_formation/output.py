"""The spherical formation's plan: every vehicle's 3-D track and the ``spherical`` extras
(geometry, graph, delays, closest approach, climb rates, formation errors), ``traffic``,
``wind`` and ``planning``; the formation metrics over time."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, VehiclePlan, closest_approach
from planner.engine.problem import InfeasibleStartError
from planner.problems.spherical_formation.setup import LEADER, SphereSetup

if TYPE_CHECKING:
    from planner.engine.problem import RunResult
    from planner.problems.spherical_formation.problem import (
        SphereAgent,
        SphericalFormationProblem,
    )
    from planner.problems.spherical_formation.setup import LeaderState

FloatArray = NDArray[np.float64]


def sphere_plan(
    problem: SphericalFormationProblem,
    agents: list[SphereAgent],
    result: RunResult[LeaderState],
    planning: dict[str, Any] | None = None,
) -> Plan:
    """The plan of a finished run (raises :class:`InfeasibleStartError` when two vehicles come
    closer than the mission's ``min_separation_m``, between samples too).

    Args:
        problem: the spherical formation problem that was run.
        agents: its agents (mission order) as the run left them.
        result: its run (choices, traffic).
        planning: extra planning statistics (CPU time, ...), or None.
    """
    s = problem.setup
    vplans = [
        VehiclePlan(a.vehicle.id, a.vehicle.sysid, a.vehicle.airframe, a.env, a.track())
        for a in agents
    ]
    ids = [v.id for v in s.vehicles]
    name = [LEADER, *ids]
    met = formation_metrics(s, agents)
    tr = [v.track for v in vplans]
    ap = closest_approach(
        tr[0].t_s,
        np.stack([x.north_m for x in tr], 1),
        np.stack([x.east_m for x in tr], 1),
        np.stack([x.up_m for x in tr], 1),
    )
    if ap.lower_bound_m < s.min_separation:
        a, b = ap.bound_between
        raise InfeasibleStartError(
            f"vehicles {ids[a]!r} and {ids[b]!r} come within {ap.lower_bound_m:.1f} m of "
            f"each other (min_separation_m {s.min_separation:g}; closest sampled pair "
            f"{ids[ap.between[0]]!r}/{ids[ap.between[1]]!r}: {ap.distance_m:.1f} m at "
            f"t = {ap.t_s:.1f} s): space the orbits further apart in altitude or phase"
        )
    climb = {a.vehicle.id: a.array()[:, 7].tolist() for a in agents}
    extras: dict[str, Any] = {
        "spherical": {
            "centre": {"north_m": s.centre[0], "east_m": s.centre[1], "up_m": s.centre[2]},
            "radius_m": s.radius,
            "orbits": {
                ids[i]: {
                    "polar_rad": float(s.polar[i]),
                    "radius_m": float(s.orbit_radius[i]),
                    "up_m": float(s.orbit_up[i]),
                    "phase_rad": float(s.pattern[i]),
                }
                for i in range(len(ids))
            },
            "leader": {"phase_rad": s.leader_phase, "rate_rps": s.leader_rate},
            "edges": [[name[a + 1], name[b + 1]] for a, b in s.edges],
            "delay": {
                "min_s": s.delay.min_s,
                "max_s": s.delay.max_s,
                "period_s": s.delay.period_s,
                "seed": s.delay.seed,
                "max_age_s": problem.network.max_age_steps * s.dt,
            },
            "controller": s.controller,
            "min_separation": {
                "distance_m": ap.distance_m,
                "between": [ids[k] for k in ap.between] if ap.between[0] >= 0 else [],
                "t_s": ap.t_s,
                "lower_bound_m": ap.lower_bound_m,
                "required_m": s.min_separation,
            },
            "climb_rate_mps": climb,
            "option_counts": {
                a.vehicle.id: dict(
                    zip(("guidance", "speed_held", "backup"), a.option_counts, strict=True)
                )
                for a in agents
            },
            **met,
        },
        "traffic": {
            "steps": result.traffic.steps,
            "network_messages": problem.network.messages,
            "network_bytes": problem.network.bytes,
            "network_messages_per_step": problem.network.messages / max(len(result.choices), 1),
        },
    }
    wind = s.wind.plan_extras()
    if wind is not None:
        extras["wind"] = wind
    if planning:
        extras["planning"] = dict(planning)
    return Plan(s.name, dict(s.origin), s.dt, vplans, extras)


def formation_metrics(setup: SphereSetup, agents: Sequence[SphereAgent]) -> dict[str, Any]:
    """Errors over time: ``formation_error_rad`` (largest |relative phase error| over all
    vehicle pairs), ``leader_error_rad`` (largest |theta_i - psi*_i - psi_0|), ``sphere_error``
    (largest |lambda_i| = |1 - |p_i - C| / rho|, seed eq. 1), ``orbit_error_m`` (largest
    horizontal distance to the orbit circle) and ``altitude_error_m``; each as a 1 Hz series
    and summary figures (final = the largest over the last 20 % of the plan)."""
    arrs = [a.array() for a in agents]
    t = arrs[0][:, 0]
    theta = np.stack([x[:, 8] for x in arrs])
    star = setup.pattern[:, None]
    rel = theta - star
    n = len(agents)
    form = np.zeros(t.size)
    for i in range(n):
        for j in range(i + 1, n):
            d = wrap_pi(rel[i] - rel[j])
            form = np.maximum(form, np.abs(d))
    psi0 = setup.leader_phase + setup.leader_rate * t
    lead = np.max(np.abs(wrap_pi(rel - psi0[None])), axis=0)
    cn, ce, cu = setup.centre
    pn = np.stack([x[:, 1] for x in arrs]) - cn
    pe = np.stack([x[:, 2] for x in arrs]) - ce
    pu = np.stack([x[:, 3] for x in arrs])
    lam = np.max(np.abs(1.0 - np.sqrt(pn**2 + pe**2 + (pu - cu) ** 2) / setup.radius), axis=0)
    orb = np.max(np.abs(np.hypot(pn, pe) - setup.orbit_radius[:, None]), axis=0)
    alt = np.max(np.abs(pu - setup.orbit_up[:, None]), axis=0)
    step = max(1, round(1.0 / setup.dt))
    tail = slice(int(0.8 * t.size), None)

    def summary(x: FloatArray) -> dict[str, float]:
        return {"initial": float(x[0]), "max": float(np.max(x)), "final": float(np.max(x[tail]))}

    return {
        "errors": {
            "t_s": t[::step].tolist(),
            "formation_error_rad": form[::step].tolist(),
            "leader_error_rad": lead[::step].tolist(),
            "sphere_error": lam[::step].tolist(),
            "orbit_error_m": orb[::step].tolist(),
            "altitude_error_m": alt[::step].tolist(),
        },
        "summary": {
            "formation_error_rad": summary(form),
            "leader_error_rad": summary(lead),
            "sphere_error": summary(lam),
            "orbit_error_m": summary(orb),
            "altitude_error_m": summary(alt),
        },
    }
