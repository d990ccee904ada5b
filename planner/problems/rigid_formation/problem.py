"""Rigid formation keeping with a virtual structure (seed 000, ch. VI), guaranteed feasible.

The vehicles are the members of a virtual structure (:mod:`planner.core.virtual_structure`).  The
shared controls per step are the structure's speed and turn-rate **rates** ``(A, B)`` (plus the
shape-change acceleration ``C`` when the structure reconfigures,
:mod:`planner.problems.reconfiguration.problem`);
they are held constant over the step, so every member's velocity is continuous.

The turn rate lives on an integer grid: ``B = q delta`` and ``U = m delta dt`` with integers
``m``, ``q`` (``m`` moves by ``q`` per step, ``q`` by at most one).  The structure's turn-rate
jerk is thus limited and a member ``a`` ahead of the centre sees its turn rate step by at most
about ``a V delta / V_i^2`` between steps (``delta`` keeps this well inside its limits).

Backup law (candidate 0, a state feedback): ``A = 0``; ``q`` by
:func:`~planner.problems.rigid_formation.kernel.turn_law`, which stops the turn (``m = q = 0``)
as fast as the jerk limit allows, exactly, in integer arithmetic; for a shape change
``C = -min(s', gamma dt) / dt`` (the change freezes; every candidate's ``C`` keeps ``s' >= 0``
whatever the team goal asks, so a change never runs backwards).  Once ``U = 0`` and ``s' = 0``
every member flies straight at the structure speed ``V``; if ``V`` is inside every member's band
this is admissible forever.

An agent accepts a candidate only if its member's sample under it is admissible (speed band with
stall at the load factor, bank, radius, the rate limits against its previous sample, and the
kinematic consistency ``skyform verify`` checks: heading increment = trapezoid of turn rates
within ``turn_accel_max dt^2 / 4``) **and** the backup from the resulting state, simulated
exactly at the sample period, keeps it so until that straight steady state.  This is the
recursive-feasibility condition of :mod:`planner.engine.problem`; the check is
:class:`planner.problems.rigid_formation.kernel.Kernel`.  Margins are shrunk by
:data:`~planner.problems.rigid_formation.kernel.GUARD` (relative) so float rounding between the
verified and the flown sequences cannot matter (the turn rate, on the integer grid, is
reproduced exactly).

Team goal: waypoint guidance (head for the next waypoint with wind correction, speed to cruise)
as nominal rates; the candidates are the backup, ``q - 1, q, q + 1`` times ``A`` in
{nominal, 0} (times ``C`` in {nominal, backup}), the cost is the normalised distance to the
nominal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Plan
from planner.core.spec import MissionSpec
from planner.core.virtual_structure import (
    BLEND_D1_MAX,
    BLEND_D2_MAX,
    VSState,
    advance_vs,
    formation_turn_rate_limit,
)
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
)
from planner.problems.rigid_formation.kernel import Kernel, MemberTable, turn_law
from planner.problems.rigid_formation.output import formation_plan
from planner.problems.rigid_formation.setup import FormationSetup, setup_from_spec, slots_array

FloatArray = NDArray[np.float64]


class MemberAgent(Agent[VSState]):
    """One vehicle: its own row of the member table (envelope, slots, last sample)."""

    def __init__(self, index: int, table: MemberTable, kernel: Kernel) -> None:
        self.index = index
        self.table = table
        self.kernel = kernel
        self.rows = slice(index, index + 1)

    def evaluate(self, shared: VSState, candidates: FloatArray) -> AgentReply:
        """Accept the candidates under which this member stays admissible with its backup."""
        mask = self.kernel.accept(self.table, self.rows, shared, candidates)[0]
        return AgentReply(self.index, mask)

    def commit(self, shared: VSState, control: FloatArray) -> None:
        """Record this member's sample under the chosen control."""
        self.kernel.commit(self.table, self.rows, shared, control)


# --------------------------------------------------------------------------------------------
# the problem
# --------------------------------------------------------------------------------------------
class FormationProblem(Problem[VSState]):
    """Virtual-structure formation through waypoints (rigid or reconfiguring)."""

    def __init__(self, setup: FormationSetup) -> None:
        self.setup = setup
        self.dt_s = setup.dt
        self.n = len(setup.ids)
        envs = setup.envelopes
        dt = setup.dt
        ph = setup.phases
        amax = np.abs(ph[:, :, 0]).max(axis=0)  # per member, over all phases
        bmax = np.abs(ph[:, :, 1]).max(axis=0)
        acc = np.array([e.accel_max_mps2 for e in envs])
        tacc = np.array([e.turn_accel_max_rps2 for e in envs])
        vmin = np.array([e.v_min_mps for e in envs])
        vmax = np.array([e.v_max_mps for e in envs])
        self.band = (float(vmin.max()), float(vmax.min()))
        # Turn-rate rate B = q * delta.  delta (the change of B per step) keeps the members'
        # turn-rate step a * V * dB / V_i^2 well inside turn_accel * dt; |B| <= beta_nom keeps
        # omega_i' ~ B inside the turn acceleration and the outer members' speed change |b| B
        # inside their acceleration.  (Tuning: the agents' checks enforce the real limits.)
        self.v_goal = min(max(setup.cruise, self.band[0] * 1.01), self.band[1] * 0.99)
        self.beta_nom = min(
            0.8 * float(tacc.min()), 0.8 * float(np.min(acc / np.maximum(bmax, 1e-12)))
        )
        jump = 0.15 * float(np.min(tacc * dt * 0.9 * self.v_goal / np.maximum(amax, 1e-12)))
        self.delta = min(jump, self.beta_nom)
        self.q_max = max(1, math.floor(self.beta_nom / self.delta))
        self.beta = self.q_max * self.delta  # largest |B| used
        u_lims = [
            formation_turn_rate_limit(list(envs), ph[p, :, 0], ph[p, :, 1], self.v_goal)
            for p in range(ph.shape[0])
        ]
        self.u_lims = [0.85 * u for u in u_lims]  # per phase shape
        self.u_lim = min(self.u_lims)
        self.a_lim = 0.5 * float(acc.min())
        self.tau_u = 2.0 * dt
        self.k_psi = 1.0 / (4.0 * self.tau_u)
        self.tau_v = max(3.0 * dt, 1.0)
        self.ramp_s = max(5.0 * dt, 0.5)  # time over which the nominal rates may change fully
        self.gamma, self.sd_cruise = self._progress_limits(acc, tacc, vmin, vmax)
        self._nominal_cache: tuple[VSState, tuple[float, float, float]] | None = None
        self.kernel = Kernel(
            dt, self.delta, self.q_max, tuple(self.gamma), setup.reconfigurable, ph.shape[0]
        )
        self._check_start()

    # --- setup -------------------------------------------------------------------------------
    def _progress_limits(
        self, acc: FloatArray, tacc: FloatArray, vmin: FloatArray, vmax: FloatArray
    ) -> tuple[list[float], list[float]]:
        """Backup ramp gamma and cruise rate of s for each phase change (tuning, not safety)."""
        ph = self.setup.phases
        dt = self.setup.dt
        gam: list[float] = []
        cru: list[float] = []
        width = float(np.min(vmax - vmin))
        for f in range(ph.shape[0] - 1):
            d = float(np.max(np.hypot(*(ph[f + 1] - ph[f]).T)))
            if d <= 0:
                gam.append(1.0)
                cru.append(1.0)
                continue
            g = min(
                0.25 * float(acc.min()) / (BLEND_D1_MAX * d),
                0.4 * float(np.min(tacc * dt * vmin)) / (BLEND_D1_MAX * d),
            )
            sd = min(
                0.2 * width / (BLEND_D1_MAX * d),
                math.sqrt(0.25 * float(acc.min()) / (BLEND_D2_MAX * d)),
            )
            sd = min(sd, 400 * g * dt)  # keep the backup horizon short
            gam.append(g)
            cru.append(sd)
        return gam, cru

    def _check_start(self) -> None:
        from planner.core.fleet import no_common_speed

        su = self.setup
        msg = no_common_speed(su.ids, su.airframes, su.envelopes)
        if msg:  # heterogeneous fleet without a common speed: no formation exists
            raise InfeasibleStartError(msg)
        v0 = self.setup.start[3]
        for vid, env in zip(self.setup.ids, self.setup.envelopes, strict=True):
            lo = float(env.speed_min(0.0))
            if not lo <= v0 <= env.v_max_mps:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: the formation starts straight at {v0:g} m/s, outside its "
                    f"band [{lo:g}, {env.v_max_mps:g}] m/s; no admissible backup exists"
                )
        if not self.delta > 0:
            raise InfeasibleStartError("no turn-rate change is admissible for every member")

    # --- Problem API -------------------------------------------------------------------------
    def initial_shared(self) -> VSState:
        """Straight at the common airspeed, reference point where the slots fit the vehicles."""
        n, e, psi, v = self.setup.start
        return VSState(t=0.0, north=n, east=e, psi=psi, v=v, u=0.0)

    def make_agents(self) -> list[Agent[VSState]]:
        """One agent per vehicle over a fresh member table (each agent uses only its row)."""
        table = MemberTable(self.setup)
        return [MemberAgent(i, table, self.kernel) for i in range(self.n)]

    def evaluate_all(
        self, agents: Sequence[Agent[VSState]], shared: VSState, candidates: FloatArray
    ) -> NDArray[np.bool_]:
        """All members at once (same arithmetic as :meth:`MemberAgent.evaluate`)."""
        table = self.member_table(agents)
        return self.kernel.accept(table, slice(0, self.n), shared, candidates)

    def commit_all(
        self, agents: Sequence[Agent[VSState]], shared: VSState, control: FloatArray
    ) -> None:
        """All members commit at once."""
        self.kernel.commit(self.member_table(agents), slice(0, self.n), shared, control)

    def member_table(self, agents: Sequence[Agent[VSState]]) -> MemberTable:
        """The member table the agents of ``agents`` share (ValueError unless it is the full
        team made by :meth:`make_agents`)."""
        a0 = agents[0]
        if not isinstance(a0, MemberAgent) or len(agents) != self.n:
            raise ValueError("evaluate_all needs the full team made by make_agents()")
        return a0.table

    def target_phase(self, wp: int) -> int:
        """Phase of the shape that is the target while flying to waypoint ``wp``."""
        q = 0
        for i, fw in enumerate(self.setup.shape_from_wp):
            if fw <= wp:
                q = i
        return self.setup.shape_phase[q]

    def guide_point(self, st: VSState) -> tuple[float, float]:
        """The mission's reference point (slot frame origin), which flies the waypoints, m."""
        ca, cb = self.setup.centre
        c, s = math.cos(st.psi), math.sin(st.psi)
        return st.north - (ca * c - cb * s), st.east - (ca * s + cb * c)

    def nominal(self, st: VSState) -> tuple[float, float, float]:
        """Team-goal rates (A, B, C): waypoint guidance, cruise speed, shape progress."""
        cached = self._nominal_cache
        if cached is not None and cached[0] is st:
            return cached[1]
        out = self.goal_rates(st)
        self._nominal_cache = (st, out)
        return out

    def goal_rates(self, st: VSState) -> tuple[float, float, float]:
        """The team-goal rates at ``st``, computed afresh: (dV/dt m/s^2, dU/dt rad/s^2, s''
        1/s^2); :meth:`nominal` memoises them per state (subclasses override this one)."""
        su = self.setup
        dt = su.dt
        if st.wp < len(su.waypoints):
            wn, we = su.waypoints[st.wp]
            gn, ge = self.guide_point(st)
            bearing = math.atan2(we - ge, wn - gn)
            # air heading whose ground track points at the waypoint (wind correction)
            cross = -su.wind[0] * math.sin(bearing) + su.wind[1] * math.cos(bearing)
            psi_d = bearing - math.asin(max(-0.9, min(0.9, cross / max(st.v, 1e-9))))
            err = float(wrap_pi(psi_d - st.psi))
            # (0.5 beta: the turn rate must also be unwound at the jerk limit)
            # the turn-rate limit of the shape flown (both shapes while one changes into the next)
            u_lim = self.u_lims[st.phase]
            if (st.s > 0.0 or st.sd > 0.0) and st.phase + 1 < len(self.u_lims):
                u_lim = min(u_lim, self.u_lims[st.phase + 1])
            mag = min(u_lim, self.k_psi * abs(err), math.sqrt(0.5 * self.beta * abs(err)))
            u_d = math.copysign(mag, err)
            # a waypoint inside the turn circle cannot be reached by turning: fly straight on
            # until it is outside (else the structure would orbit it forever)
            # (turn radius at 70 % of the formation's turn-rate limit)
            rad = st.v / (0.7 * u_lim) if u_lim > 0 else math.inf
            if math.hypot(wn - gn, we - ge) < 2.0 * rad * abs(math.sin(err)):
                u_d = 0.0
        else:
            u_d = 0.0
        # rates change gradually (over ~ramp_s) so the members' turn rates do not step
        a_last, _, c_last = st.last
        frac = dt / self.ramp_s
        # the turn rate goes to u_d by the grid law (jerk limited, no overshoot)
        m_d = round(u_d / (self.delta * dt))
        b_nom = turn_law(st.m - m_d, st.q, self.q_max) * self.delta
        a_nom = max(-self.a_lim, min(self.a_lim, (self.v_goal - st.v) / self.tau_v))
        a_nom = max(a_last - frac * self.a_lim, min(a_last + frac * self.a_lim, a_nom))
        c_nom = 0.0
        if su.reconfigurable:
            active = st.s > 0.0 or st.sd > 0.0 or st.phase < self.target_phase(st.wp)
            if active and st.phase < len(self.gamma):
                g = self.gamma[st.phase]
                sd_d = 0.0
                if st.s < 1.0:
                    sd_d = min(self.sd_cruise[st.phase], math.sqrt(g * (1.0 - st.s)))
                c_nom = max(-g, min(g, (sd_d - st.sd) / max(dt, 2.0 * dt)))
                c_nom = max(c_last - frac * g, min(c_last + frac * g, c_nom))
                c_nom = max(c_nom, -st.sd / dt)  # s' never negative
        return a_nom, b_nom, c_nom

    def candidates(self, shared: VSState) -> FloatArray:
        """Row 0: the backup law; then a grid between nominal, previous control and backup.

        A shape change never runs backwards: every ``C`` offered keeps ``s' >= 0`` one step
        on, whatever the team goal (:meth:`goal_rates`, which subclasses override) asks for:
        the monotone blend of the separation argument and the backup's ramp of ``s'`` down to 0
        assume it.
        """
        bk = self.kernel.backup(shared)
        a_n, _, c_n = self.nominal(shared)
        a_set = (a_n, 0.0)
        qs = [q for q in (shared.q - 1, shared.q, shared.q + 1) if abs(q) <= self.q_max]
        b_set = tuple(q * self.delta for q in qs)
        if self.setup.reconfigurable:
            c_n = max(c_n, -shared.sd / self.dt_s)  # s' never negative (as goal_rates keeps it)
            c_set = (c_n, bk[2])
            rows = [tuple(bk)] + [(a, b, c) for c in c_set for b in b_set for a in a_set]
        else:
            rows = [tuple(bk)] + [(a, b) for b in b_set for a in a_set]
        return np.array(rows)

    def team_cost(self, shared: VSState, candidates: FloatArray) -> FloatArray:
        """Normalised squared distance of each candidate to the team-goal rates."""
        a_n, b_n, c_n = self.nominal(shared)
        cost = ((candidates[:, 0] - a_n) / self.a_lim) ** 2
        cost += ((candidates[:, 1] - b_n) / self.beta) ** 2
        if self.setup.reconfigurable:
            g = self.gamma[shared.phase] if shared.phase < len(self.gamma) else 1.0
            cost += ((candidates[:, 2] - c_n) / g) ** 2
        return cost

    def advance(self, shared: VSState, control: FloatArray) -> VSState:
        """Exact structure motion over one step, then waypoint and shape-phase bookkeeping."""
        c = control[2] if self.setup.reconfigurable else 0.0
        w = self.setup.wind
        st = advance_vs(shared, float(control[0]), float(control[1]), float(c), self.dt_s, *w)
        # the turn rate lives on the grid: U = m * delta * dt exactly (no accumulated rounding)
        q = int(self.kernel.grid_q(control[1]))
        m = shared.m + q
        upd: dict[str, Any] = {"m": m, "q": q, "u": m * (self.delta * self.dt_s)}
        if st.wp < len(self.setup.waypoints):
            wn, we = self.setup.waypoints[st.wp]
            gn, ge = self.guide_point(st)
            if math.hypot(wn - gn, we - ge) <= self.setup.acceptance_radius:
                upd["wp"] = st.wp + 1
        if self.setup.reconfigurable and st.s >= 1.0 and st.sd <= 1e-12:
            # the change is complete: sigma = 1 and its derivatives vanish for s >= 1, so the
            # rebase to the next phase at s = 0 changes no member quantity
            upd.update(phase=st.phase + 1, s=0.0, sd=0.0)
        return replace(st, **upd)

    def finished(self, shared: VSState, step: int) -> bool:
        """All waypoints reached (and any shape change complete), or the time limit."""
        if shared.t >= self.setup.duration_max - 1e-9:
            return True
        if shared.wp < len(self.setup.waypoints):
            return False
        if self.setup.reconfigurable:
            done = shared.s == 0.0 and shared.sd == 0.0
            return done and shared.phase >= self.target_phase(shared.wp)
        return True

    # --- plan --------------------------------------------------------------------------------
    def to_plan(self, result: RunResult[VSState], planning: dict[str, Any] | None = None) -> Plan:
        """Build the plan from the agents' recorded samples (the values they checked); see
        :func:`planner.problems.rigid_formation.output.formation_plan`."""
        return formation_plan(self, result, planning)


def build_rigid_formation(spec: MissionSpec) -> FormationProblem:
    """MissionSpec (type ``rigid_formation``) -> problem."""
    ids = [v.id for v in spec.vehicles]
    offsets = spec.task["offsets"]
    slots = slots_array(ids, offsets)
    shape = {"from_waypoint": 0, "offsets": {k: dict(offsets[k]) for k in ids}}
    setup = setup_from_spec(spec, slots[None], [0], [0], [shape], False, 0.0)
    return FormationProblem(setup)
