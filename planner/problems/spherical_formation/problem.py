"""Spherical 3-D formation with delayed directed communication and wind (seed 001).

Geometry.  A sphere of radius ``rho`` about ``C`` (north, east, up).  Vehicle ``i`` flies the
circle of the sphere at polar angle (latitude) ``phi_i``: the horizontal circle of radius
``R_i = rho cos phi_i`` about ``C`` at altitude ``U_i = C_up + rho sin phi_i``.  Its phase is
``theta_i = atan2(east - C_e, north - C_n)`` (clockwise from north, unwrapped); the formation is
the set of relative phases ``theta_i - theta_j = psi*_i - psi*_j`` (seed eq. 17), and the
virtual leader's phase ``psi_0(t) = psi_0(0) + Omega_0 t`` (seed eq. 18, 21) is the shared
virtual state of :mod:`planner.engine.problem`.

Communication.  A directed graph over ``leader`` and the vehicles (edge ``j -> i``: ``i`` hears
``j``) that must contain a spanning tree rooted at the leader (seed Assumption 1; checked at
build time).  Vehicles exchange their state through :class:`DelayedNetwork`: a message posted
at ``t`` (sender, time stamp, reference phase, phase) reaches the receiver at
``t + tau_e(t)``, with a per-edge time-varying delay ``tau_e(t)`` in ``[min_s, max_s]``
(:class:`DelayModel`, rounded up to the sample period); the receiver only ever sees the newest
message that has arrived.  Leader links use the leader's phase (a known function of time).

Formation law (``controller = "delay_aware"``, the seed's virtual-structure-like system, eq.
19-20).  Every vehicle keeps a reference phase ``psi_ri``::

    d psi_ri/dt = Omega_0 - k ( sum_j a_ij ((psi_ri(s_j) - psi*_i) - (psi_rj(s_j) - psi*_j))
                               + b_i (psi_ri(t) - psi*_i - psi_0(t)) )

where ``s_j`` is the time stamp of the newest message from ``j`` (so both sides of each
difference are taken at the same, delayed, time; the agent keeps its own reference history),
clipped to the band of phase rates every vehicle can fly (wind included).  The error
``e = psi_r - psi* - psi_0`` obeys ``e' = -k B e(t) - k L e(t - tau)`` (seed eq. 23), which
converges for ``k d`` small (Lyapunov-Krasovskii, seed Remark 3).  The vehicle then tracks its
own reference: tangential ground speed ``R_i (Omega_ri - k_theta wrap(theta_i - psi_ri))``,
so the vehicle's tracking (and its envelope saturation) never feeds back into the consensus.

``controller = "delay_free"`` is the comparison of seed Fig. 3b: the usual consensus on the
vehicles' own phases, treating each received (delayed) neighbour phase as current,
``Omega_i = Omega_0 - k (sum_j a_ij ((theta_i(t) - psi*_i) - (theta_j(s_j) - psi*_j)) + b_i
(theta_i(t) - psi*_i - psi_0(t)))``.  With zero delay both designs reach the formation (the
leader-rate feedforward is kept in both so that the difference is the delay alone); with delays
the delay-free one keeps a delay-dependent, fluctuating phase error (each hop lags by about
``Omega_0 tau``).

Vehicle motion and wind.  Every vehicle plans in the air: airspeed ``V`` (true, 3-D), heading
``h`` and turn rate ``omega`` (air-relative), climb rate ``c``.  Over the ground it moves with
``V_h (cos h, sin h) + w(up, t)``, ``V_h = sqrt(V^2 - c^2)``, where ``w`` is the mission's wind
field (:mod:`planner.core.wind`: steady, altitude shear, time-varying gusts).  The guidance wants
the
ground velocity ``R_i Omega (tangent) + radial correction`` and turns it into the air velocity
``ground - w``: desired airspeed and heading (turn-rate feedforward from the predicted change),
plus an altitude law towards ``U_i`` (the sphere, seed eq. 1, 8).

Feasibility (independent of any received information).  Per step an agent tries, in order, the
guidance option, the same with the speed held, and the backup; it takes the first whose next
sample is admissible **and** from which the backup stays admissible until its steady state.  The
backup law is a state feedback of the agent's own air state only: hold ``V``, ramp ``|omega|``
and ``|c|`` to 0 (integer grids: ``omega = m q_w``, ``c = n q_c``, the ramp removes ``M`` resp.
``M_c`` units per step, exact), ending in straight and level flight at ``V``, which is
admissible forever whatever the wind does (every limit is air-relative).  The check covers the
speed band, the stall floor at the larger of the level-turn and the 3-D (turn plus pull-up)
load factor, bank, the turn radius with the horizontal airspeed, |dV/dt|, |d omega/dt|, climb
rate, flight-path angle and vertical acceleration (limits as given, ``kernel.GUARD``).  The
backup from the next state is verified exactly as it will be flown (same integers, same
floats), so the recursive-feasibility argument of :mod:`planner.engine.problem` holds and every
sample
passes :func:`planner.core.envelope.admissibility` and
:func:`planner.core.envelope.admissibility_3d`.
Delays, lost or stale messages only change which admissible option is preferred.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track
from planner.core.spec import MissionSpec
from planner.engine.problem import Agent, AgentReply, InfeasibleStartError, Problem, RunResult
from planner.problems.spherical_formation import output
from planner.problems.spherical_formation.kernel import (
    Limits,
    flyable_rate_band,
    rate_band,
    seq_ok,
)
from planner.problems.spherical_formation.network import (
    DelayedNetwork,
    StateMessage,
    spanning_tree_problems,
)
from planner.problems.spherical_formation.setup import (
    CONTROLLERS,
    LeaderState,
    SphereSetup,
    setup_from_spec,
)

FloatArray = NDArray[np.float64]

#: Grid units per backup ramp step (turn rate and climb rate).
GRID_UNITS = 64
#: Fraction of the climb limits the guidance uses (the backup never increases |c|).
CLIMB_FRACTION = 0.75
#: Longest backup tail accepted, samples.
MAX_TAIL = 5000


# the agent
# --------------------------------------------------------------------------------------------
@dataclass
class Option:
    """One step's option: next airspeed ``v`` (m/s), turn-rate and climb-rate grid units
    ``m``, ``n`` (see :class:`SphereAgent`)."""

    v: float
    m: int
    n: int


class SphereAgent(Agent[LeaderState]):
    """One vehicle: its air state, its orbit, its reference phase and its envelope.

    Reads only its own state, the leader (if it is a leader neighbour) and the messages the
    :class:`DelayedNetwork` has delivered to it.
    """

    #: re-verify the backup from the current state every step (tests; by recursive
    #: feasibility it was verified as the tail of the option committed last step)
    recheck_backup = False

    def __init__(self, index: int, setup: SphereSetup, network: DelayedNetwork) -> None:
        self.index = index
        self.setup = setup
        veh = setup.vehicles[index]
        self.vehicle = veh
        self.env = env = veh.envelope
        self.dt = dt = setup.dt
        self.lim = Limits(env, dt)
        self.net = network
        self.gains = setup.gains
        self.wind = setup.wind
        self.cn, self.ce, _ = setup.centre
        self.R = float(setup.orbit_radius[index])
        self.U = float(setup.orbit_up[index])
        self.star = float(setup.pattern[index])
        self.in_nbrs = [a for a, b in setup.edges if b == index and a >= 0]
        self.b = 1.0 if any(a == -1 and b == index for a, b in setup.edges) else 0.0
        self.omega0 = setup.leader_rate
        # grids: turn rate m * qw and climb rate n * qc; the backup removes M units per step
        self.cw = 0.95 * env.turn_accel_max_rps2 * dt
        self.qw = self.cw / GRID_UNITS
        self.cc = 0.5 * env.vertical_accel_max_mps2 * dt
        self.qc = self.cc / GRID_UNITS
        self.rate_lo, self.rate_hi = rate_band(setup)
        # air state
        ini = veh.initial
        self.n, self.e, self.u = ini.north_m, ini.east_m, ini.up_m
        self.h = ini.heading_rad
        self.v = ini.airspeed_mps
        self.m = 0
        self.nc = 0
        self.theta = math.atan2(self.e - self.ce, self.n - self.cn)
        self.psi_r = self.theta  # the reference starts at the vehicle (tracking error 0)
        self.ref_hist: list[float] = [self.psi_r]
        self.h_des_prev: float | None = None
        self.samples: list[tuple[float, ...]] = []
        self._pending: tuple[float, Option, list[Option]] | None = None
        self.option_counts = [0, 0, 0]
        #: the backup from the current state has been verified (set by :meth:`start_ok`)
        self.backup_verified = False
        self._record(0.0)

    # --- state helpers ---------------------------------------------------------------------
    @property
    def w(self) -> float:
        """Turn rate, rad/s."""
        return self.m * self.qw

    @property
    def c(self) -> float:
        """Climb rate, m/s."""
        return self.nc * self.qc

    def _record(self, t: float) -> None:
        wn, we = self.wind.at(self.u, t)
        self.samples.append(
            (
                t,
                self.n,
                self.e,
                self.u,
                self.h,
                self.v,
                self.w,
                self.c,
                self.theta,
                self.psi_r,
                wn,
                we,
            )
        )

    def backup_step(self, m: int, n: int) -> tuple[int, int]:
        """The backup law on the grids: |m| and |n| down by one ramp step (exact integers)."""
        m1 = (1 if m > 0 else -1) * max(abs(m) - GRID_UNITS, 0)
        n1 = (1 if n > 0 else -1) * max(abs(n) - GRID_UNITS, 0)
        return m1, n1

    def _tail_ok(self, opt: Option) -> bool:
        """Next sample ``opt`` and the backup from it admissible until straight and level."""
        steps = max(-(-abs(opt.m) // GRID_UNITS), -(-abs(opt.n) // GRID_UNITS))
        if steps > MAX_TAIL:
            return False
        j = np.arange(steps + 1, dtype=np.int64)
        mm = np.sign(opt.m) * np.maximum(abs(opt.m) - j * GRID_UNITS, 0)
        nn = np.sign(opt.n) * np.maximum(abs(opt.n) - j * GRID_UNITS, 0)
        v = np.empty(steps + 3)
        w = np.empty(steps + 3)
        c = np.empty(steps + 3)
        v[0], w[0], c[0] = self.v, self.w, self.c
        v[1:] = opt.v
        w[1:-1] = mm * self.qw
        c[1:-1] = nn * self.qc
        w[-1] = 0.0  # one more straight-and-level sample: the steady state
        c[-1] = 0.0
        return seq_ok(self.lim, v, w, c)

    # --- formation law ---------------------------------------------------------------------
    def phase_rate(self, shared: LeaderState, msgs: dict[int, StateMessage]) -> float:
        """The commanded phase rate (reference rate for ``delay_aware``), rad/s."""
        k = self.gains.k
        acc = 0.0
        if self.setup.controller == "delay_aware":
            for j in self.in_nbrs:
                msg = msgs.get(j)
                if msg is None or not math.isfinite(msg.psi_ref):
                    continue  # nothing (usable) heard yet
                own = self.ref_hist[msg.step]  # own reference at the neighbour's stamp
                acc += (own - self.star) - (msg.psi_ref - float(self.setup.pattern[j]))
            if self.b:
                acc += self.psi_r - self.star - shared.phase
        else:
            for j in self.in_nbrs:
                msg = msgs.get(j)
                if msg is None or not math.isfinite(msg.theta):
                    continue
                acc += (self.theta - self.star) - (msg.theta - float(self.setup.pattern[j]))
            if self.b:
                acc += self.theta - self.star - shared.phase
        rate = self.omega0 - k * acc
        if not math.isfinite(rate):
            return self.omega0
        return min(max(rate, self.rate_lo), self.rate_hi)

    def _air_wanted(
        self, n: float, e: float, u: float, t: float, rate: float
    ) -> tuple[float, float, float, float]:
        """Desired (air heading, horizontal airspeed, ground north, ground east velocity) at a
        position for phase rate ``rate`` (tangential + radial ground velocity minus wind)."""
        dn, de = n - self.cn, e - self.ce
        rho = math.hypot(dn, de)
        rn, re = (dn / rho, de / rho) if rho > 1e-9 else (1.0, 0.0)
        th = math.atan2(de, dn)
        if self.setup.controller == "delay_aware":
            err = float(wrap_pi(th - self.psi_r))
            rate = rate - self.gains.k_theta * err
        gt = self.R * rate
        gr = -self.gains.k_radial * (rho - self.R)
        cap = 0.25 * abs(gt)
        gr = min(max(gr, -cap), cap)
        gn = -re * gt + rn * gr
        ge = rn * gt + re * gr
        wn, we = self.wind.at(u, t)
        an, ae = gn - wn, ge - we
        return math.atan2(ae, an), math.hypot(an, ae), gn, ge

    def guidance(self, shared: LeaderState, rate: float) -> Option:
        """The guidance option (next sample's V, m, n)."""
        env = self.env
        dt = self.dt
        t = shared.t_s
        h_des, vh_des, gn, ge = self._air_wanted(self.n, self.e, self.u, t, rate)
        h_nxt, _, _, _ = self._air_wanted(self.n + gn * dt, self.e + ge * dt, self.u, t + dt, rate)
        w_ff = float(wrap_pi(h_nxt - h_des)) / dt
        eh = float(wrap_pi(h_des - self.h))
        alpha = 0.5 * env.turn_accel_max_rps2
        w_des = w_ff + math.copysign(
            min(self.gains.k_heading * abs(eh), math.sqrt(2 * alpha * abs(eh))), eh
        )
        # altitude: the sphere's circle
        eu = self.u - self.U
        c_cap = CLIMB_FRACTION * min(
            env.climb_rate_max_mps, env.v_min_mps * math.sin(env.flight_path_angle_max_rad)
        )
        az = 0.5 * env.vertical_accel_max_mps2
        c_des = -math.copysign(
            min(self.gains.k_up * abs(eu), math.sqrt(2 * az * abs(eu)), c_cap), eu
        )
        n1 = self.nc + int(min(max(round((c_des - self.c) / self.qc), -GRID_UNITS), GRID_UNITS))
        c1 = n1 * self.qc
        # speed: the wanted air speed, inside the band at the wanted turn rate
        v_des = math.sqrt(vh_des * vh_des + c1 * c1)
        w_lim = self.lim.turn_rate_max(max(self.v, env.v_min_mps))
        v_lo = self.lim.speed_min(min(abs(w_des), 0.9 * w_lim)) * 1.01
        v_des = min(max(v_des, v_lo), 0.99 * env.v_max_mps)
        dv = 0.95 * env.accel_max_mps2 * dt
        v1 = self.v + min(max(v_des - self.v, -dv), dv)
        # turn rate: rate limited and inside what the next speed allows
        w_cap = 0.98 * self.lim.turn_rate_max(v1) * math.sqrt(max(1.0 - (c1 / v1) ** 2, 0.0))
        w_des = min(max(w_des, -w_cap), w_cap)
        m1 = self.m + int(min(max(round((w_des - self.w) / self.qw), -GRID_UNITS), GRID_UNITS))
        return Option(v1, m1, n1)

    # --- Agent interface -------------------------------------------------------------------
    def evaluate(self, shared: LeaderState, candidates: FloatArray) -> AgentReply:
        """Choose this step's local option; accept every shared candidate iff the backup is
        admissible (the leader's state never changes this agent's feasibility)."""
        msgs = self.net.receive(self.index, shared.step)
        rate = self.phase_rate(shared, msgs)
        m_b, n_b = self.backup_step(self.m, self.nc)
        backup = Option(self.v, m_b, n_b)
        try:
            goal = self.guidance(shared, rate)
        except (ValueError, OverflowError, ZeroDivisionError):  # NaN/inf: nothing to prefer
            goal = backup
        held = Option(self.v, goal.m, goal.n)
        options = [goal, held, backup]
        chosen = 2  # the backup's tail was verified with the option committed last step
        for k, opt in enumerate(options[:2]):
            if math.isfinite(opt.v) and self._tail_ok(opt):
                chosen = k
                break
        ok_backup = self.backup_verified
        if self.recheck_backup or chosen == 2:
            ok_backup = ok_backup and self._tail_ok(backup)
        if not ok_backup:
            raise AssertionError(
                f"agent {self.index}: backup inadmissible at t={shared.t_s:.2f}: "
                "recursive feasibility broken"
            )
        self.option_counts[chosen] += 1
        self._pending = (rate, options[chosen], options)
        self.backup_verified = True  # whichever option is committed, its tail was checked
        return AgentReply(self.index, np.ones(candidates.shape[0], dtype=bool))

    def commit(self, shared: LeaderState, control: FloatArray) -> None:
        """Fly the chosen option for one step, record the sample and broadcast the state."""
        if self._pending is None:
            raise RuntimeError("commit without evaluate")
        rate, opt, _ = self._pending
        self._pending = None
        dt = self.dt
        t0, t1 = shared.t_s, shared.t_s + dt
        w0, c0, v0 = self.w, self.c, self.v
        vh0 = math.sqrt(max(v0 * v0 - c0 * c0, 0.0))
        wn0, we0 = self.wind.at(self.u, t0)
        gn0 = vh0 * math.cos(self.h) + wn0
        ge0 = vh0 * math.sin(self.h) + we0
        self.v, self.m, self.nc = opt.v, opt.m, opt.n
        w1, c1, v1 = self.w, self.c, self.v
        self.h += 0.5 * dt * (w0 + w1)
        self.u += 0.5 * dt * (c0 + c1)
        vh1 = math.sqrt(max(v1 * v1 - c1 * c1, 0.0))
        wn1, we1 = self.wind.at(self.u, t1)
        self.n += 0.5 * dt * (gn0 + vh1 * math.cos(self.h) + wn1)
        self.e += 0.5 * dt * (ge0 + vh1 * math.sin(self.h) + we1)
        th = math.atan2(self.e - self.ce, self.n - self.cn)
        self.theta += float(wrap_pi(th - self.theta))
        if self.setup.controller == "delay_aware":
            self.psi_r += rate * dt
        else:
            self.psi_r = self.theta
        self.ref_hist.append(self.psi_r)
        self._record(t1)
        k1 = shared.step + 1
        self.net.post(self.index, k1, StateMessage(self.index, k1, self.psi_r, self.theta).encode())

    def start_ok(self) -> bool:
        """The initial state has an admissible backup (straight and level at V)."""
        v = np.full(3, self.v)
        self.backup_verified = seq_ok(self.lim, v, np.zeros(3), np.zeros(3))
        return self.backup_verified

    def track(self) -> Track:
        """The recorded samples as a track (airspeed true, heading/turn rate air-relative)."""
        a = np.array(self.samples)
        return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], a[:, 6])

    def array(self) -> FloatArray:
        """(K, 12) samples: t, n, e, u, h, V, omega, c, theta, psi_r, wind n, wind e."""
        return np.array(self.samples)


# --------------------------------------------------------------------------------------------
class SphericalFormationProblem(Problem[LeaderState]):
    """Spherical formation tracking with delays and wind (see the module docstring)."""

    def __init__(self, setup: SphereSetup) -> None:
        self.setup = setup
        self.dt_s = setup.dt
        n = len(setup.vehicles)
        bad = spanning_tree_problems(n, setup.edges)
        if bad:
            names = ", ".join(setup.vehicles[i].id for i in bad)
            raise InfeasibleStartError(
                f"communication graph: the leader has no directed path to {names} (the graph "
                "must contain a spanning tree rooted at the leader)"
            )
        if setup.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got {setup.controller!r}")
        lo, hi = rate_band(setup)
        if not lo < setup.leader_rate < hi:
            f_lo, f_hi = flyable_rate_band(setup)
            raise InfeasibleStartError(
                f"leader rate {math.degrees(setup.leader_rate):.4g} deg/s: every vehicle can "
                f"fly its orbit only for |rate| in [{math.degrees(f_lo):.4g}, "
                f"{math.degrees(f_hi):.4g}] deg/s (airspeed band, stall at the orbit's load "
                f"factor, wind up to its bound), with a margin of "
                f"{100 * setup.gains.rate_band:g} % for the formation to converge"
            )
        for i, r in enumerate(setup.orbit_radius):
            env = setup.vehicles[i].envelope
            if r < 2.0 * env.r_min_m:
                raise InfeasibleStartError(
                    f"vehicle {setup.vehicles[i].id!r}: orbit radius {r:.1f} m is below twice its "
                    f"r_min ({env.r_min_m:g} m): no room for wind and joining"
                )
        self.agents: list[SphereAgent] = []

    def initial_shared(self) -> LeaderState:
        """The leader at t = 0."""
        return LeaderState(0, 0.0, self.setup.leader_phase)

    def make_agents(self) -> list[Agent[LeaderState]]:
        """One :class:`SphereAgent` per vehicle on a fresh :class:`DelayedNetwork`."""
        s = self.setup
        n = len(s.vehicles)
        out_edges: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        e_idx = 0
        for a, b in s.edges:
            if a >= 0:
                out_edges[a].append((b, e_idx))
                e_idx += 1
        self.network = DelayedNetwork(s.dt, s.delay, out_edges, n)
        agents = [SphereAgent(i, s, self.network) for i in range(n)]
        for a in agents:
            if not a.start_ok():
                raise InfeasibleStartError(
                    f"vehicle {a.vehicle.id!r}: straight and level flight at its initial "
                    f"airspeed {a.v:g} m/s is not admissible: no backup"
                )
            self.network.post(a.index, 0, StateMessage(a.index, 0, a.psi_r, a.theta).encode())
        self.agents = agents
        return list(agents)

    def candidates(self, shared: LeaderState) -> FloatArray:
        """One shared candidate, the leader's backup: keep its rate (d Omega_0/dt = 0)."""
        return np.zeros((1, 1))

    def team_cost(self, shared: LeaderState, candidates: FloatArray) -> FloatArray:
        """No team preference between candidates (there is one)."""
        return np.zeros(candidates.shape[0])

    def advance(self, shared: LeaderState, control: FloatArray) -> LeaderState:
        """The leader one step later (psi_0 exact from the step count)."""
        k = shared.step + 1
        return LeaderState(
            k, k * self.dt_s, self.setup.leader_phase + self.setup.leader_rate * k * self.dt_s
        )

    def finished(self, shared: LeaderState, step: int) -> bool:
        """Time up."""
        return shared.t_s >= self.setup.duration - 1e-9

    # --- results ---------------------------------------------------------------------------
    def metrics(self, result: RunResult[LeaderState]) -> dict[str, Any]:
        """Formation, leader, sphere and orbit errors over time (see docs/plan-format.md)."""
        return output.formation_metrics(
            self.setup, [a for a in result.agents if isinstance(a, SphereAgent)]
        )

    def to_plan(
        self, result: RunResult[LeaderState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """The plan with the extras ``spherical`` (geometry, graph, delays, errors), ``wind``
        (the mission's field, for ``skyform verify``), ``traffic`` and ``planning``
        (:func:`output.sphere_plan`)."""
        agents = [a for a in result.agents if isinstance(a, SphereAgent)]
        return output.sphere_plan(self, agents, result, planning)


def build_spherical_formation(spec: MissionSpec) -> SphericalFormationProblem:
    """MissionSpec (type ``spherical_formation``) -> problem."""
    return SphericalFormationProblem(setup_from_spec(spec))
