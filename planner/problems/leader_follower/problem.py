"""Leader-follower formations with control-graph assignment and reassignment (seed 004):
the planning mode and the controller of a mission.

The package: :mod:`~planner.problems.leader_follower.graphs` (control graphs),
:mod:`~planner.problems.leader_follower.controller` (follower laws, per-step controller),
:mod:`~planner.problems.leader_follower.closed_loop` (the kinematic closed loop) and this
module.

**Planning mode** (:class:`LeaderFollowerPlanner`, shape (c) of the engine's contract,
:class:`planner.engine.problem.ClosedLoopPlanner`; registered in
:mod:`planner.engine.registry`): the virtual leader is planned with the recursive-feasibility
engine (rigid virtual structure over the same slots), then the controller is run in closed
loop on a kinematic model of every vehicle (airspeed and turn rate ramp linearly from one
sample to the next command, i.e. they follow the projected commands exactly; position
integrated with Gauss-Legendre quadrature), with the scheduled link losses of the mission
and reassignment.  The plan's samples are those commands, so every sample is admissible and
the tracks are kinematically consistent (``skyform verify``).  A plan whose vehicles come
closer than ``min_separation_m`` is refused.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track, VehiclePlan, closest_approach
from planner.core.spec import MissionSpec
from planner.engine.problem import ClosedLoopPlanner, InfeasibleStartError, Problem, RunResult
from planner.problems.leader_follower.closed_loop import run_closed_loop
from planner.problems.leader_follower.controller import (
    FlightState,
    LeaderFollowerController,
    VirtualLeader,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def _task_graphs(spec: MissionSpec, ids: list[str]) -> tuple[BoolArray, BoolArray]:
    """Explicit graphs from the mission (``visibility``/``communication``), or all-true."""
    task = spec.task
    n = len(ids)
    idx = {vid: k for k, vid in enumerate(ids)}
    vis = np.ones((n, n), dtype=bool)
    comm = np.ones((n, n), dtype=bool)
    if task.get("visibility"):
        vis[:] = False
        for k_id, seen in task["visibility"].items():
            for i_id in seen:
                vis[idx[k_id], idx[i_id]] = True
    if task.get("communication"):
        comm[:] = False
        for a, b in task["communication"]:
            comm[idx[a], idx[b]] = comm[idx[b], idx[a]] = True
    np.fill_diagonal(vis, False)
    np.fill_diagonal(comm, False)
    return vis, comm


def build_controller(
    spec: MissionSpec, vl: VirtualLeader, slots: FloatArray
) -> LeaderFollowerController:
    """The controller of a ``leader_follower`` mission over the virtual leader ``vl``
    (``slots`` relative to it, mission order)."""
    task = spec.task
    ids = [v.id for v in spec.vehicles]
    vis, comm = _task_graphs(spec, ids)
    sensing = task.get("sensing") or {}
    ctl = LeaderFollowerController(
        [v.envelope for v in spec.vehicles],
        slots,
        [v.initial.up_m for v in spec.vehicles],
        vl,
        vis,
        comm,
        sensor_range_m=sensing.get("range_m"),
        sensor_half_fov_rad=sensing.get("half_fov_rad", math.pi),
        comm_range_m=task.get("comm_range_m"),
    )
    if task.get("leader"):
        ctl.set_root(ids.index(task["leader"]))
    return ctl


class LeaderFollowerPlanner(ClosedLoopPlanner):
    """A ``leader_follower`` mission as shape (c) of the engine's contract
    (:class:`planner.engine.problem.ClosedLoopPlanner`): the reference is the virtual leader, a
    rigid virtual structure over the same slots (:class:`FormationProblem`, voted by the engine);
    the closed loop flies the follower laws along it on the kinematic model, with the mission's
    scheduled link losses and reassignment.

    Why not the agent protocol: a follower's command depends on its leaders' states, not only
    on its own and the shared state.  The guarantee instead: every command is projected into
    its envelope (:func:`planner.tracking.project_setpoint`), positions integrate the commands
    exactly, and a run whose vehicles come closer than ``min_separation_m`` is refused.

    Attributes:
        spec: the mission.
        ids: vehicle ids, mission order.
        shape: the formation's shape as recorded in ``extras['shapes']``.
        setup: the virtual structure's setup (waypoints, slots, wind, dt).
        dt_s: sample period, s.
    """

    def __init__(self, spec: MissionSpec) -> None:
        """Set up the virtual leader of ``spec`` (a ``leader_follower`` mission).

        Args:
            spec: the validated mission.

        Raises:
            InfeasibleStartError: the virtual leader cannot start safely.
        """
        from planner.problems.rigid_formation.setup import setup_from_spec, slots_array

        task = spec.task
        self.spec = spec
        self.ids = [v.id for v in spec.vehicles]
        offsets = task["offsets"]
        mslots = slots_array(self.ids, offsets)
        self.shape: dict[str, Any] = {
            "from_waypoint": 0,
            "offsets": {k: dict(offsets[k]) for k in self.ids},
        }
        vs_task = {**task, "type": "leader_follower"}
        self.setup = setup_from_spec(
            replace(spec, task=vs_task), mslots[None], [0], [0], [self.shape], False, 0.0
        )
        self.dt_s = self.setup.dt

    def reference(self) -> Problem[Any]:
        """The virtual leader's problem (a fresh :class:`FormationProblem`)."""
        from planner.problems.rigid_formation.problem import FormationProblem

        return FormationProblem(self.setup)

    def to_plan(self, result: RunResult[Any], planning: dict[str, Any]) -> Plan:
        """Fly the laws along the virtual leader of ``result``; the plan of their commands.

        Args:
            result: the finished run of :meth:`reference`.
            planning: the engine's statistics of that run (``mode``, ``cpu_s``).

        Raises:
            InfeasibleStartError: vehicles closer than ``min_separation_m`` anywhere in the
                closed-loop run (named with the time).
        """
        import time

        spec, ids, setup = self.spec, self.ids, self.setup
        task = spec.task
        states = result.shared
        t_vl = float(planning["cpu_s"])
        vl = VirtualLeader(
            np.array([s.t for s in states]),
            np.array([s.north for s in states]),
            np.array([s.east for s in states]),
            np.array([s.psi for s in states]),
            np.array([s.v for s in states]),
            np.array([s.u for s in states]),
            setup.wind,
        )
        slots = setup.phases[0]  # relative to the structure centre (the virtual leader)
        ctl = build_controller(spec, vl, slots)
        initial = [
            FlightState(
                0.0,
                v.initial.north_m,
                v.initial.east_m,
                v.initial.up_m,
                v.initial.heading_rad,
                v.initial.airspeed_mps,
                0.0,
            )
            for v in spec.vehicles
        ]
        losses = [(float(x["at_s"]), ids.index(x["vehicle"])) for x in task.get("losses") or []]
        t1 = time.process_time()
        duration = float(vl.t_s[-1])
        log = run_closed_loop(ctl, initial, setup.dt, duration, losses)
        t_cl = time.process_time() - t1
        ap = closest_approach(log.t, log.north, log.east, log.up)
        sep = (ap.distance_m, *ap.between, ap.t_s)
        need = float(task.get("min_separation_m", 0.0))
        if sep[0] < need:
            raise InfeasibleStartError(
                f"vehicles {ids[sep[1]]!r} and {ids[sep[2]]!r} come within {sep[0]:.1f} m of "
                f"each other at t = {sep[3]:.1f} s (min_separation_m {need:g})"
            )
        vehicles = []
        for k, v in enumerate(spec.vehicles):
            tr = Track(
                t_s=log.t,
                north_m=log.north[:, k],
                east_m=log.east[:, k],
                up_m=log.up[:, k],
                heading_rad=wrap_pi(log.heading[:, k]),
                airspeed_mps=log.v[:, k],
                turn_rate_rps=log.w[:, k],
            )
            vehicles.append(VehiclePlan(v.id, v.sysid, v.airframe, v.envelope, tr))
        steps = len(log.t) - 1
        cpu = t_vl + t_cl
        stats = {
            "mode": planning["mode"],
            "steps": steps,
            "fallback_steps": result.fallback_steps,
            "waypoints_reached": int(states[-1].wp),
            "completed": bool(states[-1].wp >= len(setup.waypoints)),
            "cpu_s": cpu,
            "cpu_virtual_leader_s": t_vl,
            "cpu_closed_loop_s": t_cl,
            "cpu_per_step_s": cpu / max(steps, 1),
            "real_time_factor": steps * setup.dt / cpu if cpu > 0 else float("inf"),
            **result.traffic.per_step(),
        }
        cx, cy = setup.centre
        extras: dict[str, Any] = {
            "shapes": [self.shape],
            "leader_follower": {
                "virtual_leader": {
                    "t_s": vl.t_s.tolist(),
                    "north_m": vl.north_m.tolist(),
                    "east_m": vl.east_m.tolist(),
                    "heading_rad": vl.heading_rad.tolist(),
                    "airspeed_mps": vl.airspeed_mps.tolist(),
                    "turn_rate_rps": vl.turn_rate_rps.tolist(),
                },
                "structure_centre": {"forward_m": cx, "right_m": cy},
                "waypoints": [
                    {"north_m": float(a), "east_m": float(b)} for a, b in setup.waypoints
                ],
                "losses": [{"vehicle": ids[k], "at_s": t} for t, k in losses],
                "graphs": [{"t_s": t, **g.to_dict(ids)} for t, g in log.graphs],
                "min_separation": {
                    "distance_m": sep[0],
                    "between": [ids[sep[1]], ids[sep[2]]] if sep[1] >= 0 else [],
                    "t_s": sep[3],
                    "required_m": need,
                },
            },
            "planning": stats,
        }
        return Plan(spec.name, dict(spec.origin), setup.dt, vehicles, extras)


def build_leader_follower(spec: MissionSpec) -> LeaderFollowerPlanner:
    """Builder for :data:`planner.engine.registry.BUILDERS` (``type: leader_follower``).

    Args:
        spec: the validated mission.
    """
    return LeaderFollowerPlanner(spec)


def controller_from_plan(plan: Plan, spec: MissionSpec) -> LeaderFollowerController:
    """A fresh controller for closed-loop flight of a planned ``leader_follower`` mission
    (virtual leader and slots from the plan's extras, graphs and gains from the mission)."""
    lf = plan.extras["leader_follower"]
    r = lf["virtual_leader"]
    wind = plan.extras.get("wind") or {}
    vl = VirtualLeader(
        np.asarray(r["t_s"], float),
        np.asarray(r["north_m"], float),
        np.asarray(r["east_m"], float),
        np.asarray(r["heading_rad"], float),
        np.asarray(r["airspeed_mps"], float),
        np.asarray(r["turn_rate_rps"], float),
        (float(wind.get("north_mps", 0.0)), float(wind.get("east_mps", 0.0))),
    )
    c = lf["structure_centre"]
    offsets = spec.task["offsets"]
    slots = np.array(
        [
            [offsets[v.id]["forward_m"] - c["forward_m"], offsets[v.id]["right_m"] - c["right_m"]]
            for v in spec.vehicles
        ]
    )
    return build_controller(spec, vl, slots)
