"""Circular formation with guaranteed separation (seed 003's problem, not its proofs).

The vehicles fly one or more concentric circular orbits about a centre that is fixed or moves
along waypoints (:class:`planner.problems.circular_formation.orbit.CentrePath`).  Orbit ``o`` has
radius ``R_o``, a speed
``U_o`` over the ground relative to the centre, a direction (all its vehicles fly the same way)
and a virtual leader whose bearing from the centre is ``phase_o + rate_o t``
(``rate_o = +-U_o / R_o``, + clockwise); vehicle ``i`` of the orbit owns the slot at bearing
``phase_o + offset_i + rate_o t`` (offsets evenly spaced by default).  The formation is defined
over the ground; vehicles plan in **airspeed**: air velocity = ground velocity - wind, so on an
orbit the airspeed, heading and air turn rate vary with the wind
(:mod:`planner.problems.circular_formation.orbit`).

Motion model.  Every vehicle's reference is a motion ``z(t)`` in the frame moving with the
centre (complex ``north + i east``), built from closed-form pieces: a **transition** (speed and
course-rate ramps by smootherstep, integrated by 8-point Gauss-Legendre), circles, and
**blends** between two circles, which interpolate centre, radius, speed and phase with a
smootherstep (C2 at both ends, so the turn rate is continuous).  Air quantities follow exactly
from ``z', z''`` and the effective wind ``w_eff = w - c'`` (the vehicle's own wind at its
altitude).

Joins.  A vehicle starts with a transition into a **holding circle**.  Its join, tried every
``retry_s`` (with a back-off after failures), is first a **straight-leg join**: keep holding
until an exit (searched over the next ``EXIT_LAPS`` laps, every sample) from which a
transition -- course-rate ramp out, straight, roll in -- ends on a **capture circle**
concentric with the orbits, just outside the vehicle's orbit or just inside it (a band at
least the separation threshold from every orbit; the capture radius absorbs the sampled exit's
lateral miss); on it a blend changes the speed (slower outside, faster inside, so the phase to
the slot drifts either way); the vehicle **dwells** there until the instant ``t0`` at which a
blend of one of the ``BLEND_S`` durations onto its slot needs no phase correction (solved in
closed form: ``E(t0) = a + (rate_slot - rate_capture) t0 = 0 mod 2 pi``), then blends onto the
slot.  Candidates are ordered by arrival on the slot.  When none passes, a direct blend from
the holding circle onto the slot is tried, and after repeated failures a **transit** (the same
blend moving the holding circle nearer the orbits, to a place clear of them).

Contracts and the backup law.  Each agent owns a **contract**: its samples from now until a
terminal motion (its holding circle, or its slot) which it follows forever.  The backup law is
"follow your contract" (a state feedback of the agent's state, the contract being part of it).
Contracts are published (the board); an agent may replace its contract by a new one (a join
or a transit, above) only if

1. every sample of the new contract up to two samples past its terminal start is admissible for
   its envelope (speed band with stall at the load factor, bank, turn radius, ``|dV/dt|``,
   ``|d omega/dt|`` against its previous sample, and the heading increment equal to the
   trapezoid of turn rates within ``turn_accel_max dt^2 / 4``, as ``skyform verify`` checks);
2. its terminal motion is admissible **forever**: proved analytically at build time for every
   phase and every effective wind within the mission's bounds
   (:func:`planner.problems.circular_formation.orbit.
   circle_problems`: upwind/downwind airspeed, downwind air turn radius, bank, stall, rates);
3. it is **separated** from every other agent's current contract: at every sample until both
   are terminal the distance is at least ``d_sep + S dt / 2`` (``S`` bounds the relative speed,
   so the distance between samples is at least ``d_sep``), and the two terminal motions never
   come closer than ``d_sep`` (:func:`planner.problems.circular_formation.orbit.circle_clearance`,
   exact for equal rates).

Agents update one after another within a step (priority = mission order; Gauss-Seidel), each
against the contracts as they are at that moment.  Other agents' contracts only change by
updates that were checked against this agent's current contract, so following it stays
admissible and separated.

**Guarantee.**  If the start check passes (every vehicle has an admissible transition into a
holding circle, pairwise separated as above; :class:`~planner.engine.problem.InfeasibleStartError`
naming the vehicles otherwise), then at every time every pair of vehicles is at least
``min_separation_m`` apart over the ground (between samples too) and every sample is admissible
for its envelope, while joining, holding and on the orbit, forever.  On the slot the phase error
is exactly zero (phase spacing kept); it converges for every vehicle that starts its join.

**Assumptions.**  The vehicles fly their references exactly (tracking errors must be covered by
the separation margin); separation is horizontal (altitudes are ignored: conservative); the wind
is uniform horizontally and known (:class:`planner.core.wind.WindField`: steady + altitude shear +
sinusoidal gusts); each vehicle flies at its initial altitude; the orbits are pairwise separated
(radially by ``d_sep``, slots on one orbit by a chord of ``d_sep``; checked).

**Liveness** (that every vehicle eventually joins) is not proved: a vehicle keeps holding,
safely, while no join candidate passes the checks (the plan reports who joined and when).
Measured instead: in 1,500 random 2-5 vehicle missions (the hypothesis strategy of
``tests/planner/test_circular_formation.py``: starts 1.6-3.2 km out with any heading, one or two
orbits, calm/steady/gusty wind, fixed or moving centre) every vehicle joined; the mission's
last join came at 360 s (median), 583 s (95th percentile), 928 s (worst); the ring starts
of ``benchmarks/bench_circular.py`` join all of N = 3..48.  Two heuristics help and never
affect safety: vehicles bound for an outer orbit wait while one bound for an inner orbit still
holds outside their orbit and is not stuck (``joins.JoinPlanner.may_try``), and the
transits above.

The engine's vote (:mod:`planner.engine.problem`) is trivial here: the shared state is the virtual
leaders' clock and the only shared candidate (row 0, the backup) advances it; the coupling
between agents is through separation, handled by the contract protocol above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
)
from planner.problems.circular_formation import output
from planner.problems.circular_formation.contract import (
    CHUNK,
    FOREVER_GUARD,
    Contract,
    Limits,
    Medium,
    separated,
)
from planner.problems.circular_formation.joins import TRANSIT_S, JoinPlanner
from planner.problems.circular_formation.motion import (
    transition,
)
from planner.problems.circular_formation.orbit import (
    FrameCircle,
    circle_clearance,
    circle_problems,
    min_feasible_radius,
    wind_bounds,
    wind_rates,
)
from planner.problems.circular_formation.setup import CircularSetup, setup_from_spec

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Straight-flight durations tried before rolling into the initial holding circle, s.
STRAIGHT_OPTIONS_S = (0.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0, 180.0)


@dataclass(frozen=True)
class OrbitClock:
    """The shared state: the virtual leaders' clock.

    Attributes:
        k: sample index.
        t: time, s (``k * dt``).
    """

    k: int
    t: float


# agents
# --------------------------------------------------------------------------------------------
class CircularAgent(Agent[OrbitClock]):
    """One vehicle: its limits, medium, slot and its row of the contract board."""

    def __init__(
        self, index: int, problem: CircularFormationProblem, board: list[Contract]
    ) -> None:
        self.index = index
        self.p = problem
        self.board = board  # board[j] is agent j's published contract; this agent writes board[i]
        n = problem.n_record
        self.z = np.zeros(n, dtype=complex)
        self.v = np.zeros(n)
        self.psi = np.zeros(n)
        self.w = np.zeros(n)
        su = problem.setup
        ini = su.initial[index]
        self.z[0] = complex(ini[0], ini[1]) - problem.centre_z[0]
        self.v[0] = ini[3]
        self.psi[0] = ini[2]
        self.count = 1
        self.attempts = 0
        self.updates = 0
        self.fails = 0
        self.next_try = 0
        self.transits = 0
        self.join_start: float | None = None
        self.join_end: float | None = None

    @property
    def contract(self) -> Contract:
        """This agent's published contract."""
        return self.board[self.index]

    def evaluate(self, shared: OrbitClock, candidates: FloatArray) -> AgentReply:
        """The clock's only candidate is always acceptable: the contract covers every future
        sample and was verified when it was made."""
        return AgentReply(self.index, np.ones(candidates.shape[0], dtype=bool))

    def commit(self, shared: OrbitClock, control: FloatArray) -> None:
        """Maybe replace the contract by a verified join, then record sample k + 1."""
        k = shared.k
        c = self.contract
        p = self.p
        if c.kind == "hold" and k >= c.k_term and k >= self.next_try and p.joins.may_try(self, k):
            new = p.joins.try_join(self, k)
            if new is not None:
                self.board[self.index] = new
                self.updates += 1
                if new.kind == "slot":
                    self.join_start = k * p.dt_s
                    self.join_end = new.k_term * p.dt_s
                else:
                    self.transits += 1
                self.fails = 0
            else:
                # back off (up to 8 retry periods): a failed attempt costs the most
                self.fails += 1
                self.next_try = k + p.retry_steps * min(2 ** (self.fails // 2), 8)
        z, v, psi, w = self.contract.block(k + 1, k + 2)
        i = self.count
        self.z[i], self.v[i], self.psi[i], self.w[i] = z[0], v[0], psi[0], w[0]
        self.count += 1

    def last(self) -> tuple[float, float, float]:
        """The last recorded (V, heading, omega)."""
        i = self.count - 1
        return float(self.v[i]), float(self.psi[i]), float(self.w[i])


# --------------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------------
class CircularFormationProblem(Problem[OrbitClock]):
    """Circular formation: contracts, joins and the orbit clock (see the module docstring)."""

    def __init__(self, setup: CircularSetup) -> None:
        self.setup = su = setup
        self.dt_s = dt = su.dt
        self.n = n = len(su.ids)
        self.d_sep = su.min_separation
        self.retry_steps = max(1, round(su.retry_s / dt))
        problems = su.centre.problems()
        if problems:
            raise InfeasibleStartError("; ".join(problems))
        # sample grid long enough for any contract made before the time limit
        # (initial transitions are under max(STRAIGHT_OPTIONS_S) + 300 s, transits under 810 s)
        trans_max = max(STRAIGHT_OPTIONS_S) + 300.0 + TRANSIT_S[-1]
        self.n_grid = math.ceil((su.duration_max + su.join_max_s + trans_max) / dt / CHUNK) + 2
        self.n_grid *= CHUNK
        self.n_record = math.ceil(su.duration_max / dt - 1e-9) + 2
        t = np.arange(self.n_grid) * dt
        cz, czd, czdd, _ = su.centre.at(t)
        self.centre_z = cz
        c_bounds = su.centre.bounds()
        self.media: list[Medium] = []
        self.wind_bounds: list[tuple[float, float, float]] = []
        cache: dict[float, tuple[ComplexArray, ComplexArray]] = {}
        for i in range(n):
            up = float(su.up_m[i])
            if up not in cache:
                w, wd, _ = wind_rates(su.wind, up, t)
                cache[up] = (w - czd, wd - czdd)
            self.media.append(Medium(*cache[up]))
            wb = wind_bounds(su.wind, up)
            self.wind_bounds.append((wb[0] + c_bounds[0], wb[1] + c_bounds[1], wb[2] + c_bounds[2]))
        self.limits = [Limits(e, dt) for e in su.envelopes]
        self.orbit_of = [0] * n
        self.slots: list[FrameCircle] = [FrameCircle(0j, 1.0, 1.0, 0.0)] * n
        for o, orb in enumerate(su.orbits):
            for i, off in zip(orb.members, orb.offsets, strict=True):
                self.orbit_of[i] = o
                self.slots[i] = FrameCircle(0j, orb.radius, orb.rate, orb.phase0 + off)
        self._check_orbits()
        self.holding_speed, self.holding_radius = self._holding()
        # relative speed bound in the frame (for the separation between samples)
        umax = max(
            e.v_max_mps + wb[0] + e.accel_max_mps2 * dt
            for e, wb in zip(su.envelopes, self.wind_bounds, strict=True)
        )
        self.sep_thr = self.d_sep * (1 + 1e-9) + umax * dt + 1e-6
        self.join_steps = self._join_durations()
        self.initial_contracts = self._initial_contracts()
        self.joins = JoinPlanner(self)
        self.board: list[Contract] = []
        self.agents: list[CircularAgent] = []
        self.finish_k: int | None = None

    # --- setup checks -------------------------------------------------------------------------
    def _check_orbits(self) -> None:
        su = self.setup
        for o, orb in enumerate(su.orbits):
            for i in orb.members:
                env = su.envelopes[i]
                vid = su.ids[i]
                w_lim = float(env.turn_rate_max(orb.speed))
                r_eff = orb.speed / w_lim if w_lim > 0 else math.inf
                if orb.radius < r_eff:
                    raise InfeasibleStartError(
                        f"vehicle {vid!r}: orbit {o} radius {orb.radius:g} m is below its "
                        f"minimum turn radius {r_eff:.4g} m at the orbit airspeed "
                        f"{orb.speed:g} m/s"
                    )
                probs = circle_problems(env, orb.speed, orb.radius, *self.wind_bounds[i])
                if probs:
                    wb = self.wind_bounds[i]
                    raise InfeasibleStartError(
                        f"vehicle {vid!r}: orbit {o} (radius {orb.radius:g} m, "
                        f"{orb.speed:g} m/s) with effective wind up to {wb[0]:.3g} m/s "
                        f"(rate {wb[1]:.3g} m/s^2): " + "; ".join(probs)
                    )
        d = self.d_sep
        for a in range(len(su.orbits)):
            for b in range(a + 1, len(su.orbits)):
                gap = abs(su.orbits[a].radius - su.orbits[b].radius)
                if gap < d:
                    raise InfeasibleStartError(
                        f"orbits {a} and {b}: radii differ by {gap:g} m, less than "
                        f"min_separation_m {d:g} m"
                    )
        for i in range(self.n):
            for j in range(i + 1, self.n):
                if self.orbit_of[i] == self.orbit_of[j]:
                    gap = circle_clearance(self.slots[i], self.slots[j])
                    if gap < d:
                        raise InfeasibleStartError(
                            f"vehicles {su.ids[i]!r} and {su.ids[j]!r}: their slots on orbit "
                            f"{self.orbit_of[i]} are {gap:.4g} m apart, less than "
                            f"min_separation_m {d:g} m"
                        )

    def _holding(self) -> tuple[float, float]:
        su = self.setup
        speed = su.holding_speed
        if speed is None:
            speed = float(np.mean([o.speed for o in su.orbits]))
        need = []
        for i, env in enumerate(su.envelopes):
            r = min_feasible_radius(env, speed, *self.wind_bounds[i], guard=FOREVER_GUARD)
            if not math.isfinite(r):
                raise InfeasibleStartError(
                    f"vehicle {su.ids[i]!r}: no holding circle at {speed:g} m/s is admissible "
                    f"with effective wind up to {self.wind_bounds[i][0]:.3g} m/s: "
                    + "; ".join(circle_problems(env, speed, 1e6, *self.wind_bounds[i]))
                )
            need.append(r)
        if su.holding_radius is not None:
            r = float(su.holding_radius)
            for i, env in enumerate(su.envelopes):
                probs = circle_problems(env, speed, r, *self.wind_bounds[i], guard=FOREVER_GUARD)
                if probs:
                    raise InfeasibleStartError(
                        f"vehicle {su.ids[i]!r}: holding circle {r:g} m at {speed:g} m/s: "
                        + "; ".join(probs)
                    )
            return speed, r
        return speed, 10.0 * math.ceil(1.1 * max(need) / 10.0)

    def _join_durations(self) -> list[int]:
        su = self.setup
        out = []
        t = su.join_min_s
        while t <= su.join_max_s + 1e-9:
            out.append(round(t / su.dt))
            t *= 1.25
        return out

    def holding_rate(self, i: int) -> float:
        """Signed holding angular rate of vehicle ``i`` (its orbit's direction), rad/s."""
        sgn = 1.0 if self.setup.orbits[self.orbit_of[i]].rate > 0 else -1.0
        return sgn * self.holding_speed / self.holding_radius

    def ring_clear(self, circle: FrameCircle) -> bool:
        """True when a holding circle never comes within d_sep of any orbit (as a set)."""
        for orb in self.setup.orbits:
            dc = abs(circle.c)
            gap = max(dc - circle.r - orb.radius, abs(circle.r - orb.radius) - dc)
            if gap < self.d_sep:
                return False
        return True

    def _initial_contracts(self) -> list[Contract]:
        """Each vehicle's transition into a holding circle, chosen in priority order: admissible,
        separated from the earlier ones, preferring circles clear of the orbits and near the
        centre."""
        su = self.setup
        dt = su.dt
        chosen: list[Contract] = []
        for i in range(self.n):
            ini = su.initial[i]
            med = self.media[i]
            z0 = complex(ini[0], ini[1]) - self.centre_z[0]
            va0 = ini[3] * complex(math.cos(ini[2]), math.sin(ini[2]))
            u0 = va0 + med.weff[0]
            acc0 = med.weffd[0]  # straight at constant airspeed: the frame sees the wind's rate
            kappa0 = (u0.real * acc0.imag - u0.imag * acc0.real) / abs(u0) ** 2
            env = su.envelopes[i]
            rate = self.holding_rate(i)
            options: list[tuple[tuple[int, float], Contract]] = []
            reasons: list[str] = []
            for straight in STRAIGHT_OPTIONS_S:
                z, zd, zdd, circ = transition(
                    z0,
                    u0,
                    kappa0,
                    self.holding_speed,
                    rate,
                    self.holding_radius,
                    straight,
                    0.4 * env.accel_max_mps2,
                    0.4 * env.turn_accel_max_rps2,
                    dt,
                )
                con = Contract(0, z, zd, zdd, circ, "hold", med, dt, {"straight_s": straight})
                v, psi, w = con.block(1, con.k_term + 3)[1:]
                if not self.limits[i].ok(v, psi, w, (float(ini[3]), float(ini[2]), 0.0)):
                    reasons.append(f"straight {straight:g} s: envelope")
                    continue
                clash = [
                    j
                    for j, other in enumerate(chosen)
                    if not separated(con, other, 0, self.sep_thr, self.d_sep)
                ]
                if clash:
                    reasons.append(f"straight {straight:g} s: too close to {su.ids[clash[0]]!r}")
                    continue
                score = (0 if self.ring_clear(circ) else 1, abs(circ.c))
                options.append((score, con))
            if not options:
                raise InfeasibleStartError(
                    f"vehicle {su.ids[i]!r}: no admissible holding pattern separated from the "
                    f"vehicles before it ({'; '.join(reasons[:3])}); move it or change its "
                    f"initial heading"
                )
            options.sort(key=lambda x: x[0])
            chosen.append(options[0][1])
        return chosen

    # --- Problem API --------------------------------------------------------------------------
    def initial_shared(self) -> OrbitClock:
        """The clock at t = 0."""
        return OrbitClock(0, 0.0)

    def make_agents(self) -> list[Agent[OrbitClock]]:
        """One agent per vehicle over a fresh board holding the initial contracts."""
        self.board = list(self.initial_contracts)
        self.agents = [CircularAgent(i, self, self.board) for i in range(self.n)]
        self.finish_k = None
        return list(self.agents)

    def candidates(self, shared: OrbitClock) -> FloatArray:
        """One row: the backup (the virtual leaders' clock advances at their fixed rates)."""
        return np.zeros((1, 1))

    def team_cost(self, shared: OrbitClock, candidates: FloatArray) -> FloatArray:
        """No choice to make: zero."""
        return np.zeros(candidates.shape[0])

    def advance(self, shared: OrbitClock, control: FloatArray) -> OrbitClock:
        """The clock one sample later."""
        k = shared.k + 1
        return OrbitClock(k, k * self.dt_s)

    def finished(self, shared: OrbitClock, step: int) -> bool:
        """Time limit, or every vehicle on its slot for ``settle_s``."""
        if shared.t >= self.setup.duration_max - 1e-9 or shared.k + 1 >= self.n_record:
            return True
        if self.finish_k is None and all(c.kind == "slot" for c in self.board):
            last = max(c.k_term for c in self.board)
            self.finish_k = max(last, shared.k) + round(self.setup.settle_s / self.dt_s)
        return self.finish_k is not None and shared.k >= self.finish_k

    # --- plan ---------------------------------------------------------------------------------
    def to_plan(
        self, result: RunResult[OrbitClock], planning: dict[str, Any] | None = None
    ) -> Plan:
        """Ground tracks (frame position + centre), air heading, airspeed and turn rate
        (:func:`output.circular_plan`)."""
        agents = [a for a in result.agents if isinstance(a, CircularAgent)]
        return output.circular_plan(self, agents, result, planning)


def build_circular_formation(spec: MissionSpec) -> CircularFormationProblem:
    """MissionSpec (type ``circular_formation``) -> problem."""
    return CircularFormationProblem(setup_from_spec(spec))
