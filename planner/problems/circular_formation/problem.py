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
``tests/test_circular_formation.py``: starts 1.6-3.2 km out with any heading, one or two
orbits, calm/steady/gusty wind, fixed or moving centre) every vehicle joined; the mission's
last join came at 360 s (median), 583 s (95th percentile), 928 s (worst); the ring starts
of ``benchmarks/bench_circular.py`` join all of N = 3..48.  Two heuristics help and never
affect safety: vehicles bound for an outer orbit wait while one bound for an inner orbit still
holds outside their orbit and is not stuck (:meth:`CircularFormationProblem.may_try`), and the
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
    Contract,
    Limits,
    Medium,
    separated,
)
from planner.problems.circular_formation.motion import (
    blend_mean_rate,
    blend_motion,
    blend_phase_error,
    blend_psi,
    ceil_steps,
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

#: Margin (fraction) of the analytic forever-checks of holding circles and orbits.
FOREVER_GUARD = 0.02
#: Straight-flight durations tried before rolling into the initial holding circle, s.
STRAIGHT_OPTIONS_S = (0.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0, 120.0, 180.0)
#: Durations of the transit blends (holding circle moved nearer the orbits), s.
TRANSIT_S = (240.0, 360.0, 540.0, 810.0)
#: Capture bands start this many ``min_separation_m`` beyond the separation threshold off
#: every orbit (room for the capture circle's residual offset from the centre).
CAPTURE_MARGIN = 0.1
#: Widest capture band, in ``min_separation_m`` (the capture radius absorbs the exit's miss).
CAPTURE_WIDTH = 1.5
#: Narrowest usable capture band, in ``min_separation_m``.
CAPTURE_MIN_WIDTH = 0.2
#: Speed changes tried for the capture circles (fraction of the orbit speed), first admissible.
CAPTURE_SPEED_FRACTIONS = (0.2, 0.15, 0.1, 0.05)
#: Laps of the holding circle over which exits are searched.
EXIT_LAPS = 3
#: Longest dwell on the capture circle, s.
DWELL_MAX_S = 420.0
#: Durations of the blend from the capture circle onto the slot, s.
BLEND_S = (45.0, 70.0, 100.0)
#: Failed join attempts after which a vehicle no longer makes others wait for it.
STUCK_FAILS = 3
#: Ramp rates of the straight-leg joins (fraction of ``accel_max`` and ``turn_accel_max``).
STRAIGHT_RAMP = 0.6
#: Straight-leg candidates given the full check per attempt (after the coarse prefilter).
STRAIGHT_FULL_CHECKS = 4


@dataclass(frozen=True)
class _Canon:
    """A straight-leg transition in exit coordinates (exit at 0, course north), SI.

    Attributes:
        l0: the shortest straight (the course-rate ramp finishes on it), s.
        ce0: the capture circle's centre.
        chi_s: course of the straight leg relative to the exit course, rad.
        acc, cacc: speed and course-rate ramp rates used, m/s^2 and rad/s^2.
    """

    l0: float
    ce0: complex
    chi_s: float
    acc: float
    cacc: float


@dataclass(frozen=True)
class _Capture:
    """An exact straight-leg transition from a holding-circle exit into a capture circle.

    Attributes:
        k_exit: sample of the exit (first sample of the transition).
        k_arrive: first sample on the capture circle.
        z, zd, zdd: the transition's samples ``k_exit .. k_arrive-1`` (frame).
        circle: the capture circle (phase at absolute time 0).
    """

    k_exit: int
    k_arrive: int
    z: ComplexArray
    zd: ComplexArray
    zdd: ComplexArray
    circle: FrameCircle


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
        if c.kind == "hold" and k >= c.k_term and k >= self.next_try and p.may_try(self, k):
            new = p.try_join(self, k)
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
        self._capture_cache: dict[int, list[tuple[float, float, float]]] = {}
        self._canon_cache: dict[tuple[int, float, float, float], _Canon] = {}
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

    # --- joins --------------------------------------------------------------------------------
    def may_try(self, agent: CircularAgent, k: int) -> bool:
        """Join order (liveness only; safety never depends on it): a vehicle bound for an outer
        orbit waits while a vehicle bound for an inner one still holds outside its orbit (that
        one would have to cross the outer orbit) and has not failed ``STUCK_FAILS`` attempts in a
        row, for at most ``join_max_s``."""
        if k * self.dt_s >= self.setup.join_max_s:
            return True
        i = agent.index
        r_i = self.slots[i].r
        for j, c in enumerate(agent.board):
            if j != i and c.kind == "hold" and self.slots[j].r < r_i and abs(c.term.c) > r_i:
                # unless that one is stuck (often behind this one's holding circle)
                if self.agents[j].fails < STUCK_FAILS:
                    return False
        return True

    def try_join(self, agent: CircularAgent, k: int) -> Contract | None:
        """A verified join contract for ``agent`` from sample ``k`` (None when none passes); when
        no join onto the slot passes and the holding circle is far out, a verified **transit**
        to a holding circle nearer the orbits (same radius and rate, clear of the orbits)."""
        i = agent.index
        su = self.setup
        hold = agent.contract.term
        slot = self.slots[i]
        if (hold.rate > 0) != (slot.rate > 0):
            return None
        agent.attempts += 1
        con = self._straight_join(agent, k, hold, slot)
        if con is not None:
            return con
        t0 = k * su.dt
        mean = blend_mean_rate(hold, slot)
        durations = set(self.join_steps)
        # durations at which the phase correction vanishes: E(T) = wrap(D0 + (rate_o - M) T)
        dw = slot.rate - mean
        if dw != 0.0:
            d0 = blend_phase_error(t0, 0.0, hold, slot, mean)
            for m in range(-40, 41):
                big_t = (2.0 * math.pi * m - d0) / dw
                if su.join_min_s <= big_t <= su.join_max_s:
                    durations.add(round(big_t / su.dt))
        con = self._try_blend(agent, k, hold, slot, "slot", sorted(durations))
        if con is not None:
            return con
        # transit: move the holding circle inwards (radially, a few bearings around its own)
        d = self.d_sep
        r_out = max(o.radius for o in su.orbits)
        r_in = min(o.radius for o in su.orbits)
        hole = r_in - hold.r - 2.0 * d
        dist = abs(hold.c)
        goals = [r_out + hold.r + 1.5 * d] + ([0.5 * hole] if hole > 0 else [])
        goals = [g for g in goals if dist - g > 2.0 * d]
        if not goals or agent.fails < 6 or agent.attempts % 2:
            return None
        base = math.atan2(hold.c.imag, hold.c.real)
        steps = [round(x / su.dt) for x in TRANSIT_S]
        for goal in goals:
            for db in (0.0, 0.25, -0.25, 0.5, -0.5):
                c_t = goal * complex(math.cos(base + db), math.sin(base + db))
                target = FrameCircle(c_t, hold.r, hold.rate, hold.phase)
                if not self.ring_clear(target):
                    continue
                con = self._try_blend(agent, k, hold, target, "hold", steps, max_full=1)
                if con is not None:
                    return con
        return None

    def _capture_options(self, i: int) -> list[tuple[float, float, float]]:
        """(lowest radius, highest radius, frame speed) of the capture bands for vehicle ``i``'s
        straight-leg joins: concentric circles outside its orbit flown slower than the orbit and
        inside it flown faster (so the phase to the slot drifts both ways), at least the
        separation threshold from every orbit, each admissible forever across its band for the
        vehicle's wind bounds (cached)."""
        got = self._capture_cache.get(i)
        if got is not None:
            return got
        su = self.setup
        orb = su.orbits[self.orbit_of[i]]
        env = su.envelopes[i]
        wb = self.wind_bounds[i]
        radii = sorted(o.radius for o in su.orbits)
        pos = radii.index(orb.radius)
        gap = self.sep_thr + CAPTURE_MARGIN * self.d_sep
        width = CAPTURE_WIDTH * self.d_sep
        r_in = radii[pos - 1] + gap if pos > 0 else max(orb.radius - gap - width, env.r_min_m)
        r_out = radii[pos + 1] - gap if pos + 1 < len(radii) else orb.radius + gap + width
        bands = (
            (orb.radius + gap, min(r_out, orb.radius + gap + width), -1.0),
            (max(r_in, orb.radius - gap - width), orb.radius - gap, 1.0),
        )
        out: list[tuple[float, float, float]] = []
        for lo, hi, sgn in bands:
            if hi - lo < CAPTURE_MIN_WIDTH * self.d_sep:
                continue  # no room between this orbit and the next
            # the circle is flown at the holding speed on arrival, then at the capture speed
            hs = self.holding_speed
            if any(circle_problems(env, hs, r, *wb, guard=FOREVER_GUARD) for r in (lo, hi)):
                continue
            for frac in CAPTURE_SPEED_FRACTIONS:
                u = orb.speed * (1.0 + sgn * frac)
                if not any(circle_problems(env, u, r, *wb, guard=FOREVER_GUARD) for r in (lo, hi)):
                    out.append((lo, hi, u))
                    break
        self._capture_cache[i] = out
        return out

    def _canonical(self, i: int, hold: FrameCircle, rho: float) -> _Canon:
        """The straight-leg transition from a holding-circle exit at the origin, course north,
        into a circle of radius ``rho`` at the holding speed (the orbit's direction), with the
        shortest straight that lets the course-rate ramp finish first (cached; every exit of
        this holding circle is this motion rotated and translated, plus extra straight)."""
        key = (i, hold.speed, hold.rate, rho)
        got = self._canon_cache.get(key)
        if got is not None:
            return got
        env = self.setup.envelopes[i]
        dt = self.dt_s
        acc, cacc = STRAIGHT_RAMP * env.accel_max_mps2, STRAIGHT_RAMP * env.turn_accel_max_rps2
        ta = ceil_steps(1.875 * abs(hold.rate) / cacc, dt) * dt
        u = hold.speed
        rate = math.copysign(u / rho, hold.rate)
        _, _, _, circ = transition(0j, complex(u, 0.0), hold.rate, u, rate, rho, ta, acc, cacc, dt)
        # on the straight the course is the exit course plus half the ramp's turn
        got = _Canon(ta, circ.c, 0.5 * hold.rate * ta, acc, cacc)
        self._canon_cache[key] = got
        return got

    def _captures(self, agent: CircularAgent, k: int, hold: FrameCircle) -> list[_Capture]:
        """Exits from the holding circle over its next ``EXIT_LAPS`` laps whose straight leg
        rolls into a circle concentric with the orbits (the capture radius absorbs the lateral
        miss of the sampled exit), then changes speed on it (a blend between two circles of the
        same centre and radius): computed exactly, kept when the circle lies in its band."""
        i = agent.index
        dt = self.dt_s
        lap = max(1, round(2.0 * math.pi / abs(hold.rate) / dt))
        ke = np.arange(k + 1, k + 1 + EXIT_LAPS * lap)
        p, u, _ = hold.motion(ke * dt)
        rot = u / np.abs(u)
        sgn = 1.0 if hold.rate > 0 else -1.0
        radii = [o.radius for o in self.setup.orbits]
        out: list[_Capture] = []
        for lo, hi, u_c in self._capture_options(i):
            rho0 = 0.5 * (lo + hi)
            cn = self._canonical(i, hold, rho0)
            dirw = rot * complex(math.cos(cn.chi_s), math.sin(cn.chi_s))
            # the orbit centre in straight-leg coordinates of the canonical capture centre
            q = -(p + rot * cn.ce0) * np.conj(dirw)
            extra = np.round(q.real / (hold.speed * dt))
            delta = sgn * q.imag  # moving the capture centre sideways by delta: rho0 + delta
            good = np.flatnonzero((extra >= 0) & (np.abs(delta) <= 0.5 * (hi - lo)))
            if not good.size:
                continue
            # one exit per contiguous run: the one needing the least radius change
            for run in np.split(good, np.flatnonzero(np.diff(good) > 1) + 1):
                j = int(run[np.argmin(np.abs(delta[run]))])
                rho = rho0 + float(delta[j])
                zt, zdt, zddt, c1 = transition(
                    complex(p[j]),
                    complex(u[j]),
                    hold.rate,
                    hold.speed,
                    math.copysign(hold.speed / rho, hold.rate),
                    rho,
                    cn.l0 + float(extra[j]) * dt,
                    cn.acc,
                    cn.cacc,
                    dt,
                )
                dc = abs(c1.c)
                if min(max(dc - rho - r, abs(rho - r) - dc) for r in radii) < self.sep_thr:
                    continue
                k_e = int(ke[j])
                k_a = k_e + zt.size
                c1 = FrameCircle(c1.c, rho, c1.rate, c1.phase - c1.rate * k_e * dt)
                # the speed change on the circle; the end circle's phase makes it exact (E = 0)
                n_u = ceil_steps(1.875 * abs(u_c - hold.speed) / cn.acc, dt)
                c2 = FrameCircle(c1.c, rho, math.copysign(u_c / rho, hold.rate), 0.0)
                psi = blend_psi(np.arange(n_u + 1) / n_u, c1, c2)
                t0, big_t = k_a * dt, n_u * dt
                th_end = c1.phase + c1.rate * t0 + big_t * float(psi[-1])
                c2 = FrameCircle(c1.c, rho, c2.rate, th_end - c2.rate * (t0 + big_t))
                e = blend_phase_error(t0, big_t, c1, c2, float(psi[-1]))
                zs, zds, zdds = blend_motion(
                    np.arange(k_a, k_a + n_u) * dt, t0, big_t, c1, c2, e, psi[:-1]
                )
                out.append(
                    _Capture(
                        k_e,
                        k_a + n_u,
                        np.concatenate([zt, zs]),
                        np.concatenate([zdt, zds]),
                        np.concatenate([zddt, zdds]),
                        c2,
                    )
                )
        return out

    def _straight_join(
        self, agent: CircularAgent, k: int, hold: FrameCircle, slot: FrameCircle
    ) -> Contract | None:
        """The earliest-arriving straight-leg join that passes the full checks: hold until an
        exit, a straight leg into a capture circle, dwell there until a blend of one of the
        ``BLEND_S`` durations needs no phase correction, then the blend onto the slot."""
        i = agent.index
        dt = self.dt_s
        cands: list[tuple[int, _Capture, int, int]] = []
        for cp in self._captures(agent, k, hold):
            cap = cp.circle
            dr = slot.rate - cap.rate
            if dr == 0.0:
                continue
            mean = blend_mean_rate(cap, slot)
            t_a = cp.k_arrive * dt
            for big_t in BLEND_S:
                n_t = round(big_t / dt)
                # blend start t0 >= arrival at which the phase correction vanishes:
                # E(t0) = a + dr t0 = 0 (mod 2 pi)
                a = slot.phase + slot.rate * n_t * dt - cap.phase - n_t * dt * mean
                x = (a + dr * t_a) / (2.0 * math.pi)
                m = math.ceil(x) if dr > 0 else math.floor(x)
                k_b = max(cp.k_arrive, round((2.0 * math.pi * m - a) / dr / dt))
                if (k_b - cp.k_arrive) * dt <= DWELL_MAX_S:
                    cands.append((k_b + n_t, cp, k_b, n_t))
        cands.sort(key=lambda x: x[0])
        med = self.media[i]
        others = [c for j, c in enumerate(agent.board) if j != i]
        stride = max(1, round(2.0 / dt))
        full = 0
        for _, cp, k_b, n_t in cands:
            cap = cp.circle
            zh, zdh, zddh = hold.motion(np.arange(k, cp.k_exit) * dt)
            zc, zdc, zddc = cap.motion(np.arange(cp.k_arrive, k_b) * dt)
            big_t = n_t * dt
            psi = blend_psi(np.arange(n_t + 1) / n_t, cap, slot)
            t0 = k_b * dt
            e = blend_phase_error(t0, big_t, cap, slot, float(psi[-1]))
            zb, zdb, zddb = blend_motion(
                np.arange(k_b, k_b + n_t) * dt, t0, big_t, cap, slot, e, psi[:-1]
            )
            z = np.concatenate([zh, cp.z, zc, zb])
            # cheap prefilter on a coarse grid: separation from every other contract
            idx = np.arange(k + stride, k + z.size, stride)
            if not self._clear_coarse(z[idx - k], idx, others):
                continue
            zd = np.concatenate([zdh, cp.zd, zdc, zdb])
            zdd = np.concatenate([zddh, cp.zdd, zddc, zddb])
            info = {
                "T_s": big_t,
                "E_rad": e,
                "exit_t_s": cp.k_exit * dt,
                "capture_t_s": cp.k_arrive * dt,
                "capture_radius_m": cap.r,
                "dwell_s": (k_b - cp.k_arrive) * dt,
            }
            con = Contract(k, z, zd, zdd, slot, "slot", med, dt, info)
            full += 1
            if self._passes(agent, con, others):
                return con
            if full >= STRAIGHT_FULL_CHECKS:
                break
        return None

    def _clear_coarse(
        self, z: ComplexArray, idx: NDArray[np.int64], others: list[Contract]
    ) -> bool:
        """Prefilter: positions ``z`` at samples ``idx`` keep the separation threshold from
        every other contract (a coarse grid; :meth:`_passes` is the real check)."""
        return all(float(np.min(np.abs(z - o.positions_at(idx)))) >= self.sep_thr for o in others)

    def _passes(self, agent: CircularAgent, con: Contract, others: list[Contract]) -> bool:
        """The acceptance check of a new contract: every sample up to two past its terminal
        start admissible for the agent's envelope (rates against its last sample), and
        separated from every other agent's contract forever."""
        k = con.k0
        v, hd, w = con.block(k + 1, con.k_term + 3)[1:]
        return self.limits[agent.index].ok(v, hd, w, agent.last()) and all(
            separated(con, o, k + 1, self.sep_thr, self.d_sep) for o in others
        )

    def _try_blend(
        self,
        agent: CircularAgent,
        k: int,
        hold: FrameCircle,
        target: FrameCircle,
        kind: str,
        durations: list[int],
        max_full: int = 3,
    ) -> Contract | None:
        """The first blend ``hold -> target`` over ``durations`` (samples) that passes the full
        envelope and separation checks (a coarse prefilter first), as a contract."""
        i = agent.index
        dt = self.dt_s
        t0 = k * dt
        med = self.media[i]
        lim = self.limits[i]
        others = [c for j, c in enumerate(agent.board) if j != i]
        stride = max(1, round(2.0 / dt))
        mean = blend_mean_rate(hold, target)
        full = 0
        for n_t in durations:
            big_t = n_t * dt
            e = blend_phase_error(t0, big_t, hold, target, mean)
            # cheap prefilter on a coarse grid (envelope without rates, separation)
            js = np.arange(stride, n_t + 1, stride)
            idx = k + js
            s_c = np.concatenate([[0.0], js / n_t])
            psi = blend_psi(s_c, hold, target)[1:]
            z, zd, zdd = blend_motion(idx * dt, t0, big_t, hold, target, e, psi)
            v, hd, w = med.air(idx, zd, zdd)
            if not lim.ok(v, hd, w, (0.0, 0.0, 0.0), rates=False):
                continue
            if not self._clear_coarse(z, idx, others):
                continue
            # the full check of the candidate contract
            psi = blend_psi(np.arange(n_t + 1) / n_t, hold, target)
            e = blend_phase_error(t0, big_t, hold, target, float(psi[-1]))
            kk = np.arange(k, k + n_t)
            z, zd, zdd = blend_motion(kk * dt, t0, big_t, hold, target, e, psi[:-1])
            info = {"T_s": big_t, "E_rad": e}
            con = Contract(k, z, zd, zdd, target, kind, med, dt, info)
            full += 1
            if self._passes(agent, con, others):
                return con
            if full >= max_full:
                break
        return None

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
