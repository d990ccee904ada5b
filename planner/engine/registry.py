"""Dispatch: MissionSpec -> problem -> :class:`planner.core.plan.Plan`, for any registered mission
type.

Every mission type registers **one line** in :data:`BUILDERS`: a builder ``MissionSpec ->
Problem | ClosedLoopPlanner`` (the two shapes of :mod:`planner.engine.problem`'s contract).
:func:`plan_problem` runs a :class:`~planner.engine.problem.Problem` (or a closed-loop planner's
reference problem) through the distributed engine (one agent per vehicle, messages through a
transport) by default, or the vectorised centralised one (identical result, tested), records the
planning statistics (steps, CPU time, real-time factor, messages and bytes per step) in
``extras['planning']`` and lets the problem (or the planner's closed loop) build the plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import ClosedLoopPlanner, Problem
from planner.engine.transport import InProcessTransport
from planner.problems.circular_formation.problem import build_circular_formation
from planner.problems.constraint_corridor.problem import build_constraint_corridor
from planner.problems.leader_follower.problem import build_leader_follower
from planner.problems.radar_deception.problem import build_radar_deception
from planner.problems.reconfiguration.problem import build_reconfiguration
from planner.problems.rigid_formation.problem import build_rigid_formation
from planner.problems.spherical_formation.problem import build_spherical_formation

#: What a builder returns: a problem the engine votes on (shapes a and b of the contract), or a
#: closed-loop planner over a reference problem (shape c).
Planned = Problem[Any] | ClosedLoopPlanner

#: mission ``type`` -> builder (MissionSpec -> Problem or ClosedLoopPlanner); one line per type.
BUILDERS: dict[str, Callable[[MissionSpec], Planned]] = {
    "rigid_formation": build_rigid_formation,  # (a) vote
    "reconfiguration": build_reconfiguration,  # (a) vote
    "radar_deception": build_radar_deception,  # (a) vote
    "constraint_corridor": build_constraint_corridor,  # (a) vote
    "circular_formation": build_circular_formation,  # (b) one candidate
    "spherical_formation": build_spherical_formation,  # (b) one candidate
    "leader_follower": build_leader_follower,  # (c) closed loop over a rigid reference
}


def known_types() -> list[str]:
    """Mission types that can be planned."""
    return sorted(BUILDERS)


def build_problem(spec: MissionSpec) -> Planned:
    """The problem for ``spec`` (KeyError naming the known types for an unknown one)."""
    kind = spec.task.get("type", "")
    try:
        builder = BUILDERS[kind]
    except KeyError:
        known = ", ".join(known_types())
        raise KeyError(f"no planner for mission type {kind!r} (known: {known})") from None
    return builder(spec)


def plan_problem(problem: Planned, distributed: bool = True) -> Plan:
    """Run ``problem`` to completion and build its plan (with ``extras['planning']``).

    Args:
        problem: a :class:`Problem`, or a :class:`ClosedLoopPlanner` whose reference problem is
            run and handed to its closed loop.
        distributed: the distributed engine (one agent per vehicle, messages counted) if True,
            else the centralised one (identical result).
    """
    t0 = time.process_time()
    reference = problem.reference() if isinstance(problem, ClosedLoopPlanner) else problem
    if distributed:
        result = run(reference, InProcessTransport())
    else:
        result = run_centralised(reference)
    cpu = time.process_time() - t0
    steps = len(result.choices)
    sim_t = steps * reference.dt_s
    planning = {
        "mode": "distributed" if distributed else "centralised",
        "cpu_s": cpu,
        "cpu_per_step_s": cpu / max(steps, 1),
        "real_time_factor": sim_t / cpu if cpu > 0 else float("inf"),
    }
    return problem.to_plan(result, planning)


def plan_mission(spec: MissionSpec, distributed: bool = True) -> Plan:
    """Build, run and package the plan of a validated mission."""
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
