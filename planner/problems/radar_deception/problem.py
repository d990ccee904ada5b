"""Radar deception: N UAVs make N radars see one phantom aircraft (seed 000, ch. II and V).

Geometry (3-D, local north/east/up).  Radar ``i`` sits at ``R_i``; the phantom ``P`` is a virtual
aircraft flying level at constant altitude with speed ``V``, heading ``psi`` and turn rate ``U``.
UAV ``i`` is *constructed* on the line of sight (LOS), between its radar and the phantom::

    p_i = R_i + lam_i (P - R_i),             0 < lam_i < 1
    p_i' = lam_i' D_i + lam_i P'             D_i = P - R_i, P' = V (cos psi, sin psi, 0)
    p_i'' = lam_i'' D_i + 2 lam_i' P' + lam_i P''     P'' = V' T + V U N

so the LOS residual is zero up to rounding.  The UAV's airspeed is ``|p_i'|`` (3-D), its climb
rate ``lam_i' D_i,up``, its heading and turn rate those of the horizontal velocity:
``omega_i = (v_N a_E - v_E a_N) / (v_N^2 + v_E^2)``.  With ``lam_i' = 0`` the UAV flies parallel
to the phantom at ``lam_i V``: then ``r_i/R_i = lam_i = V_i/V``, the seed's straightened state
(ch. II.B, Fig. 7/18), which is admissible forever when the phantom flies straight and
``lam_i V`` is inside the UAV's speed band.

Controls.  Shared (the phantom's): the rates ``(V', U')`` held over one step, so ``V`` and ``U``
are continuous (piecewise linear) and the UAV headings never jump.  Local (agent ``i``'s): the
*jerk* ``d^3 lam_i / dt^3 = j J_i``, ``j`` in {-1, 0, +1}, held over one step and chosen after
the team's decision.  One derivative more than the phantom's because ``omega_i`` contains
``lam_i'' D_i``: a piecewise-constant ``lam_i''`` would make every UAV's turn rate jump by
``d(lam'') |D_i| / V_i`` at each sample (0.015 rad/s in the seed geometry, more than a whole
sample's turn-acceleration budget); with ``lam_i''`` continuous only the phantom's ``V'`` steps
remain, scaled by ``lam_i'``.

Backup law (row 0 of the candidates, and the local option
:func:`~planner.problems.radar_deception.lattice.steer` picks towards ``lam' = 0``):
``V' = 0``; ``|U|`` ramps to 0 by ``c_U = j_b dt`` per step; locally ``(lam', lam'')`` is
brought to (0, 0) by a jerk-limited integer law.  It reaches the steady
state (phantom straight, ``lam' = lam'' = 0``: the UAV flies parallel at ``lam V``, admissible
forever when that sample is) in finitely many steps, and every agent simulates it *exactly at
the sample period* to the steady state before accepting a candidate (the acceptance test of
:mod:`planner.engine.problem`).  The states live on exact grids (``V``, ``U`` multiples of powers of
two; ``lam'``, ``lam''`` integers times fixed quanta), so the ramps are exact in floating point
and the backup simulated from the next state is bit for bit the tail verified from this one:
the recursive-feasibility argument of :mod:`planner.engine.problem` holds in floating point, not
only
in exact arithmetic (tested).

Goals.  Team: turn the phantom towards the goal waypoint (braking-limited turn-rate profile) at
its cruise speed; the team takes the accepted candidate nearest those rates.  Local: drive
``lam_i`` to ``v_mid / V`` (middle of the UAV's speed band) and ``lam_i'`` to 0, i.e. the
straightened state ``r_i/R_i = V_i/V`` of seed Fig. 18, with a radial speed of at most a quarter
of the speed band.  Wind: UAV airspeed, heading and turn rate are air-relative (steady wind);
the phantom is the ground track the radars see.

Who checks what.  The phantom's envelope is checked once per step by the team when it proposes
candidates (:meth:`RadarDeceptionProblem.candidates` drops candidates whose next phantom sample is
inadmissible; the phantom's backup tail only lowers ``|U|`` at constant ``V`` with
``c_U / dt <= turn_accel_max``, so it is admissible whenever that sample is).  Each agent checks
only its own UAV (speed with ``stall_margin * Vs * sqrt(n)``, bank, radius, ``|dV/dt|``,
``|d omega/dt|``, climb rate, ``0 < lam < 1``) over the next sample and the backup tail.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Plan
from planner.core.spec import MissionSpec, VehicleSpec
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import Agent, InfeasibleStartError, Problem, RunResult
from planner.problems.radar_deception.agent import DeceptionAgent
from planner.problems.radar_deception.kernel import (
    LAM_MAX,
    LAM_MIN,
    EnvArrays,
    pad_sequences,
    start_air_velocity,
    uav_eval,
)
from planner.problems.radar_deception.output import deception_plan
from planner.problems.radar_deception.phantom import (
    Q_V,
    RATE_FRACTION,
    PhantomModel,
    PhantomState,
    margins_ok,
    quant,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest distance (m) of a vehicle's initial position from its line of sight.
LOS_START_TOL_M = 1.0
#: Largest relative mismatch between a vehicle's initial airspeed and lam * V.
SPEED_START_TOL = 0.01
#: Largest mismatch between a vehicle's initial heading and the phantom's, rad.
HEADING_START_TOL_RAD = math.radians(2.0)


@dataclass(frozen=True)
class Goal:
    """The phantom's goal waypoint.

    Attributes:
        north_m, east_m: position, m.
        radius_m: reached within this horizontal distance, m.
    """

    north_m: float
    east_m: float
    radius_m: float


@dataclass
class RadarDeceptionProblem(Problem[PhantomState]):
    """N UAV-radar pairs and one phantom steered to a goal (see the module docstring).

    Attributes:
        vehicles: the UAVs, in mission order.
        radars: (N, 3) radar positions (north, east, up), m, one per vehicle.
        phantom0: the phantom at t = 0 (straight: U = 0).
        phantom_env: the phantom's envelope.
        goal: where the phantom must go.
        dt_s: sample period, s.
        duration_max_s: stop after this, s.
        cruise_mps: the phantom's target speed (default: its initial speed).
        wind: steady wind (north, east), m/s: the UAVs' airspeed, heading and turn rate are
            air-relative; the phantom is a ground track (what the radars see).
        name, origin: mission name and local-frame origin (for the plan).
    """

    vehicles: tuple[VehicleSpec, ...]
    radars: FloatArray
    phantom0: PhantomState
    phantom_env: Envelope
    goal: Goal
    dt_s: float
    duration_max_s: float
    cruise_mps: float | None = None
    wind: tuple[float, float] = (0.0, 0.0)
    name: str = "radar_deception"
    origin: dict[str, float] = field(
        default_factory=lambda: {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}
    )
    model: PhantomModel = field(init=False)
    lam0: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.radars = np.asarray(self.radars, dtype=float).reshape(-1, 3)
        if self.radars.shape[0] != len(self.vehicles):
            raise ValueError(
                f"radars: {self.radars.shape[0]} radars for {len(self.vehicles)} vehicles"
            )
        x = self.phantom0
        self.phantom0 = PhantomState(
            x.t_s,
            x.north_m,
            x.east_m,
            x.up_m,
            x.heading_rad,
            float(quant(x.airspeed_mps, Q_V)),
            0.0,
        )
        if self.cruise_mps is None:
            self.cruise_mps = self.phantom0.airspeed_mps
        self.model = PhantomModel(self.phantom_env, self.dt_s)
        self.lam0 = self._check_start()
        env = self.phantom_env
        self.a_grid = RATE_FRACTION * env.accel_max_mps2
        self.j_grid = RATE_FRACTION * env.turn_accel_max_rps2

    # --- construction ----------------------------------------------------------------------
    @classmethod
    def from_spec(cls, spec: MissionSpec) -> RadarDeceptionProblem:
        """Build from a validated mission (``spec.task['type'] == 'radar_deception'``)."""
        t = spec.task
        ph = t["phantom"]
        env = ph["envelope"]
        if not isinstance(env, Envelope):
            d = dict(env)
            if "bank_max_deg" in d:
                d["bank_max_rad"] = math.radians(d.pop("bank_max_deg"))
            env = Envelope.from_dict(d)
        heading = ph["heading_rad"] if "heading_rad" in ph else math.radians(ph["heading_deg"])
        x0 = PhantomState(
            0.0,
            float(ph["north_m"]),
            float(ph["east_m"]),
            float(ph["up_m"]),
            float(heading),
            float(ph["airspeed_mps"]),
            0.0,
        )
        g = t["goal"]
        radars = np.array([[r["north_m"], r["east_m"], r["up_m"]] for r in t["radars"]], float)
        return cls(
            vehicles=tuple(spec.vehicles),
            radars=radars,
            phantom0=x0,
            phantom_env=env,
            goal=Goal(float(g["north_m"]), float(g["east_m"]), float(g["radius_m"])),
            dt_s=float(t["dt_s"]),
            duration_max_s=float(t["duration_max_s"]),
            cruise_mps=t.get("cruise_mps"),
            wind=(spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0),
            name=spec.name,
            origin=dict(spec.origin),
        )

    def _check_start(self) -> FloatArray:
        """lam of every vehicle at t = 0; raise InfeasibleStartError when the start is unsafe."""
        x = self.phantom0
        env = self.phantom_env
        if not margins_ok(
            env,
            np.array([x.airspeed_mps]),
            np.zeros(1),
            np.array([x.airspeed_mps]),
            np.zeros(1),
            np.zeros(1),
        )[0]:
            raise InfeasibleStartError(
                f"phantom: initial airspeed {x.airspeed_mps:g} m/s is outside its envelope "
                f"[{env.v_min_mps:g}, {env.v_max_mps:g}] m/s"
            )
        p = np.array([x.north_m, x.east_m, x.up_m])
        lams = []
        for i, veh in enumerate(self.vehicles):
            r = self.radars[i]
            d = p - r
            dd = float(d @ d)
            if dd <= 0:
                raise InfeasibleStartError(f"vehicle {veh.id}: radar {i} is at the phantom")
            q = np.array([veh.initial.north_m, veh.initial.east_m, veh.initial.up_m]) - r
            lam = float(q @ d) / dd
            miss = float(np.linalg.norm(q - lam * d))
            if miss > LOS_START_TOL_M:
                raise InfeasibleStartError(
                    f"vehicle {veh.id}: initial position is {miss:.2f} m off the line of sight "
                    f"from radar {i} to the phantom (tolerance {LOS_START_TOL_M:g} m; on the "
                    f"line at lam={lam:.6f}: north {r[0] + lam * d[0]:.2f}, east "
                    f"{r[1] + lam * d[1]:.2f}, up {r[2] + lam * d[2]:.2f})"
                )
            if not LAM_MIN <= lam <= LAM_MAX:
                raise InfeasibleStartError(
                    f"vehicle {veh.id}: not between radar {i} and the phantom (lam={lam:.4f}, "
                    f"must be in ({LAM_MIN:g}, {LAM_MAX:g}))"
                )
            avn, ave = start_air_velocity(lam, x, self.wind)
            v_los = math.hypot(avn, ave)
            if abs(veh.initial.airspeed_mps - v_los) > SPEED_START_TOL * v_los:
                raise InfeasibleStartError(
                    f"vehicle {veh.id}: initial airspeed {veh.initial.airspeed_mps:g} m/s, but "
                    f"parallel flight on its line of sight (lam={lam:.5f}) needs "
                    f"{v_los:.3f} m/s (lam*V = {lam * x.airspeed_mps:.3f} m/s, wind included)"
                )
            dh = abs(float(wrap_pi(veh.initial.heading_rad - math.atan2(ave, avn))))
            if dh > HEADING_START_TOL_RAD:
                raise InfeasibleStartError(
                    f"vehicle {veh.id}: initial heading differs from the phantom's by "
                    f"{math.degrees(dh):.2f} deg (must fly parallel at t = 0)"
                )
            e = veh.envelope
            if not margins_ok(
                e, np.array([v_los]), np.zeros(1), np.array([v_los]), np.zeros(1), np.zeros(1)
            )[0]:
                raise InfeasibleStartError(
                    f"vehicle {veh.id}: airspeed {v_los:.2f} m/s at t = 0 is outside its envelope "
                    f"[{e.v_min_mps:g}, {e.v_max_mps:g}] m/s: no admissible backup"
                )
            lams.append(lam)
        return np.array(lams)

    # --- Problem interface -----------------------------------------------------------------
    def initial_shared(self) -> PhantomState:
        """The phantom at t = 0."""
        return self.phantom0

    def _d_ref(self, i: int) -> float:
        r = self.radars[i]
        x = self.phantom0
        d0 = math.dist((x.north_m, x.east_m, x.up_m), r)
        dg = math.dist((self.goal.north_m, self.goal.east_m, x.up_m), r)
        return max(d0, dg, 1.0)

    def make_agents(self) -> list[Agent[PhantomState]]:
        """One :class:`DeceptionAgent` per vehicle, sample 0 recorded."""
        self.model = PhantomModel(self.phantom_env, self.dt_s)  # fresh memo per run
        agents: list[Agent[PhantomState]] = []
        for i, veh in enumerate(self.vehicles):
            a = DeceptionAgent(
                i,
                veh,
                self.radars[i],
                float(self.lam0[i]),
                self.model,
                self._d_ref(i),
                self.phantom0.up_m,
                self.wind,
            )
            a.start(self.phantom0)
            agents.append(a)
        return agents

    def _turn_rate_max(self, v: float) -> float:
        """The phantom's largest turn rate at speed v (scalar form of Envelope.turn_rate_max)."""
        memo = getattr(self, "_trm", None)
        if memo is not None and memo[0] == v:
            return memo[1]
        out = float(self.phantom_env.turn_rate_max(v))
        self._trm = (v, out)
        return out

    def backup_control(self, x: PhantomState) -> FloatArray:
        """The backup law's rates: V' = 0, |U| ramped towards 0 by c_U per step."""
        u = x.turn_rate_rps
        u1 = math.copysign(max(abs(u) - self.model.c_u, 0.0), u)  # exact on the grid
        return np.array([0.0, (u1 - u) / self.dt_s])

    def goal_control(self, x: PhantomState) -> FloatArray:
        """The team-goal rates: turn towards the goal with a braking-limited turn rate and
        hold the cruise speed."""
        memo = getattr(self, "_goal_memo", None)
        if memo is not None and memo[0] is x:
            return memo[1]
        out = self._goal_control(x)
        self._goal_memo = (x, out)
        return out

    def _goal_control(self, x: PhantomState) -> FloatArray:
        bearing = math.atan2(self.goal.east_m - x.east_m, self.goal.north_m - x.north_m)
        err = float(wrap_pi(bearing - x.heading_rad))
        u_cap = 0.95 * self._turn_rate_max(x.airspeed_mps)
        jb = 0.5 * self.j_grid
        u_des = math.copysign(min(u_cap, math.sqrt(2.0 * jb * abs(err)), 0.5 * abs(err)), err)
        jg, ag = self.j_grid, self.a_grid
        j = min(max((u_des - x.turn_rate_rps) / self.dt_s, -jg), jg)
        assert self.cruise_mps is not None
        a = min(max((self.cruise_mps - x.airspeed_mps) / 10.0, -ag), ag)
        return np.array([a, j])

    def candidates(self, shared: PhantomState) -> FloatArray:
        """Row 0 the backup law, row 1 the team-goal rates (V'_g, U'_g), then a short fallback
        ladder: (0, U'_g), (0, U'_g/2), hold (0, 0), (V'_g, 0); phantom-admissible rows only."""
        a, j = self.goal_control(shared)
        c = np.array(
            [self.backup_control(shared), [a, j], [0.0, j], [0.0, 0.5 * j], [0.0, 0.0], [a, 0.0]]
        )
        ok = self.model.sample_ok(shared, c)
        if not ok[0]:
            raise AssertionError("phantom backup inadmissible: recursive feasibility broken")
        return np.ascontiguousarray(c[ok])

    def team_cost(self, shared: PhantomState, candidates: FloatArray) -> FloatArray:
        """Distance (normalised) of each candidate's rates to the team-goal rates."""
        g = self.goal_control(shared)
        s = np.array([self.phantom_env.accel_max_mps2, self.phantom_env.turn_accel_max_rps2])
        return np.sum(((candidates - g) / s) ** 2, axis=1)

    def advance(self, shared: PhantomState, control: FloatArray) -> PhantomState:
        """The phantom one step later (bit-identical to the rollout the agents checked)."""
        c = np.ascontiguousarray(control, dtype=float).reshape(1, 2)
        last = self.model.last_rollout(shared)
        if last is not None:
            cands = last.candidates
            rows = np.flatnonzero(np.all(cands == c, axis=1))
            if rows.size:
                return self.model.next_state(shared, cands, int(rows[0]))
        return self.model.next_state(shared, c, 0)

    def finished(self, shared: PhantomState, step: int) -> bool:
        """Goal reached or time up."""
        return self.goal_reached(shared) or shared.t_s >= self.duration_max_s - 1e-9

    def to_plan(
        self, result: RunResult[PhantomState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """The plan: every UAV's recorded samples (the values it checked), plus the extras
        ``phantom``, ``radars``, ``goal``, ``los_residual_rad``, ``range_ratio``, ``traffic``
        and ``planning`` (:func:`planner.problems.radar_deception.output.deception_plan`)."""
        return deception_plan(self, result, planning)

    def goal_reached(self, x: PhantomState) -> bool:
        """True within the goal radius (horizontal)."""
        return math.hypot(x.north_m - self.goal.north_m, x.east_m - self.goal.east_m) <= (
            self.goal.radius_m
        )

    def commit_all(
        self, agents: Sequence[Agent[PhantomState]], shared: PhantomState, control: FloatArray
    ) -> None:
        """Every agent commits ``control`` (the row is looked up once; same samples as
        :meth:`DeceptionAgent.commit`)."""
        ph = self.model.last_rollout(shared)
        if ph is None:
            super().commit_all(agents, shared, control)
            return
        rows = np.flatnonzero(np.all(ph.candidates == control[None, :], axis=1))
        if rows.size == 0 or not all(isinstance(a, DeceptionAgent) for a in agents):
            super().commit_all(agents, shared, control)
            return
        k = int(rows[0])
        for a in agents:
            assert isinstance(a, DeceptionAgent)
            a.commit_row(shared, k, ph)

    def evaluate_all(
        self,
        agents: Sequence[Agent[PhantomState]],
        shared: PhantomState,
        candidates: FloatArray,
    ) -> BoolArray:
        """All agents at once (N x K), numerically identical to each agent's evaluate."""
        ags = [a for a in agents if isinstance(a, DeceptionAgent)]
        if len(ags) != len(agents):
            return super().evaluate_all(agents, shared, candidates)
        if not hasattr(self, "_envs") or self._envs_n != len(ags):
            self._envs = EnvArrays.of([a.env for a in ags])
            self._envs_n = len(ags)
            self._radar_all = np.stack([a.radar for a in ags])
            self._q1 = np.array([a.q1 for a in ags])
            self._jerk = np.array([a.jerk for a in ags])
        oc = [a.options(shared) for a in ags]
        h = max(self.model.horizon_for(shared, candidates), max(o[0].shape[1] for o in oc) - 1)
        seq = np.concatenate([pad_sequences(o[0][None], h) for o in oc])
        ph = self.model.rollout(shared, candidates, h)
        ok, lam1, nxt = uav_eval(
            self.dt_s,
            self._radar_all,
            self._envs,
            np.array([a.lam for a in ags]),
            np.array([a.v_last for a in ags]),
            np.array([a.w_last for a in ags]),
            seq,
            np.stack([o[1] for o in oc]),
            self._q1,
            self._jerk,
            ph,
            shared.up_m,
            self.wind,
        )
        for i, a in enumerate(ags):
            a.store(shared, candidates, ok[i], oc[i][2], lam1[i], tuple(arr[i] for arr in nxt))
        return ok.any(axis=2)


@dataclass
class DeceptionResult:
    """A planned radar deception.

    Attributes:
        plan: the plan (vehicles plus ``phantom`` and ``radars`` extras).
        run: the engine's raw result.
        problem: the problem.
    """

    plan: Plan
    run: RunResult[PhantomState]
    problem: RadarDeceptionProblem


def solve(spec: MissionSpec, distributed: bool = True) -> DeceptionResult:
    """Plan a ``radar_deception`` mission with the distributed engine (or centralised).

    Raises:
        InfeasibleStartError: a vehicle is off its line of sight, not between its radar and the
            phantom, or cannot fly parallel to the phantom at t = 0.
    """
    return solve_problem(RadarDeceptionProblem.from_spec(spec), distributed)


def solve_problem(prob: RadarDeceptionProblem, distributed: bool = True) -> DeceptionResult:
    """Run ``prob`` (distributed engine, or centralised) and assemble the plan."""
    res = run(prob) if distributed else run_centralised(prob)
    return DeceptionResult(prob.to_plan(res), res, prob)


def build_radar_deception(spec: MissionSpec) -> RadarDeceptionProblem:
    """Builder for :data:`planner.engine.registry.BUILDERS` (``type: radar_deception``)."""
    return RadarDeceptionProblem.from_spec(spec)
