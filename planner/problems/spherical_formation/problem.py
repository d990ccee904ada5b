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
rate, flight-path angle and vertical acceleration (limits as given, :data:`GUARD`).  The
backup from the next state is verified exactly as it will be flown (same integers, same
floats), so the recursive-feasibility argument of :mod:`planner.engine.problem` holds and every
sample
passes :func:`planner.core.envelope.admissibility` and
:func:`planner.core.envelope.admissibility_3d`.
Delays, lost or stale messages only change which admissible option is preferred.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.plan import Plan, Track, VehiclePlan, closest_approach
from planner.core.spec import MissionSpec, VehicleSpec
from planner.core.wind import WindField
from planner.engine.problem import Agent, AgentReply, InfeasibleStartError, Problem, RunResult

FloatArray = NDArray[np.float64]

#: Relative shrink of every limit in the agents' checks.  0: the checks are deterministic (the
#: backup is re-verified from the same floats), and the margins they accept differ from those
#: of :func:`planner.core.envelope.admissibility` only by the rounding of equivalent formulas
#: (~1e-15 relative), far inside its 1e-9 tolerance; a vehicle may start at exactly v_min.
GUARD = 0.0
#: The name of the virtual leader in ``communication.edges``.
LEADER = "leader"
#: Controllers: the seed's delay-aware design and the delay-free comparison.
CONTROLLERS = ("delay_aware", "delay_free")
#: Grid units per backup ramp step (turn rate and climb rate).
GRID_UNITS = 64
#: Fraction of the climb limits the guidance uses (the backup never increases |c|).
CLIMB_FRACTION = 0.75
#: Longest backup tail accepted, samples.
MAX_TAIL = 5000


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


# --------------------------------------------------------------------------------------------
# communication
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DelayModel:
    """Per-edge time-varying delays ``tau_e(t) = lo + (hi - lo) (1 + sin(2 pi t / P_e +
    phi_e)) / 2`` with per-edge period ``P_e`` in ``[0.7, 1.3] period_s`` and phase ``phi_e``
    drawn from ``seed``.  Bounded (``lo <= tau <= hi``) with ``|tau'| <= pi (hi - lo) /
    (0.7 period_s)`` (seed Assumption 2).

    Attributes:
        min_s, max_s: delay bounds, s.
        period_s: nominal period of the variation, s.
        seed: random seed of the per-edge periods and phases.
    """

    min_s: float = 0.0
    max_s: float = 1.0
    period_s: float = 7.0
    seed: int = 0

    def edge_params(self, n_edges: int) -> tuple[FloatArray, FloatArray]:
        """(periods, phases) of ``n_edges`` edges (deterministic in ``seed``)."""
        rng = np.random.default_rng(self.seed)
        periods = self.period_s * rng.uniform(0.7, 1.3, n_edges)
        phases = rng.uniform(0.0, 2.0 * math.pi, n_edges)
        return periods, phases

    def delay(self, period: float, phase: float, t_s: float) -> float:
        """tau_e(t), s."""
        s = 0.5 * (1.0 + math.sin(2.0 * math.pi * t_s / period + phase))
        return self.min_s + (self.max_s - self.min_s) * s


@dataclass(frozen=True)
class StateMessage:
    """What a vehicle broadcasts to its out-neighbours each sample.

    Attributes:
        sender: agent index.
        step: sample index of the time stamp (``t = step * dt``).
        psi_ref: the sender's reference phase at the stamp, rad (unwrapped).
        theta: the sender's phase at the stamp, rad (unwrapped).
    """

    sender: int
    step: int
    psi_ref: float
    theta: float

    FORMAT = "<HIdd"

    def encode(self) -> bytes:
        """Wire form: uint16 sender, uint32 step, two float64."""
        return struct.pack(self.FORMAT, self.sender, self.step, self.psi_ref, self.theta)

    @classmethod
    def decode(cls, data: bytes) -> StateMessage:
        """Inverse of :meth:`encode`."""
        s, k, p, th = struct.unpack(cls.FORMAT, data)
        return cls(s, k, p, th)


@dataclass
class DelayedNetwork:
    """Delivers encoded :class:`StateMessage` bytes along the graph's edges with delays.

    A message posted at sample ``k`` on edge ``e`` arrives at sample
    ``k + ceil(tau_e(k dt) / dt)``; :meth:`receive` returns, per in-neighbour, the newest
    message (largest stamp) that has arrived by then.  Counts messages and bytes.
    """

    dt: float
    model: DelayModel
    out_edges: list[list[tuple[int, int]]]  # per sender: (receiver, edge index)
    n_agents: int
    messages: int = 0
    bytes: int = 0
    _queues: list[list[tuple[int, int, bytes]]] = field(default_factory=list)
    _latest: list[dict[int, tuple[int, bytes]]] = field(default_factory=list)
    _periods: FloatArray = field(default_factory=lambda: np.zeros(0))
    _phases: FloatArray = field(default_factory=lambda: np.zeros(0))
    max_age_steps: int = 0

    def __post_init__(self) -> None:
        n_e = sum(len(x) for x in self.out_edges)
        self._periods, self._phases = self.model.edge_params(n_e)
        self._queues = [[] for _ in range(self.n_agents)]
        self._latest = [{} for _ in range(self.n_agents)]

    def delay_steps(self, edge: int, step: int) -> int:
        """The delay of a message posted at ``step`` on ``edge``, in samples."""
        tau = self.model.delay(
            float(self._periods[edge]), float(self._phases[edge]), step * self.dt
        )
        return max(0, math.ceil(tau / self.dt - 1e-9))

    def post(self, sender: int, step: int, payload: bytes) -> None:
        """Send ``payload`` (stamped ``step``) from ``sender`` to each of its out-neighbours."""
        for recv, e in self.out_edges[sender]:
            self._queues[recv].append((step + self.delay_steps(e, step), step, payload))
            self.messages += 1
            self.bytes += len(payload)

    def receive(self, receiver: int, step: int) -> dict[int, StateMessage]:
        """Newest arrived message per in-neighbour of ``receiver`` at sample ``step``."""
        q = self._queues[receiver]
        latest = self._latest[receiver]
        keep = []
        for arr, stamp, payload in q:
            if arr <= step:
                msg = StateMessage.decode(payload)
                old = latest.get(msg.sender)
                if old is None or stamp > old[0]:
                    latest[msg.sender] = (stamp, payload)
            else:
                keep.append((arr, stamp, payload))
        self._queues[receiver] = keep
        out = {}
        for s, (stamp, payload) in latest.items():
            out[s] = StateMessage.decode(payload)
            self.max_age_steps = max(self.max_age_steps, step - stamp)
        return out


def spanning_tree_problems(n: int, edges: Sequence[tuple[int, int]]) -> list[int]:
    """Vehicles (indices) the leader (index -1) cannot reach along the directed ``edges``
    ``(from, to)``: empty when the graph contains a spanning tree rooted at the leader."""
    out: dict[int, list[int]] = {}
    for a, b in edges:
        out.setdefault(a, []).append(b)
    seen = {-1}
    todo = [-1]
    while todo:
        x = todo.pop()
        for y in out.get(x, []):
            if y not in seen:
                seen.add(y)
                todo.append(y)
    return [i for i in range(n) if i not in seen]


# --------------------------------------------------------------------------------------------
# setup
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Gains:
    """Formation and guidance gains (SI).

    Attributes:
        k: consensus gain of the phase references, 1/s.
        k_theta: phase tracking gain, 1/s.
        k_radial: radial (orbit) error gain, 1/s.
        k_heading: heading error gain, 1/s.
        k_up: altitude (sphere) error gain, 1/s.
        rate_band: largest relative deviation of a reference phase rate from Omega_0.
    """

    k: float = 0.1
    k_theta: float = 0.03
    k_radial: float = 0.1
    k_heading: float = 0.5
    k_up: float = 0.05
    rate_band: float = 0.15


@dataclass(frozen=True)
class SphereSetup:
    """Everything the spherical formation problem needs, SI.

    Attributes:
        name, origin: mission name and origin.
        vehicles: vehicle specs, mission order.
        centre: sphere centre (north, east, up), m.
        radius: sphere radius, m.
        polar: (N,) polar angle (latitude) of each vehicle's orbit, rad.
        pattern: (N,) formation phases psi*_i, rad.
        leader_phase: psi_0(0), rad.
        leader_rate: Omega_0, rad/s (positive = clockwise seen from above = right turns).
        edges: (from, to) index pairs, the leader is -1.
        delay: the delay model.
        controller: one of :data:`CONTROLLERS`.
        gains: the gains.
        wind: the wind field.
        dt: sample period, s.
        duration: planned time, s.
        min_separation: smallest 3-D distance the plan must keep between any two vehicles,
            between samples too (0: not checked), m.
    """

    name: str
    origin: dict[str, float]
    vehicles: tuple[VehicleSpec, ...]
    centre: tuple[float, float, float]
    radius: float
    polar: FloatArray
    pattern: FloatArray
    leader_phase: float
    leader_rate: float
    edges: tuple[tuple[int, int], ...]
    delay: DelayModel
    controller: str
    gains: Gains
    wind: WindField
    dt: float
    duration: float
    min_separation: float = 0.0

    @property
    def orbit_radius(self) -> FloatArray:
        """R_i = rho cos phi_i, m."""
        return self.radius * np.cos(self.polar)

    @property
    def orbit_up(self) -> FloatArray:
        """U_i = C_up + rho sin phi_i, m."""
        return self.centre[2] + self.radius * np.sin(self.polar)


@dataclass(frozen=True)
class LeaderState:
    """The shared virtual state: the virtual leader at one sample.

    Attributes:
        step: sample index.
        t_s: time, s.
        phase: psi_0, rad (unwrapped).
    """

    step: int
    t_s: float
    phase: float


class _Limits:
    """One envelope's limits, guarded (shrunk by :data:`GUARD`), as floats."""

    def __init__(self, env: Envelope, dt: float) -> None:
        g1 = 1.0 - GUARD
        self.env = env
        self.vmin = env.v_min_mps * (1.0 + GUARD)
        self.vmax = env.v_max_mps * g1
        self.svs4 = (env.stall_margin * env.v_stall_mps) ** 4 * (1.0 + GUARD)
        self.g = env.g_mps2
        self.gtan = env.g_mps2 * math.tan(env.bank_max_rad) * g1
        self.rmin = env.r_min_m * (1.0 + GUARD)
        self.dv = env.accel_max_mps2 * dt * g1
        self.dw = env.turn_accel_max_rps2 * dt * g1
        self.climb = env.climb_rate_max_mps * g1
        self.sfpa = math.sin(env.flight_path_angle_max_rad) * g1
        self.dc = env.vertical_accel_max_mps2 * dt * g1
        self.dt = dt
        self._vs = env.stall_margin * env.v_stall_mps

    def turn_rate_max(self, v: float) -> float:
        """Scalar :meth:`Envelope.turn_rate_max` (unguarded), rad/s."""
        env = self.env
        if not env.v_min_mps <= v <= env.v_max_mps:
            return 0.0
        w = min(self.g * math.tan(env.bank_max_rad) / v, v / env.r_min_m)
        if self._vs > 0:
            n_max = (v / self._vs) ** 2
            w = min(w, self.g * math.sqrt(max(n_max * n_max - 1.0, 0.0)) / v)
        return w

    def speed_min(self, w: float) -> float:
        """Scalar :meth:`Envelope.speed_min` (unguarded), m/s."""
        vs4 = self._vs**4
        a = vs4 * w * w / self.g**2
        v_stall = math.sqrt(0.5 * (a + math.sqrt(a * a + 4 * vs4)))
        return max(self.env.v_min_mps, v_stall, self.env.r_min_m * abs(w))


def _seq_ok(lim: _Limits, v: FloatArray, w: FloatArray, c: FloatArray) -> bool:
    """Samples 1.. of (v, w, c) admissible against their predecessors (only + - * / sqrt:
    the same numbers whatever the array length).  The stall floor uses the larger of the level
    load factor and an upper bound of the 3-D one (|gamma'| <= |d sin gamma| / (dt min cos))."""
    v1, w1, c1 = v[1:], w[1:], c[1:]
    s = c / v
    cg = np.sqrt(1.0 - s * s)
    cg1 = cg[1:]
    aw = np.abs(w1)
    vw = v1 * aw
    ig = 1.0 / lim.g
    gdot = np.abs(s[1:] - s[:-1]) / (lim.dt * np.minimum(cg1, cg[:-1]))
    vh = v1 * cg1
    n2 = np.maximum(1.0 + (vw * ig) ** 2, (vh * aw * ig) ** 2 + (cg1 + v1 * gdot * ig) ** 2)
    v2 = v1 * v1
    ac1 = np.abs(c1)
    ok = (v1 >= lim.vmin) & (v1 <= lim.vmax) & (v2 * v2 >= lim.svs4 * np.sqrt(n2))
    ok &= (vw <= lim.gtan) & (aw * lim.rmin <= vh) & (ac1 <= lim.climb) & (ac1 <= v1 * lim.sfpa)
    ok &= np.abs(v1 - v[:-1]) <= lim.dv
    ok &= np.abs(w1 - w[:-1]) <= lim.dw
    ok &= np.abs(c1 - c[:-1]) <= lim.dc
    return bool(ok.all())


# --------------------------------------------------------------------------------------------
# the agent
# --------------------------------------------------------------------------------------------
@dataclass
class _Option:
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
        self.lim = _Limits(env, dt)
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
        self._pending: tuple[float, _Option, list[_Option]] | None = None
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

    def _tail_ok(self, opt: _Option) -> bool:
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
        return _seq_ok(self.lim, v, w, c)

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
            err = _wrap(th - self.psi_r)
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

    def guidance(self, shared: LeaderState, rate: float) -> _Option:
        """The guidance option (next sample's V, m, n)."""
        env = self.env
        dt = self.dt
        t = shared.t_s
        h_des, vh_des, gn, ge = self._air_wanted(self.n, self.e, self.u, t, rate)
        h_nxt, _, _, _ = self._air_wanted(self.n + gn * dt, self.e + ge * dt, self.u, t + dt, rate)
        w_ff = _wrap(h_nxt - h_des) / dt
        eh = _wrap(h_des - self.h)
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
        return _Option(v1, m1, n1)

    # --- Agent interface -------------------------------------------------------------------
    def evaluate(self, shared: LeaderState, candidates: FloatArray) -> AgentReply:
        """Choose this step's local option; accept every shared candidate iff the backup is
        admissible (the leader's state never changes this agent's feasibility)."""
        msgs = self.net.receive(self.index, shared.step)
        rate = self.phase_rate(shared, msgs)
        m_b, n_b = self.backup_step(self.m, self.nc)
        backup = _Option(self.v, m_b, n_b)
        try:
            goal = self.guidance(shared, rate)
        except (ValueError, OverflowError, ZeroDivisionError):  # NaN/inf: nothing to prefer
            goal = backup
        held = _Option(self.v, goal.m, goal.n)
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
        self.theta += _wrap(th - self.theta)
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
        self.backup_verified = _seq_ok(self.lim, v, np.zeros(3), np.zeros(3))
        return self.backup_verified

    def track(self) -> Track:
        """The recorded samples as a track (airspeed true, heading/turn rate air-relative)."""
        a = np.array(self.samples)
        return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5], a[:, 6])

    def array(self) -> FloatArray:
        """(K, 12) samples: t, n, e, u, h, V, omega, c, theta, psi_r, wind n, wind e."""
        return np.array(self.samples)


# --------------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------------
def flyable_rate_band(setup: SphereSetup) -> tuple[float, float]:
    """[lo, hi] of |Omega| every vehicle can fly on its orbit: tangential ground speed
    R_i |Omega| with every wind up to the field's bound, inside the airspeed band (2 % inside
    v_max) at the orbit's air turn rate (2 % above its stall-with-load-factor speed), rad/s."""
    lo, hi = 0.0, math.inf
    o0 = abs(setup.leader_rate)
    g_band = 1.0 + setup.gains.rate_band
    for i, veh in enumerate(setup.vehicles):
        env = veh.envelope
        r = float(setup.orbit_radius[i])
        up = float(setup.orbit_up[i])
        wmax = setup.wind.bound(min(up, veh.initial.up_m), max(up, veh.initial.up_m))
        g_hi = r * o0 * g_band
        # air turn rate on a ground circle: at most (Vg^2 / R + |dw/dt|) / (Vg - W)
        a_lo = max(r * o0 * (2.0 - g_band) - wmax, 1e-3)
        w_need = (g_hi * g_hi / r + setup.wind.max_rate()) / a_lo
        v_lo = float(env.speed_min(w_need)) * 1.02
        v_hi = 0.98 * env.v_max_mps
        lo = max(lo, (v_lo + wmax) / r)
        hi = min(hi, (v_hi - wmax) / r)
    return lo, hi


def rate_band(setup: SphereSetup) -> tuple[float, float]:
    """[lo, hi] of the reference phase rates (signed like Omega_0): the flyable band
    (:func:`flyable_rate_band`) intersected with Omega_0 (1 -+ rate_band)."""
    o0 = abs(setup.leader_rate)
    f_lo, f_hi = flyable_rate_band(setup)
    lo = max(f_lo, o0 * (1.0 - setup.gains.rate_band))
    hi = min(f_hi, o0 * (1.0 + setup.gains.rate_band))
    sign = 1.0 if setup.leader_rate >= 0 else -1.0
    return (lo * sign, hi * sign) if sign > 0 else (hi * sign, lo * sign)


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
        return formation_metrics(
            self.setup, [a for a in result.agents if isinstance(a, SphereAgent)]
        )

    def to_plan(
        self, result: RunResult[LeaderState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """The plan with the extras ``spherical`` (geometry, graph, delays, errors), ``wind``
        (the mission's field, for ``skyform verify``), ``traffic`` and ``planning``."""
        s = self.setup
        agents = [a for a in result.agents if isinstance(a, SphereAgent)]
        vplans = [
            VehiclePlan(a.vehicle.id, a.vehicle.sysid, a.vehicle.airframe, a.env, a.track())
            for a in agents
        ]
        ids = [v.id for v in s.vehicles]
        name = [LEADER, *ids]
        met = formation_metrics(s, agents)
        tr = [v.track for v in vplans]
        ap = closest_approach(
            tr[0].t_s,
            np.stack([x.north_m for x in tr], 1),
            np.stack([x.east_m for x in tr], 1),
            np.stack([x.up_m for x in tr], 1),
        )
        if ap.lower_bound_m < s.min_separation:
            a, b = ap.bound_between
            raise InfeasibleStartError(
                f"vehicles {ids[a]!r} and {ids[b]!r} come within {ap.lower_bound_m:.1f} m of "
                f"each other (min_separation_m {s.min_separation:g}; closest sampled pair "
                f"{ids[ap.between[0]]!r}/{ids[ap.between[1]]!r}: {ap.distance_m:.1f} m at "
                f"t = {ap.t_s:.1f} s): space the orbits further apart in altitude or phase"
            )
        climb = {a.vehicle.id: a.array()[:, 7].tolist() for a in agents}
        extras: dict[str, Any] = {
            "spherical": {
                "centre": {"north_m": s.centre[0], "east_m": s.centre[1], "up_m": s.centre[2]},
                "radius_m": s.radius,
                "orbits": {
                    ids[i]: {
                        "polar_rad": float(s.polar[i]),
                        "radius_m": float(s.orbit_radius[i]),
                        "up_m": float(s.orbit_up[i]),
                        "phase_rad": float(s.pattern[i]),
                    }
                    for i in range(len(ids))
                },
                "leader": {"phase_rad": s.leader_phase, "rate_rps": s.leader_rate},
                "edges": [[name[a + 1], name[b + 1]] for a, b in s.edges],
                "delay": {
                    "min_s": s.delay.min_s,
                    "max_s": s.delay.max_s,
                    "period_s": s.delay.period_s,
                    "seed": s.delay.seed,
                    "max_age_s": self.network.max_age_steps * s.dt,
                },
                "controller": s.controller,
                "min_separation": {
                    "distance_m": ap.distance_m,
                    "between": [ids[k] for k in ap.between] if ap.between[0] >= 0 else [],
                    "t_s": ap.t_s,
                    "lower_bound_m": ap.lower_bound_m,
                    "required_m": s.min_separation,
                },
                "climb_rate_mps": climb,
                "option_counts": {
                    a.vehicle.id: dict(
                        zip(("guidance", "speed_held", "backup"), a.option_counts, strict=True)
                    )
                    for a in agents
                },
                **met,
            },
            "traffic": {
                "steps": result.traffic.steps,
                "network_messages": self.network.messages,
                "network_bytes": self.network.bytes,
                "network_messages_per_step": self.network.messages / max(len(result.choices), 1),
            },
        }
        w = s.wind
        if not w.steady:
            # `skyform verify` recomputes the field at every sample (altitude and time)
            extras["wind"] = {
                "north_mps": w.north_mps,
                "east_mps": w.east_mps,
                "variation": [list(v) for v in w.variation],
                "gradient": None if w.gradient is None else list(w.gradient),
            }
        elif w.north_mps or w.east_mps:
            extras["wind"] = {"north_mps": w.north_mps, "east_mps": w.east_mps}
        if planning:
            extras["planning"] = dict(planning)
        return Plan(s.name, dict(s.origin), s.dt, vplans, extras)


def formation_metrics(setup: SphereSetup, agents: Sequence[SphereAgent]) -> dict[str, Any]:
    """Errors over time: ``formation_error_rad`` (largest |relative phase error| over all
    vehicle pairs), ``leader_error_rad`` (largest |theta_i - psi*_i - psi_0|), ``sphere_error``
    (largest |lambda_i| = |1 - |p_i - C| / rho|, seed eq. 1), ``orbit_error_m`` (largest
    horizontal distance to the orbit circle) and ``altitude_error_m``; each as a 1 Hz series
    and summary figures (final = the largest over the last 20 % of the plan)."""
    arrs = [a.array() for a in agents]
    t = arrs[0][:, 0]
    theta = np.stack([x[:, 8] for x in arrs])
    star = setup.pattern[:, None]
    rel = theta - star
    n = len(agents)
    form = np.zeros(t.size)
    for i in range(n):
        for j in range(i + 1, n):
            d = (rel[i] - rel[j] + np.pi) % (2 * np.pi) - np.pi
            form = np.maximum(form, np.abs(d))
    psi0 = setup.leader_phase + setup.leader_rate * t
    lead = np.max(np.abs((rel - psi0[None] + np.pi) % (2 * np.pi) - np.pi), axis=0)
    cn, ce, cu = setup.centre
    pn = np.stack([x[:, 1] for x in arrs]) - cn
    pe = np.stack([x[:, 2] for x in arrs]) - ce
    pu = np.stack([x[:, 3] for x in arrs])
    lam = np.max(np.abs(1.0 - np.sqrt(pn**2 + pe**2 + (pu - cu) ** 2) / setup.radius), axis=0)
    orb = np.max(np.abs(np.hypot(pn, pe) - setup.orbit_radius[:, None]), axis=0)
    alt = np.max(np.abs(pu - setup.orbit_up[:, None]), axis=0)
    step = max(1, round(1.0 / setup.dt))
    tail = slice(int(0.8 * t.size), None)

    def summary(x: FloatArray) -> dict[str, float]:
        return {"initial": float(x[0]), "max": float(np.max(x)), "final": float(np.max(x[tail]))}

    return {
        "errors": {
            "t_s": t[::step].tolist(),
            "formation_error_rad": form[::step].tolist(),
            "leader_error_rad": lead[::step].tolist(),
            "sphere_error": lam[::step].tolist(),
            "orbit_error_m": orb[::step].tolist(),
            "altitude_error_m": alt[::step].tolist(),
        },
        "summary": {
            "formation_error_rad": summary(form),
            "leader_error_rad": summary(lead),
            "sphere_error": summary(lam),
            "orbit_error_m": summary(orb),
            "altitude_error_m": summary(alt),
        },
    }


# --------------------------------------------------------------------------------------------
# construction
# --------------------------------------------------------------------------------------------
def setup_from_spec(spec: MissionSpec, controller: str | None = None) -> SphereSetup:
    """SphereSetup of a validated mission (``type: spherical_formation``, SI task dict).

    ``controller`` overrides the mission's (for the delay comparison)."""
    t = spec.task
    ids = [v.id for v in spec.vehicles]
    index = {vid: i for i, vid in enumerate(ids)}
    index[LEADER] = -1
    sph = t["sphere"]
    orbits = t["orbits"]
    comm = t["communication"]
    d = comm.get("delay") or {}
    gains = Gains(**(t.get("gains") or {}))
    return SphereSetup(
        name=spec.name,
        origin=dict(spec.origin),
        vehicles=tuple(spec.vehicles),
        centre=(float(sph["north_m"]), float(sph["east_m"]), float(sph["up_m"])),
        radius=float(sph["radius_m"]),
        polar=np.array([orbits[v]["polar_rad"] for v in ids], dtype=float),
        pattern=np.array([orbits[v]["phase_rad"] for v in ids], dtype=float),
        leader_phase=float(t["leader"]["phase_rad"]),
        leader_rate=float(t["leader"]["rate_rps"]),
        edges=tuple((index[a], index[b]) for a, b in comm["edges"]),
        delay=DelayModel(
            float(d.get("min_s", 0.0)),
            float(d.get("max_s", 1.0)),
            float(d.get("period_s", 7.0)),
            int(d.get("seed", 0)),
        ),
        controller=controller or str(t.get("controller", "delay_aware")),
        gains=gains,
        wind=WindField.from_spec(spec.wind),
        dt=float(t["dt_s"]),
        duration=float(t["duration_max_s"]),
        min_separation=float(t.get("min_separation_m", 0.0)),
    )


def build_spherical_formation(spec: MissionSpec) -> SphericalFormationProblem:
    """MissionSpec (type ``spherical_formation``) -> problem."""
    return SphericalFormationProblem(setup_from_spec(spec))


# --------------------------------------------------------------------------------------------
# workloads (tests and benchmarks/ call this)
# --------------------------------------------------------------------------------------------
def sphere_spec(
    n: int,
    airframe_name: str = "c172p",
    radius_m: float = 1200.0,
    polar_deg: Sequence[float] = (30.0, 15.0, 0.0, -15.0),
    wind: Any = None,
    controller: str = "delay_aware",
    duration_s: float = 300.0,
    dt_s: float = 0.1,
    delay_max_s: float = 1.0,
    phase_error_deg: float = 20.0,
    up_offset_m: float = 60.0,
    rate_dps: float | None = None,
    seed: int = 0,
) -> MissionSpec:
    """A spherical formation of ``n`` identical airframes: orbit ``k`` at ``polar_deg[k % L]``,
    the vehicles sharing an orbit evenly spread in phase, a chain graph ``leader -> u0 -> u1 ->
    ...`` plus ``u_{n-1} -> u1`` (a directed cycle), delays in ``[0, delay_max_s]``.  Vehicles
    start on their orbit circle (horizontally) with phase errors up to ``phase_error_deg``,
    ``up_offset_m`` below or above their orbit altitude, flying the tangent at the leader rate.
    ``wind``: a :class:`planner.core.spec.WindSpec` or None."""
    from planner.core.airframes import airframe
    from planner.core.spec import InitialState, VehicleSpec

    af = airframe(airframe_name)
    rng = np.random.default_rng(seed)
    levels = len(polar_deg)
    per_level = [sum(1 for k in range(n) if k % levels == lv) for lv in range(levels)]
    centre = (0.0, 0.0, 1200.0)
    field_ = WindField.from_spec(wind)
    cos_p = np.cos(np.radians(np.asarray(polar_deg, dtype=float)))
    if rate_dps is None:
        # the middle of the feasible ground-speed band of the largest and smallest orbits
        wmax = field_.bound(0.0, 3000.0)
        lo = (af.envelope.v_min_mps * 1.15 + wmax) / (radius_m * float(np.min(cos_p)))
        hi = (af.envelope.v_max_mps * 0.9 - wmax) / (radius_m * float(np.max(cos_p)))
        rate = 0.5 * (lo + hi)
    else:
        rate = math.radians(rate_dps)
    vehicles = []
    orbits: dict[str, dict[str, float]] = {}
    for k in range(n):
        lv = k % levels
        slot = k // levels
        phi = math.radians(polar_deg[lv])
        star = 2.0 * math.pi * slot / per_level[lv]
        r = radius_m * math.cos(phi)
        up = centre[2] + radius_m * math.sin(phi)
        th = star + math.radians(phase_error_deg) * float(rng.uniform(-1.0, 1.0))
        pn, pe = centre[0] + r * math.cos(th), centre[1] + r * math.sin(th)
        gt = r * rate
        gn, ge = -math.sin(th) * gt, math.cos(th) * gt
        wn, we = field_.at(up, 0.0)
        an, ae = gn - wn, ge - we
        vid = f"u{k}"
        orbits[vid] = {"polar_rad": phi, "phase_rad": star}
        vehicles.append(
            VehicleSpec(
                id=vid,
                sysid=1 + k % 254,
                airframe=airframe_name,
                envelope=af.envelope,
                initial=InitialState(
                    pn,
                    pe,
                    up + (up_offset_m if k % 2 else -up_offset_m),
                    math.atan2(ae, an),
                    math.hypot(an, ae),
                ),
                link=f"udpout:127.0.0.1:{20000 + k}",
            )
        )
    edges = [[LEADER, "u0"]] + [[f"u{k}", f"u{k + 1}"] for k in range(n - 1)]
    if n > 2:
        edges.append([f"u{n - 1}", "u1"])
    task = {
        "type": "spherical_formation",
        "dt_s": dt_s,
        "duration_max_s": duration_s,
        "sphere": {
            "north_m": centre[0],
            "east_m": centre[1],
            "up_m": centre[2],
            "radius_m": radius_m,
        },
        "leader": {"phase_rad": 0.0, "rate_rps": rate},
        "orbits": orbits,
        "communication": {
            "edges": edges,
            "delay": {"min_s": 0.0, "max_s": delay_max_s, "period_s": 7.0, "seed": seed},
        },
        "controller": controller,
    }
    return MissionSpec(
        name=f"sphere_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=wind,
        task=task,
    )
