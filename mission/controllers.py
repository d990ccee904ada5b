"""Per-step controllers of the closed-loop runner (:func:`mission.flight.fly_sim`) and link cuts.

Most missions are flown by one :class:`planner.tracking.Tracker` per vehicle along its planned
track.  A ``leader_follower`` mission is flown by its control graph instead
(:class:`LeaderFollowerFlight`): every tick the measured states of all vehicles go through
:meth:`planner.problems.leader_follower.problem.LeaderFollowerController.update_graph`
(reassignment when the
set of lost vehicles changed or a used edge is no longer visible) and
:meth:`~planner.problems.leader_follower.problem.LeaderFollowerController.step` (separation-bearing
/
separation-separation laws projected into each envelope), so a follower reacts to where its
leaders really are, and a lost leader is replaced in flight.

Link cuts (:func:`link_cuts`): the mission's scheduled ``losses`` (``leader_follower``) and
``FlightOptions.cut_links`` cut a vehicle's downlink at a plan time; the bridge then hears
nothing from it, its failsafe declares it lost (telemetry timeout on the vehicle clock) and
commands the DO_REPOSITION loiter, which still reaches the aircraft.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.tracking import Setpoint as TrackSetpoint


def link_cuts(spec: MissionSpec, cut_links: Mapping[str, float] | None) -> dict[str, float]:
    """Vehicle id -> plan time (s) at which its link is cut.

    ``cut_links`` None: the mission's scheduled ``losses`` (``[{vehicle, at_s}]``, none for most
    mission types); otherwise exactly ``cut_links``.

    Raises:
        ValueError: an unknown vehicle id or a negative / non-finite time.
    """
    if cut_links is None:
        cuts = {str(x["vehicle"]): float(x["at_s"]) for x in spec.task.get("losses") or []}
    else:
        cuts = {str(k): float(v) for k, v in cut_links.items()}
    ids = {v.id for v in spec.vehicles}
    for vid, t in cuts.items():
        if vid not in ids:
            raise ValueError(f"cut_links: unknown vehicle id {vid!r}")
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"cut_links: time of {vid!r} must be finite and >= 0, got {t!r}")
    return cuts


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
        from planner.problems.leader_follower.problem import FlightState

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
        from planner.problems.leader_follower.problem import FlightState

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


def flight_controller(spec: MissionSpec, plan: Plan) -> LeaderFollowerFlight | None:
    """The per-step controller of the mission type (None: one tracker per vehicle)."""
    if spec.task.get("type") == "leader_follower" and "leader_follower" in plan.extras:
        return LeaderFollowerFlight(spec, plan)
    return None
