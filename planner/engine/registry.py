"""Dispatch: MissionSpec -> Problem -> :class:`planner.core.plan.Plan`, for any registered mission
type.

A mission type registers either a builder ``MissionSpec -> Problem`` in :data:`BUILDERS` (the
problem implements :meth:`planner.engine.problem.Problem.to_plan`), or a whole planner
``(MissionSpec, distributed: bool) -> Plan`` in :data:`PLANNERS` (checked first).
:func:`plan_mission` runs the distributed engine (one agent per vehicle, messages through a
transport) by default, or the vectorised centralised one (identical result, tested), and
records the planning statistics (steps, CPU time, real-time factor, messages and bytes per
step) in ``extras['planning']``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import Problem
from planner.engine.transport import InProcessTransport
from planner.problems.circular_formation.problem import build_circular_formation
from planner.problems.constraint_corridor.problem import build_constraint_corridor
from planner.problems.leader_follower.problem import plan_leader_follower
from planner.problems.radar_deception.problem import build_radar_deception
from planner.problems.reconfiguration.problem import build_reconfiguration
from planner.problems.rigid_formation.problem import build_rigid_formation
from planner.problems.spherical_formation.problem import build_spherical_formation

#: mission ``type`` -> builder (MissionSpec -> Problem). Other problem modules add one line.
BUILDERS: dict[str, Callable[[MissionSpec], Problem[Any]]] = {
    "rigid_formation": build_rigid_formation,
    "reconfiguration": build_reconfiguration,
    "radar_deception": build_radar_deception,
    "constraint_corridor": build_constraint_corridor,
    "circular_formation": build_circular_formation,
    "spherical_formation": build_spherical_formation,
}


#: mission ``type`` -> planner (MissionSpec, distributed) -> Plan, for problems that package
#: their own plans.
PLANNERS: dict[str, Callable[[MissionSpec, bool], Plan]] = {
    "leader_follower": plan_leader_follower,
}


def known_types() -> list[str]:
    """Mission types that can be planned."""
    return sorted(set(BUILDERS) | set(PLANNERS))


def build_problem(spec: MissionSpec) -> Problem[Any]:
    """The problem for ``spec`` (KeyError naming the known types for an unknown one)."""
    kind = spec.task.get("type", "")
    try:
        builder = BUILDERS[kind]
    except KeyError:
        known = ", ".join(known_types())
        raise KeyError(f"no planner for mission type {kind!r} (known: {known})") from None
    return builder(spec)


def plan_problem(problem: Problem[Any], distributed: bool = True) -> Plan:
    """Run ``problem`` to completion and build its plan (with ``extras['planning']``)."""
    t0 = time.process_time()
    if distributed:
        result = run(problem, InProcessTransport())
    else:
        result = run_centralised(problem)
    cpu = time.process_time() - t0
    steps = len(result.choices)
    sim_t = steps * problem.dt_s
    planning = {
        "mode": "distributed" if distributed else "centralised",
        "cpu_s": cpu,
        "cpu_per_step_s": cpu / max(steps, 1),
        "real_time_factor": sim_t / cpu if cpu > 0 else float("inf"),
    }
    return problem.to_plan(result, planning)


def plan_mission(spec: MissionSpec, distributed: bool = True) -> Plan:
    """Build, run and package the plan of a validated mission."""
    planner = PLANNERS.get(spec.task.get("type", ""))
    if planner is not None:
        plan = planner(spec, distributed)
    else:
        plan = plan_problem(build_problem(spec), distributed)
    if spec.wind is not None and "wind" not in plan.extras:
        # positions are over the ground, heading and airspeed air-relative: `skyform verify`
        # needs the steady wind to check one against the other
        plan.extras["wind"] = {"north_mps": spec.wind.north_mps, "east_mps": spec.wind.east_mps}
    return plan


def measure_steps(problem: Problem[Any], steps: int, distributed: bool = False) -> dict[str, float]:
    """Run up to ``steps`` planning steps and return CPU per step (s), steps run, simulated
    time per CPU second (real-time factor), and traffic per step (distributed mode only)."""
    t0 = time.process_time()
    if distributed:
        result = run(problem, InProcessTransport(), max_steps=steps)
    else:
        result = run_centralised(problem, max_steps=steps)
    cpu = time.process_time() - t0
    n = len(result.choices)
    out = {
        "steps": float(n),
        "cpu_s": cpu,
        "cpu_per_step_s": cpu / max(n, 1),
        "real_time_factor": n * problem.dt_s / cpu if cpu > 0 else float("inf"),
        "fallback_steps": float(result.fallback_steps),
    }
    out.update(result.traffic.per_step() if distributed else {})
    return out
