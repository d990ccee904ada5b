"""The problem contract: what every formation problem implements and what the engines promise.

Every formation problem (radar deception, rigid formation, reconfiguration, ...) is written as:

* a **shared virtual state** (the phantom, or the virtual structure) driven by **shared
  controls** (e.g. the next speed and turn rate of the virtual agent);
* one **agent per vehicle**, which owns only its own subsystem: its vehicle's state and
  envelope, and any local controls (e.g. its position along a line of sight);
* a finite set of shared-control **candidates** per step.  Candidate 0 is always the
  **feasibility control** (the backup law); the others are team-goal candidates.

Each step (seed 000, ch. III.E-F and Fig. 11, with the switching law made safe):

1. the problem proposes candidates ``C`` (K x m) for the shared controls, ``C[0]`` the backup;
2. every agent, from its own state and the shared state only, returns which candidates it can
   accept (:class:`AgentReply`: a K-bit mask; small message).  An agent accepts a candidate
   only if its vehicle's next sample is admissible for its envelope **and** the backup law,
   applied from the resulting state, stays admissible until the vehicle reaches a steady state
   that is admissible forever (e.g. straight and level inside the speed band);
3. the team intersects the masks (bitwise AND) and takes, among the survivors, the candidate with
   the lowest team-goal cost; every agent then commits it (choosing its local controls).

Recursive feasibility: the backup law is a state feedback (Markov), so if the backup from state
``x_k`` was verified admissible by every agent, the backup candidate at ``x_{k+1}`` is the next
step of that same verified sequence and is accepted again.  Hence, if the initial state has an
admissible backup (checked at start, :class:`InfeasibleStartError` otherwise), ``C[0]`` survives the
intersection at every step, the intersection is never empty, and every committed sample is
admissible.  Problems must keep ``C[0]`` exactly equal to the backup law.

Three shapes of problem meet this contract, and the registry (:mod:`planner.engine.registry`)
holds one builder per mission type for any of them:

(a) **a real vote** over several candidates (rigid formation, reconfiguration, radar deception,
    constraint corridor): the loop above, the guarantee above.
(b) **one always-accepted candidate** (circular and spherical formations): ``candidates``
    returns only row 0 (the shared state is a clock or a leader the agents follow) and every
    agent accepts it.  The work is done inside the agents, which verify their own samples
    before committing them: circular, a contract covering every future sample, verified when
    it is made; spherical, a local choice among options each checked with its backup tail.  The
    vote is a formality; the guarantee is those checks.
(c) **a closed-loop planner** (:class:`ClosedLoopPlanner`, leader-follower): a reference
    problem of shape (a) or (b) is run by the engine, then a feedback law is flown along it on
    a kinematic model and the plan is made of the law's commands.  Followers react to other
    vehicles' states, which the agent protocol forbids, so the followers are not voted on.  The
    guarantee is different and stated on the class: every command is projected into its
    vehicle's envelope (hence admissible by construction, not by a vote), positions integrate
    the commands (kinematically consistent), and whatever the projection cannot guarantee
    (separation) is checked on the result and refused with :class:`InfeasibleStartError`.

Two engines run a problem and give identical results (tested):
:func:`planner.engine.distributed.run` runs one agent object per vehicle, its messages through a
:class:`planner.engine.transport.Transport`; :func:`planner.engine.centralised.run_centralised`
uses the problem's (possibly vectorised) evaluation and commit over all agents (``evaluate_all``,
``commit_all``).  The loop both share is :mod:`planner.engine.loop`.  Problems planned through
:mod:`planner.engine.registry` also implement ``to_plan``.
"""

from __future__ import annotations

import struct
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from planner.core.plan import Track, VehiclePlan
from planner.engine.transport import TrafficStats

if TYPE_CHECKING:
    from planner.core.envelope import Envelope
    from planner.core.plan import Plan
    from planner.core.spec import MissionSpec

S = TypeVar("S")  # shared virtual state


class InfeasibleStartError(ValueError):
    """The initial state has no admissible backup: the mission cannot be planned safely."""


@dataclass(frozen=True)
class AgentReply:
    """What an agent tells the team about one step's candidates.

    Attributes:
        agent: index of the agent in the team.
        accept: bool per candidate (K,), True where the agent can follow it safely.
    """

    agent: int
    accept: NDArray[np.bool_]

    def encode(self) -> bytes:
        """Wire form: uint16 agent index, uint16 K, then the K-bit mask packed little-endian."""
        bits = np.packbits(self.accept.astype(np.uint8), bitorder="little").tobytes()
        return struct.pack("<HH", self.agent, self.accept.size) + bits

    @classmethod
    def decode(cls, data: bytes) -> AgentReply:
        """Inverse of :meth:`encode`."""
        agent, k = struct.unpack_from("<HH", data)
        bits = np.frombuffer(data[4:], dtype=np.uint8)
        mask = np.unpackbits(bits, bitorder="little")[:k].astype(bool)
        return cls(agent, mask)


class Agent(ABC, Generic[S]):
    """One vehicle's share of the planning: its own subsystem only."""

    index: int

    @abstractmethod
    def evaluate(self, shared: S, candidates: NDArray[np.float64]) -> AgentReply:
        """Which shared-control candidates (K x m) this agent can follow safely."""

    @abstractmethod
    def commit(self, shared: S, control: NDArray[np.float64]) -> None:
        """Apply the team's chosen shared control for one step and record the sample."""


class Problem(ABC, Generic[S]):
    """A formation problem: shared virtual state, candidates, team goal, agents."""

    dt_s: float

    @abstractmethod
    def initial_shared(self) -> S:
        """The shared virtual state at t = 0."""

    @abstractmethod
    def make_agents(self) -> list[Agent[S]]:
        """One agent per vehicle, each holding only its own subsystem."""

    @abstractmethod
    def candidates(self, shared: S) -> NDArray[np.float64]:
        """Shared-control candidates (K x m) for the next step; row 0 is the backup law."""

    @abstractmethod
    def team_cost(self, shared: S, candidates: NDArray[np.float64]) -> NDArray[np.float64]:
        """Team-goal cost per candidate (lower is better)."""

    @abstractmethod
    def advance(self, shared: S, control: NDArray[np.float64]) -> S:
        """The shared state one step later under ``control``."""

    @abstractmethod
    def finished(self, shared: S, step: int) -> bool:
        """True when the mission is complete (goal reached or time limit)."""

    def evaluate_all(
        self, agents: Sequence[Agent[S]], shared: S, candidates: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """Acceptance masks of all agents (N x K); override with a vectorised version."""
        return np.stack([a.evaluate(shared, candidates).accept for a in agents])

    def commit_all(
        self, agents: Sequence[Agent[S]], shared: S, control: NDArray[np.float64]
    ) -> None:
        """Every agent commits ``control`` (used by the centralised engine); a problem may
        override it with a vectorised version that records exactly the same samples."""
        for a in agents:
            a.commit(shared, control)

    def to_plan(self, result: RunResult[S], planning: dict[str, Any] | None = None) -> Plan:
        """The plan of a finished run; ``planning`` (CPU time, mode, ...) goes into
        ``extras['planning']``.  Problems used by :mod:`planner.engine.registry` implement it."""
        raise NotImplementedError(f"{type(self).__name__} does not build plans")


@dataclass(frozen=True)
class TeamSetup:
    """The team every problem setup starts from: who flies, in mission order (SI).

    Problem setups subclass it and add their own fields after these.

    Attributes:
        name, origin: mission name and origin.
        ids, sysids, airframes, envelopes: per vehicle, mission order.
        up_m: per-vehicle altitude (constant; the problems are planar), m.
    """

    name: str
    origin: dict[str, float]
    ids: tuple[str, ...]
    sysids: tuple[int, ...]
    airframes: tuple[str, ...]
    envelopes: tuple[Envelope, ...]
    up_m: NDArray[np.float64]

    def vehicle_plan(self, i: int, track: Track) -> VehiclePlan:
        """Vehicle ``i``'s plan entry for ``track``."""
        return VehiclePlan(self.ids[i], self.sysids[i], self.airframes[i], self.envelopes[i], track)


def team_fields(spec: MissionSpec) -> dict[str, Any]:
    """The :class:`TeamSetup` fields of ``spec``, as keywords for a setup's constructor."""
    vs = spec.vehicles
    return {
        "name": spec.name,
        "origin": dict(spec.origin),
        "ids": tuple(v.id for v in vs),
        "sysids": tuple(v.sysid for v in vs),
        "airframes": tuple(v.airframe for v in vs),
        "envelopes": tuple(v.envelope for v in vs),
        "up_m": np.array([v.initial.up_m for v in vs]),
    }


@dataclass
class RunResult(Generic[S]):
    """Outcome of a planning run.

    Attributes:
        shared: shared states, one per sample (len = steps + 1).
        choices: chosen candidate index per step.
        fallback_steps: steps where only the feasibility control survived the vote.
        agents: the agents, holding their recorded samples.
        traffic: transport statistics (messages and bytes).
    """

    shared: list[S]
    choices: list[int]
    fallback_steps: int
    agents: list[Agent[S]]
    traffic: TrafficStats = field(default_factory=TrafficStats)


class ClosedLoopPlanner(ABC):
    """Shape (c) of the contract: a reference :class:`Problem` run by the engine, then a
    feedback law flown along its result; the plan is the law's commands.

    The engine (:func:`planner.engine.registry.plan_problem`) runs :meth:`reference` through the
    distributed or the centralised engine (identical results, so the plan is identical too) and
    hands the finished run to :meth:`to_plan`.  What an implementation promises:

    * every sample of every vehicle is admissible for its envelope: each command is projected
      into the envelope against the previous command (speed band, turn rate with stall at the
      load factor, acceleration and turn-acceleration limits), so no vote is needed;
    * the tracks are kinematically consistent: positions integrate the commanded airspeed and
      turn rate (plus the wind) exactly as ``skyform verify`` checks them;
    * a property the projection cannot guarantee (e.g. separation between vehicles) is checked
      on the result, and the plan is refused with :class:`InfeasibleStartError` naming it.

    Attributes:
        dt_s: sample period of the plan, s.
    """

    dt_s: float

    @abstractmethod
    def reference(self) -> Problem[Any]:
        """The reference problem the engine runs (a fresh one at each call)."""

    @abstractmethod
    def to_plan(self, result: RunResult[Any], planning: dict[str, Any]) -> Plan:
        """Fly the feedback law along the finished reference run and package the plan.

        Args:
            result: the reference problem's finished run.
            planning: the engine's statistics of that run (mode, CPU seconds, ...), extended by
                the closed loop's own and stored in ``extras['planning']``.

        Raises:
            InfeasibleStartError: a property the law cannot guarantee fails on the result.
        """
