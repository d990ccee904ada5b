"""Template of a new problem: the contract of :mod:`planner.engine.problem`, as working code.

Copy this module into ``planner/problems/<type>/problem.py`` and replace the speed-change
mission by yours.  It runs (``tests/planner/test_engine.py`` plans it through both engines and
checks that :data:`REQUIRED_PROBLEM_METHODS` and :data:`REQUIRED_AGENT_METHODS` are exactly the
abstract methods of :class:`~planner.engine.problem.Problem` and
:class:`~planner.engine.problem.Agent`, so this text cannot drift from the contract).

The mission here: a team flies north in line abreast and changes its common airspeed from
``v0_mps`` to ``v_goal_mps``.  The shared state is the virtual leader's airspeed, the shared
control its change over one step; every vehicle has its own envelope (a mixed fleet), so a
candidate one vehicle cannot fly is voted down.

What a problem implements (shape (a) of the contract; shape (b) is the same with one row):

* :meth:`TemplateProblem.candidates`: **row 0 is the backup law**, a state feedback (it depends
  on the shared state only, never on the step number or on history) that, applied again and
  again from any state the team accepted, stays admissible forever.  Here: hold the airspeed
  (straight and level inside every speed band is admissible forever).  The other rows are the
  team-goal candidates.
* :meth:`TemplateAgent.evaluate`: each agent, from its own state and the shared state only,
  accepts a candidate iff **its next sample is admissible for its envelope and the backup law
  from there stays admissible until a steady state admissible forever**.  Here the backup is
  already that steady state, so the tail is the next sample itself; a problem whose backup is a
  manoeuvre (a turn back, a slow-down) must check the whole tail.
* :meth:`TemplateAgent.commit`: record the sample of the chosen control, nothing else: the
  centralised engine's :meth:`~planner.engine.problem.Problem.commit_all` and the distributed
  engine must record the same samples, bit for bit.
* :meth:`TemplateProblem.to_plan`: one :class:`~planner.core.plan.VehiclePlan` per vehicle in
  mission order, its track exactly the committed samples (kinematically consistent: positions
  integrate the airspeed and heading as ``skyform verify`` checks them), ``planning`` stored
  in ``extras['planning']``.
* :class:`~planner.engine.problem.InfeasibleStartError`: raised when the problem is built if
  the initial state has no admissible backup (here: the start speed outside some vehicle's
  band).  It is the only way a problem may refuse; once the start is accepted the engine
  guarantees an admissible plan (the backup survives every vote), and an
  ``AssertionError`` from :func:`planner.engine.loop.choose` means the problem broke row 0.

Then register it: one line in :data:`planner.engine.registry.BUILDERS`,
``"<type>": build_<type>``, and one mission task module on the mission side
(``planner/README.md``, "Add a mission type").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.plan import Plan, Track
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
    TeamSetup,
)

FloatArray = NDArray[np.float64]

#: The methods every problem implements (the abstract methods of Problem).
REQUIRED_PROBLEM_METHODS = frozenset(
    {"initial_shared", "make_agents", "candidates", "team_cost", "advance", "finished"}
)
#: The methods every agent implements (the abstract methods of Agent).
REQUIRED_AGENT_METHODS = frozenset({"evaluate", "commit"})


@dataclass(frozen=True)
class TemplateSetup(TeamSetup):
    """The template mission (SI), after the team's fields.

    Attributes:
        east_m: per-vehicle east position of its lane, m.
        v0_mps: common airspeed at t = 0, m/s.
        v_goal_mps: the airspeed the team wants, m/s.
        accel_mps2: the speed change the team tries per second, m/s^2.
        dt_s: sample period, s.
        steps: planning steps.
    """

    east_m: FloatArray
    v0_mps: float
    v_goal_mps: float
    accel_mps2: float
    dt_s: float
    steps: int


@dataclass(frozen=True)
class SpeedState:
    """The shared virtual state: the virtual leader's airspeed at sample ``k``.

    Attributes:
        k: sample index.
        v_mps: airspeed, m/s.
    """

    k: int
    v_mps: float


class TemplateAgent(Agent[SpeedState]):
    """One vehicle: its envelope and its recorded samples only."""

    def __init__(self, setup: TemplateSetup, index: int) -> None:
        """Vehicle ``index`` of ``setup`` at its start.

        Args:
            setup: the mission.
            index: the vehicle, mission order.
        """
        self.index = index
        self.env = setup.envelopes[index]
        self.dt_s = setup.dt_s
        self.t = [0.0]
        self.north = [0.0]
        self.v = [setup.v0_mps]

    def evaluate(self, shared: SpeedState, candidates: FloatArray) -> AgentReply:
        """Accept a speed change iff the next airspeed is inside this vehicle's band and the
        change within its acceleration limit (the backup, holding it, is then admissible
        forever).

        Args:
            shared: the shared state.
            candidates: speed changes over one step (K x 1), m/s.
        """
        dv = candidates[:, 0]
        v1 = shared.v_mps + dv
        env = self.env
        ok = (v1 >= env.v_min_mps) & (v1 <= env.v_max_mps)
        ok &= np.abs(dv) <= env.accel_max_mps2 * self.dt_s
        return AgentReply(self.index, ok)

    def commit(self, shared: SpeedState, control: FloatArray) -> None:
        """Record the next sample: speed ramps linearly, so the trapezoid is exact.

        Args:
            shared: the shared state the control was chosen at.
            control: the chosen speed change (1,), m/s.
        """
        v0 = shared.v_mps
        v1 = v0 + float(control[0])
        self.t.append((shared.k + 1) * self.dt_s)
        self.north.append(self.north[-1] + 0.5 * (v0 + v1) * self.dt_s)
        self.v.append(v1)


class TemplateProblem(Problem[SpeedState]):
    """The template mission as a problem of shape (a): three candidates, a real vote."""

    def __init__(self, setup: TemplateSetup) -> None:
        """Check the start and keep the setup.

        Args:
            setup: the mission.

        Raises:
            InfeasibleStartError: the start speed is outside some vehicle's band (the backup,
                holding it, would not be admissible).
        """
        for vid, env in zip(setup.ids, setup.envelopes, strict=True):
            if not env.v_min_mps <= setup.v0_mps <= env.v_max_mps:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: start airspeed {setup.v0_mps:g} m/s outside "
                    f"[{env.v_min_mps:g}, {env.v_max_mps:g}]"
                )
        self.setup = setup
        self.dt_s = setup.dt_s

    def initial_shared(self) -> SpeedState:
        """The virtual leader at t = 0."""
        return SpeedState(0, self.setup.v0_mps)

    def make_agents(self) -> list[Agent[SpeedState]]:
        """One agent per vehicle, mission order."""
        return [TemplateAgent(self.setup, i) for i in range(len(self.setup.ids))]

    def candidates(self, shared: SpeedState) -> FloatArray:
        """Row 0 the backup (hold the speed), then speed up and slow down (3 x 1), m/s.

        Args:
            shared: the shared state.
        """
        dv = self.setup.accel_mps2 * self.dt_s
        return np.array([[0.0], [dv], [-dv]])

    def team_cost(self, shared: SpeedState, candidates: FloatArray) -> FloatArray:
        """Distance of the next speed from the goal, m/s.

        Args:
            shared: the shared state.
            candidates: the candidates (K x 1).
        """
        return np.abs(shared.v_mps + candidates[:, 0] - self.setup.v_goal_mps)

    def advance(self, shared: SpeedState, control: FloatArray) -> SpeedState:
        """The virtual leader one step later.

        Args:
            shared: the shared state.
            control: the chosen speed change (1,), m/s.
        """
        return SpeedState(shared.k + 1, shared.v_mps + float(control[0]))

    def finished(self, shared: SpeedState, step: int) -> bool:
        """The time is up.

        Args:
            shared: the shared state.
            step: steps run so far.
        """
        return step >= self.setup.steps

    def to_plan(
        self, result: RunResult[SpeedState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """One vehicle plan per agent, exactly its committed samples.

        Args:
            result: the finished run.
            planning: the engine's statistics, stored in ``extras['planning']``.
        """
        su = self.setup
        vehicles = []
        for a in result.agents:
            assert isinstance(a, TemplateAgent)
            i = a.index
            n = len(a.t)
            track = Track(
                t_s=np.array(a.t),
                north_m=np.array(a.north),
                east_m=np.full(n, su.east_m[i]),
                up_m=np.full(n, su.up_m[i]),
                heading_rad=np.zeros(n),
                airspeed_mps=np.array(a.v),
                turn_rate_rps=np.zeros(n),
            )
            vehicles.append(su.vehicle_plan(i, track))
        return Plan(su.name, dict(su.origin), su.dt_s, vehicles, {"planning": planning or {}})
