"""Path-dependent constraint corridors (seed 002) for fixed-wing teams, feasible by construction.

Each vehicle ``i`` has its own path, a polyline ``P_i`` given in the mission.  Its bounds are
functions of the path parameter ``s`` (metres of progress along the paths), never of time:

* distance to its path:   ``d_ei(s) = dist(p_i, P_i) <= Omega_H(s)``            (seed eq. 10)
* neighbour distances:    ``Omega_Lij(s) <= d_ij(s) = |p_i - p_j| <= Omega_Hij(s)``  (seed eq. 13)

e.g. a spacing band that shrinks through a gap and widens after it.

Split into *where* and *when* (the seed's timing law is the bridge between the two):

**Where (geometry, checked once at planning time).**  A fixed wing cannot fly a polyline corner,
so each vehicle flies a flyable version of its own polyline: every corner becomes a
ramp-arc-ramp turn (curvature linear in arc length up to ``1/R_i`` and back, ``R_i >= r_min``)
tangent to both legs.  The vehicles are tied together by one shared path parameter ``s``: vehicle
``i`` is at arc length ``u_i(s)`` of its flyable path, where ``u_i' = g_i(s)`` is the ratio of its
path length to the team's on each stretch between corner centres, blended C2 (quintic) across
the corners.  Every bound then depends on ``s`` alone, and :func:`check_geometry` verifies each
of them on a fine ``s`` grid with Lipschitz margins (``d_ei`` changes at most ``g_i ds``,
``d_ij`` at most ``(g_i + g_j) ds`` between grid points), so they hold for *every* ``s``, not only
at samples.  A corner tighter than the corridor allows with ``r_min``, or a spacing band the
paths break, is rejected with a one-line :class:`CorridorError` naming the vehicle(s) and ``s``.

**When (the path-parameter timing law, the receding-horizon engine).**  The shared state is
``(s, V = ds/dt)``, the shared control the path acceleration ``A`` held over one step.  Member
``i`` flies at ``V_i = V g_i(s)`` with turn rate ``omega_i = V h_i(s)``, ``h_i = kappa_i g_i``, so
``dV_i/dt = A g_i + V^2 g_i'`` and ``d omega_i/dt = A h_i + V^2 h_i'``.  For ``|A| <= A_lim`` the
member is admissible on a grid cell of ``s`` for every ``V`` in an interval ``C_i`` (speed band,
stall at the level-turn load factor, bank, the rate limits with ``A_lim`` reserved; the radius
``V_i/|omega_i| = 1/|kappa_i| >= r_min`` is geometric), computed with rigorous in-cell padding.
``S_i(s)``, the intersection of ``C_i`` over ``[s, end)``, is where holding ``V`` is safe forever
(the straight extension beyond the end is admissible at any ``V`` of the last cell); the team's
``S = intersection of S_i`` must not be empty (else: rejected, naming the two vehicles).

* Backup law (candidate 0, a state feedback shared by all): ``A = -A_lim`` while
  ``V > max S(s)``, ``A = +A_lim`` while ``V < min S(s)``, else ``A = 0`` (hold).
* Acceptance (agent ``i``, its own envelope only): ``|A| <= A_lim``; ``V`` and ``V + A dt`` inside
  ``C_i`` on every cell the step can reach (speeds in between are then inside too: convexity);
  and the backup from the next state, rolled out exactly at the sample period with the same
  floating-point additions the engine makes (:meth:`TimingKernel.tails`), stays so until it
  holds a speed inside ``S_i``.  The backup from the next state is the tail of the verified
  one, bit for bit: the recursive-feasibility contract of :mod:`planner.engine.problem`.  The start
  is
  checked the same way (:class:`InfeasibleStartError` naming the vehicle otherwise).  So the
  team may cruise faster than a tight stretch ahead allows and brakes just in time for it.

**Team goal (universal barrier function, seed eqs. 14-21 and 34).**  The path speed error
``e = V - v_d`` to the desired path speed ``v_d(s)`` (cruise, kept inside the team's band
``[lo, hi]`` admissible around ``s``) is transformed by the UBF
``eta = Omega_H Omega_L e / ((Omega_H - e)(Omega_L + e))`` with ``Omega_H = hi - v_d``,
``Omega_L = v_d - lo``; the timing law ``A = -K_s eta / (d eta / d e)`` makes
``d(eta^2/2)/dt = -K_s eta^2`` and slows to zero at either bound.  Candidates: the backup, the
UBF law and a grid of ``A`` in ``[-A_lim, A_lim]``; cost ``(A - A_ubf)^2``.  (The barrier shapes
the team-goal control; the guarantee does not rely on it: the acceptance test does.)

Wind is not supported yet (the member airspeeds would not scale with ``V``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
)
from planner.problems.constraint_corridor import output
from planner.problems.constraint_corridor.bounds import (
    check_geometry,
    member_geometry,
    speed_intervals,
    where,
)
from planner.problems.constraint_corridor.paths import CorridorError
from planner.problems.constraint_corridor.setup import CorridorSetup, setup_from_spec
from planner.problems.constraint_corridor.timing import TimingKernel, TimingState

FloatArray = NDArray[np.float64]

#: Timing-law acceleration limit as a fraction of the smallest member accel_max.
A_LIM_FRACTION = 0.3
#: Start tolerances: position (m), heading (rad), airspeed (relative).
START_POS_TOL_M = 1.0
START_HEADING_TOL_RAD = math.radians(1.0)
START_SPEED_TOL = 0.01


class CorridorTable:
    """The sample log (one row per vehicle) over the shared timing kernel."""

    def __init__(self, kernel: TimingKernel, n: int) -> None:
        self.kernel = kernel
        self.log_s: list[list[float]] = [[] for _ in range(n)]
        self.log_v: list[list[float]] = [[] for _ in range(n)]


class CorridorAgent(Agent[TimingState]):
    """One vehicle: its own speed windows and suffix band (its envelope along its own path)."""

    def __init__(self, index: int, table: CorridorTable) -> None:
        self.index = index
        self.table = table
        self.rows = slice(index, index + 1)

    def evaluate(self, shared: TimingState, candidates: FloatArray) -> AgentReply:
        """Accept A when this member stays admissible over the step and the backup after it."""
        return AgentReply(self.index, self.table.kernel.accept(self.rows, shared, candidates)[0])

    def commit(self, shared: TimingState, control: FloatArray) -> None:
        """Record this member's sample (its geometry is a function of s; speed V g_i(s))."""
        self.table.log_s[self.index].append(shared.s)
        self.table.log_v[self.index].append(shared.v)


class CorridorProblem(Problem[TimingState]):
    """Path-dependent constraint corridor: geometry checked at setup, timing law planned."""

    def __init__(self, setup: CorridorSetup) -> None:
        self.setup = setup
        self.dt_s = setup.dt
        self.n = len(setup.ids)
        self.a_lim = A_LIM_FRACTION * min(e.accel_max_mps2 for e in setup.envelopes)
        self.k_s = 1.0 / max(5.0, 10.0 * setup.dt)  # UBF timing-law gain, 1/s
        geo = check_geometry(setup)
        self.geo = geo
        lo, hi = speed_intervals(setup, geo, self.a_lim)
        self.cell_lo, self.cell_hi = lo, hi
        # suffix intersections: admissible from this cell to the end (and beyond: the last cell
        # is the straight extension)
        self.kernel = TimingKernel(setup.grid, lo, hi, setup.dt, self.a_lim)
        self.lo_suf, self.hi_suf = self.kernel.lo_suf, self.kernel.hi_suf
        self.team_lo, self.team_hi = self.kernel.team_lo, self.kernel.team_hi
        self._check_bands()
        self.v0 = self._check_start()
        cands = [-1.0, -0.5, -0.25, -0.1, 0.1, 0.25, 0.5, 1.0]
        self.grid_a = np.array(cands) * self.a_lim

    # --- setup checks --------------------------------------------------------------------------
    def _check_bands(self) -> None:
        su = self.setup
        for i, vid in enumerate(su.ids):
            k = int(np.argmax(self.cell_lo[i] - self.cell_hi[i]))
            if self.cell_lo[i, k] > self.cell_hi[i, k]:
                raise CorridorError(
                    f"vehicle {vid!r}: {where(su, i, float(su.grid[k]))} no path speed keeps it "
                    f"in its envelope (needs >= {self.cell_lo[i, k]:.1f} m/s for speed/stall, "
                    f"allows <= {self.cell_hi[i, k]:.1f} m/s for v_max/bank/acceleration limits)"
                )
        if self.team_lo[0] > self.team_hi[0]:
            i = int(np.argmax(self.lo_suf[:, 0]))
            j = int(np.argmin(self.hi_suf[:, 0]))
            ki = int(np.argmax(self.cell_lo[i]))
            kj = int(np.argmin(self.cell_hi[j]))
            gi = float(self.geo["g"][i, ki])
            gj = float(self.geo["g"][j, kj])
            raise CorridorError(
                f"no path speed keeps the team in its envelopes: vehicle {su.ids[i]!r} needs "
                f">= {self.cell_lo[i, ki]:.1f} m/s {where(su, i, float(su.grid[ki]))} (speed "
                f"ratio {gi:.2f}), vehicle {su.ids[j]!r} allows <= {self.cell_hi[j, kj]:.1f} m/s "
                f"{where(su, j, float(su.grid[kj]))} (speed ratio {gj:.2f})"
            )

    def _check_start(self) -> float:
        su = self.setup
        g0 = self.geo["g"][:, 0]
        v0s = []
        for i, (vid, p) in enumerate(zip(su.ids, su.paths, strict=True)):
            ini = su.initial[i]
            dpos = math.hypot(ini[0] - p.pts[0, 0], ini[1] - p.pts[0, 1])
            if dpos > START_POS_TOL_M:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: starts {dpos:.1f} m from the first waypoint of its path "
                    f"(tolerance {START_POS_TOL_M:g} m)"
                )
            dh = abs(float(wrap_pi(ini[2] - p.seg_heading[0])))
            if dh > START_HEADING_TOL_RAD:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: initial heading differs from its path's first leg by "
                    f"{math.degrees(dh):.1f} deg (limit "
                    f"{math.degrees(START_HEADING_TOL_RAD):g} deg)"
                )
            v0s.append(ini[3] / g0[i])
        v0 = float(np.mean(v0s))
        for i, vid in enumerate(su.ids):
            if abs(v0s[i] - v0) > START_SPEED_TOL * v0:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: initial airspeed {su.initial[i][3]:g} m/s does not match "
                    f"the team's path speed {v0:.2f} m/s times its speed ratio {g0[i]:.3f}"
                )
        st = TimingState(0.0, 0.0, v0)
        backup = np.array([[self.kernel.backup_a(0.0, v0)]])
        ok = self.kernel.accept(slice(0, self.n), st, backup)[:, 0]
        if not ok.all():
            i = int(np.argmin(ok))
            lo, hi = self.lo_suf[i, 0], self.hi_suf[i, 0]
            raise InfeasibleStartError(
                f"vehicle {su.ids[i]!r}: the team starts at path speed {v0:.2f} m/s and cannot "
                f"change it at {self.a_lim:.2f} m/s^2 in time to keep this vehicle admissible "
                f"(it may hold [{lo:.2f}, {hi:.2f}] m/s along its whole path)"
            )
        return v0

    # --- Problem API ---------------------------------------------------------------------------
    def initial_shared(self) -> TimingState:
        """s = 0 at the common path speed of the vehicles' initial airspeeds."""
        return TimingState(0.0, 0.0, self.v0)

    def make_agents(self) -> list[Agent[TimingState]]:
        """One agent per vehicle over a fresh table (each agent uses only its row)."""
        table = CorridorTable(self.kernel, self.n)
        return [CorridorAgent(i, table) for i in range(self.n)]

    def band(self, s: float) -> tuple[float, float]:
        """The team's path speeds that may be held from ``s`` on (intersection of all
        members')."""
        k = int(self.kernel.cells(np.array([s]))[0])
        return float(self.team_lo[k]), float(self.team_hi[k])

    def local_band(self, s: float) -> tuple[float, float]:
        """The team's path speeds admissible around ``s`` now (every member's window)."""
        k = int(self.kernel.cells(np.array([s]))[0])
        return float(self.kernel.win_lo[:, k].max()), float(self.kernel.win_hi[:, k].min())

    def ubf_control(self, st: TimingState) -> float:
        """The universal-barrier-function timing law A = -K_s eta / (d eta / d e), clipped, on
        the band admissible around s (the acceptance test makes the team slow down in time for
        tighter bands ahead)."""
        lo, hi = self.local_band(st.s)
        w = hi - lo
        vd = min(max(self.setup.cruise, lo + 0.15 * w), hi - 0.15 * w)
        e = st.v - vd
        oh, ol = hi - vd, vd - lo
        if w <= 0 or not (-ol < e < oh):
            a = -self.k_s * e
        else:
            a = -self.k_s * e * (oh - e) * (ol + e) / (oh * ol + e * e)
        return max(-self.a_lim, min(self.a_lim, a))

    def candidates(self, shared: TimingState) -> FloatArray:
        """Row 0: the backup law; then the UBF law and a grid of A."""
        b = self.kernel.backup_a(shared.s, shared.v)
        return np.concatenate([[b, self.ubf_control(shared)], self.grid_a])[:, None]

    def team_cost(self, shared: TimingState, candidates: FloatArray) -> FloatArray:
        """Squared distance to the UBF timing law."""
        return (candidates[:, 0] - self.ubf_control(shared)) ** 2

    def advance(self, shared: TimingState, control: FloatArray) -> TimingState:
        """Exact motion of the path parameter under constant A."""
        a = float(control[0])
        dt = self.dt_s
        # the same additions, in the same order, as TimingKernel.tails verified
        return TimingState(
            shared.t + dt, shared.s + (shared.v * dt + 0.5 * a * dt * dt), shared.v + a * dt, a
        )

    def finished(self, shared: TimingState, step: int) -> bool:
        """Every vehicle reached the end of its path, or the time limit."""
        return shared.s >= self.setup.sync.end or shared.t >= self.setup.duration_max - 1e-9

    def evaluate_all(
        self, agents: Sequence[Agent[TimingState]], shared: TimingState, candidates: FloatArray
    ) -> NDArray[np.bool_]:
        """All members at once (same arithmetic as :meth:`CorridorAgent.evaluate`)."""
        return self.table(agents).kernel.accept(slice(0, self.n), shared, candidates)

    def table(self, agents: Sequence[Agent[TimingState]]) -> CorridorTable:
        """The sample table shared by ``agents`` (the full team :meth:`make_agents` made)."""
        a0 = agents[0]
        if not isinstance(a0, CorridorAgent) or len(agents) != self.n:
            raise ValueError("evaluate_all needs the full team made by make_agents()")
        return a0.table

    # --- plan ----------------------------------------------------------------------------------
    def samples(self, s: FloatArray, v: FloatArray) -> dict[str, FloatArray]:
        """Every member's sample arrays (N, M) at path parameters ``s`` and path speeds ``v``."""
        geo = member_geometry(self.setup.paths, self.setup.sync, s)
        geo["v"] = v[None, :] * geo["g"]
        geo["w"] = v[None, :] * geo["h"]
        return geo

    def to_plan(
        self, result: RunResult[TimingState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """Build the plan from the recorded (s, V) samples (:func:`output.corridor_plan`)."""
        return output.corridor_plan(self, result, planning)


def build_constraint_corridor(spec: MissionSpec) -> CorridorProblem:
    """MissionSpec (type ``constraint_corridor``) -> problem (raises CorridorError when the
    bounds cannot be met with the envelopes)."""
    return CorridorProblem(setup_from_spec(spec))
