"""Mission task ``leader_follower`` (seed 004): SB/SS followers on a control graph, and the
controller that flies it from telemetry (planner: :mod:`planner.problems.leader_follower`).

In flight (:class:`LeaderFollowerFlight`, :meth:`LeaderFollower.flight_controller`) every tick
the measured states of all vehicles go through
:meth:`planner.problems.leader_follower.controller.LeaderFollowerController.update_graph`
(reassignment when the set of lost vehicles changed or a used edge is no longer visible) and
:meth:`~planner.problems.leader_follower.controller.LeaderFollowerController.step`
(separation-bearing / separation-separation laws projected into each envelope), so a follower
reacts to where its leaders really are, and a lost leader is replaced in flight.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, ClassVar, Literal

from pydantic import Field

from mission.tasks.base import FormationTask, Found, Positive, Slot, StrictModel, check_offsets
from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.tracking import Setpoint as TrackSetpoint


class Sensing(StrictModel):
    """Relative-sensing model of a leader-follower team: who can measure whom."""

    range_m: Positive
    half_fov_deg: Annotated[float, Field(gt=0, le=180)] = 180.0


class LinkLoss(StrictModel):
    """A scheduled link cut (planning and tests): from ``at_s`` on, the vehicle is lost."""

    vehicle: Annotated[str, Field(min_length=1)]
    at_s: Annotated[float, Field(ge=0)]


class LeaderFollower(FormationTask):
    """Leader-follower formation (seed 004): SB/SS followers on a control graph assigned
    from the visibility and communication graphs, reassigned when a vehicle is lost."""

    plan_extras: ClassVar[tuple[str, ...]] = ("leader_follower",)

    type: Literal["leader_follower"]
    offsets: dict[str, Slot]
    leader: Annotated[str, Field(min_length=1)] | None = None
    sensing: Sensing | None = None
    comm_range_m: Positive | None = None
    visibility: dict[str, list[str]] | None = None
    communication: list[Annotated[list[str], Field(min_length=2, max_length=2)]] | None = None
    losses: list[LinkLoss] = Field(default_factory=list)
    min_separation_m: Annotated[float, Field(ge=0)] = 0.0

    def check(self, ids: list[str] | None, n_vehicles: int | None) -> Found:
        """Every name is a vehicle id, losses inside the mission time, explicit graphs and a
        sensing model not both, level waypoints.

        Args:
            ids: the vehicle ids in mission order, None when a vehicle failed validation.
            n_vehicles: number of vehicle entries (unused).
        """
        found = self._check_names(ids)
        for k, w in enumerate(self.waypoints):
            if w.up_m is not None:  # its laws are planar: an altitude would be ignored
                found.append(
                    (
                        ("mission", "waypoints", k, "up_m"),
                        "leader_follower flies level (rigid_formation and reconfiguration "
                        "take an altitude per waypoint)",
                    )
                )
        return found

    def _check_names(self, ids: list[str] | None) -> Found:
        """Slots, leader, graphs and losses name vehicles; losses before the end."""
        at = ("mission",)
        found: Found = []
        if ids is None:
            return found
        found += check_offsets((*at, "offsets"), self.offsets, ids)
        known = f"(vehicles: {', '.join(ids)})"
        if self.leader is not None and self.leader not in ids:
            found.append(((*at, "leader"), f"{self.leader!r} is not a vehicle id {known}"))
        if self.visibility is not None:
            if self.sensing is not None:
                found.append(((*at, "visibility"), "give either visibility or sensing, not both"))
            for k, seen in self.visibility.items():
                if k not in ids:
                    found.append(((*at, "visibility", k), f"not a vehicle id {known}"))
                for j, i in enumerate(seen):
                    if i not in ids or i == k:
                        why = (
                            "a vehicle cannot list itself"
                            if i == k
                            else f"not a vehicle id {known}"
                        )
                        found.append(((*at, "visibility", k, j), f"{i!r}: {why}"))
        if self.communication is not None:
            if self.comm_range_m is not None:
                found.append(
                    ((*at, "communication"), "give either communication or comm_range_m, not both")
                )
            for j, (a, b) in enumerate(self.communication):
                for v in (a, b):
                    if v not in ids:
                        msg = f"{v!r} is not a vehicle id {known}"
                        found.append(((*at, "communication", j), msg))
                if a == b:
                    msg = f"a link needs two vehicles, got {a!r}"
                    found.append(((*at, "communication", j), msg))
        for j, loss in enumerate(self.losses):
            if loss.vehicle not in ids:
                msg = f"{loss.vehicle!r} is not a vehicle id {known}"
                found.append(((*at, "losses", j, "vehicle"), msg))
            if loss.at_s >= self.duration_max_s:
                found.append(
                    (
                        (*at, "losses", j, "at_s"),
                        f"{loss.at_s:g} s is not before duration_max_s {self.duration_max_s:g} s",
                    )
                )
        if self.losses and len({x.vehicle for x in self.losses}) >= len(ids):
            found.append(((*at, "losses"), "at least one vehicle must stay in the formation"))
        return found

    def task_dict(self) -> dict[str, Any]:
        """The block in SI: the sensing model's ``half_fov_rad``."""
        d = self.model_dump()
        if d.get("sensing"):
            d["sensing"]["half_fov_rad"] = math.radians(d["sensing"].pop("half_fov_deg"))
        return d

    @classmethod
    def scheduled_link_cuts(cls, task: Mapping[str, Any]) -> dict[str, float]:
        """The ``losses`` of the block: vehicle id -> plan time its link is cut, s.

        Args:
            task: the mission's SI task dict (``MissionSpec.task``).
        """
        return {str(x["vehicle"]): float(x["at_s"]) for x in task.get("losses") or []}

    @classmethod
    def flight_controller(cls, spec: MissionSpec, plan: Plan) -> LeaderFollowerFlight | None:
        """The control graph's laws (:class:`LeaderFollowerFlight`) when the plan carries the
        virtual leader and slots (``extras["leader_follower"]``), else None (trackers).

        Args:
            spec: the mission (SI).
            plan: its plan.
        """
        if "leader_follower" in plan.extras:
            return LeaderFollowerFlight(spec, plan)
        return None


class LeaderFollowerFlight:
    """A ``leader_follower`` mission's control graph and laws, fed with bridge telemetry.

    Args:
        spec: the mission (mission order = controller index).
        plan: its plan (virtual leader and slots in ``extras["leader_follower"]``).
    """

    def __init__(self, spec: MissionSpec, plan: Plan) -> None:
        from planner.problems.leader_follower.problem import controller_from_plan

        self.ids = [v.id for v in spec.vehicles]
        self.index = {vid: k for k, vid in enumerate(self.ids)}
        self.ctl = controller_from_plan(plan, spec)
        self.lost: set[str] = set()
        self._last: dict[str, Any] = {}

    def _states(self, states: Mapping[str, Any], t_s: float) -> list[Any] | None:
        """Controller states (plan time ``t_s``) of every vehicle; None while one is unknown."""
        from planner.problems.leader_follower.controller import FlightState

        out = []
        for vid in self.ids:
            st = states.get(vid)
            if st is None:
                st = self._last.get(vid)
                if st is None:
                    return None
            self._last[vid] = st
            v = st.airspeed_mps if math.isfinite(st.airspeed_mps) else st.groundspeed_mps
            w = st.turn_rate_rps if math.isfinite(st.turn_rate_rps) else 0.0
            # the laws are evaluated at the command time: the virtual leader and every
            # vehicle on one clock (the telemetry is at most one tick older)
            out.append(FlightState(t_s, st.north_m, st.east_m, st.up_m, st.heading_rad, v, w))
        return out

    def begin(self, holds: Mapping[str, TrackSetpoint], period_s: float) -> None:
        """Seed the rate limits with the hold commands sent before guidance (one period before
        the first step), so the first commands are rate-limited against what was really sent."""
        from planner.problems.leader_follower.controller import FlightState

        for vid, h in holds.items():
            k = self.index[vid]
            s = FlightState(h.t_s + period_s, 0.0, 0.0, h.up_m, 0.0, h.airspeed_mps, 0.0)
            self.ctl.reset_one(k, s, period_s)

    def lose(self, vid: str) -> None:
        """Vehicle ``vid``'s link is lost (the bridge's failsafe loiters it)."""
        self.lost.add(vid)

    def step(
        self, states: Mapping[str, Any], t_s: float, active: Sequence[str]
    ) -> dict[str, TrackSetpoint]:
        """Setpoints at plan time ``t_s`` for the ``active`` vehicles (none for lost ones).

        ``along_error_m`` / ``cross_error_m`` of each setpoint: the vehicle's offset from its
        slot about the virtual leader (forward / right), m.
        """
        fs = self._states(states, t_s)
        if fs is None:
            return {}
        lost = frozenset(self.index[v] for v in self.lost)
        graph = self.ctl.update_graph(fs, lost)
        cmds = self.ctl.step(fs, graph)
        vn, ve, vh, _, _ = self.ctl.vl.at(t_s)
        ch, sh = math.cos(vh), math.sin(vh)
        out = {}
        for vid in active:
            k = self.index[vid]
            if vid in self.lost or cmds[k].mode == "lost":
                continue
            fwd, right = self.ctl.slots[k]
            dn = fs[k].north_m - (vn + fwd * ch - right * sh)
            de = fs[k].east_m - (ve + fwd * sh + right * ch)
            c = cmds[k]
            out[vid] = TrackSetpoint(
                t_s, c.airspeed_mps, c.turn_rate_rps, c.up_m, dn * ch + de * sh, -dn * sh + de * ch
            )
        return out

    def graphs(self) -> list[dict[str, Any]]:
        """Every control graph used, ``{"t_s": ..., **ControlGraph.to_dict(ids)}``."""
        return [{"t_s": t, **g.to_dict(self.ids)} for t, g in self.ctl.graph_log]
