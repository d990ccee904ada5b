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

Backup law (candidate 0, a state feedback): ``A = 0``; ``q`` by :func:`turn_law`, which stops
the turn (``m = q = 0``) as fast as the jerk limit allows, exactly, in integer arithmetic; for a
shape change ``C = -min(s', gamma dt) / dt`` (the change freezes).  Once ``U = 0`` and
``s' = 0`` every member flies straight at the structure speed ``V``; if ``V`` is inside every
member's band this is admissible forever.

An agent accepts a candidate only if its member's sample under it is admissible (speed band with
stall at the load factor, bank, radius, the rate limits against its previous sample, and the
kinematic consistency ``skyform verify`` checks: heading increment = trapezoid of turn rates
within ``turn_accel_max dt^2 / 4``) **and** the backup from the resulting state, simulated
exactly at the sample period, keeps it so until that straight steady state.  This is the
recursive-feasibility condition of :mod:`planner.engine.problem`.  Margins are shrunk by
:data:`GUARD`
(relative) so float rounding between the verified and the flown sequences cannot matter (the
turn rate, on the integer grid, is reproduced exactly).

Team goal: waypoint guidance (head for the next waypoint with wind correction, speed to cruise)
as nominal rates; the candidates are the backup, ``q - 1, q, q + 1`` times ``A`` in
{nominal, 0} (times ``C`` in {nominal, backup}), the cost is the normalised distance to the
nominal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import admissibility_3d
from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track
from planner.core.spec import MissionSpec
from planner.core.vertical import altitude_profile, vertical_limits
from planner.core.virtual_structure import (
    BLEND_D1_MAX,
    BLEND_D2_MAX,
    VSState,
    advance_vs,
    blend,
    formation_turn_rate_limit,
    member_motion,
    rigid_motion,
)
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
    TeamSetup,
    team_fields,
)

FloatArray = NDArray[np.float64]

#: Relative shrink of every limit in the agents' checks (covers float rounding, never physics).
GUARD = 1e-7

#: Longest backup horizon allowed, samples (a design bound: beta and gamma are chosen to fit).
MAX_BACKUP_SAMPLES = 2000


@dataclass(frozen=True)
class FormationSetup(TeamSetup):
    """Everything a formation problem needs, in SI units.

    Attributes (besides :class:`~planner.engine.problem.TeamSetup`'s team):
        phases: (P, N, 2) slot (forward_m, right_m) of each vehicle in each phase shape.
        shape_phase: phase index of each mission shape (len S; rigid: [0]).
        shape_from_wp: ``from_waypoint`` of each mission shape (rigid: [0]).
        waypoints: (W, 2) north/east of the reference point's waypoints, m.
        waypoint_up: (W,) altitude the formation flies to on the leg to each waypoint (its mean
            altitude, vehicles keeping their vertical offsets), m; NaN keeps the previous one.
        dt: sample period, s.
        duration_max: time limit, s.
        cruise: team-goal speed, m/s.
        acceptance_radius: waypoint acceptance radius, m.
        wind: (north, east) steady wind, m/s.
        reconfigurable: True when shapes change (3 shared controls instead of 2).
        min_separation: the minimum member separation guaranteed, m (0 = not checked).
        start: (north, east, heading, speed) of the structure centre at t = 0.
        centre: the structure centre in the mission's slot frame (forward_m, right_m): the
            kinematics use slots relative to it (the centroid keeps the lever arms short);
            ``phases`` are relative to it, the mission's reference point is at ``-centre``.
        mission_type: the mission's ``type``.
        shapes: the mission's shapes as given (for the plan's extras).
    """

    phases: FloatArray
    shape_phase: tuple[int, ...]
    shape_from_wp: tuple[int, ...]
    waypoints: FloatArray
    waypoint_up: FloatArray
    dt: float
    duration_max: float
    cruise: float
    acceptance_radius: float
    wind: tuple[float, float]
    reconfigurable: bool
    min_separation: float
    start: tuple[float, float, float, float]
    centre: tuple[float, float]
    mission_type: str
    shapes: tuple[dict[str, Any], ...]


# --------------------------------------------------------------------------------------------
# member table: one row per vehicle (struct of arrays)
# --------------------------------------------------------------------------------------------
class MemberTable:
    """Per-member data in rows: envelope limits, slots, last sample and the sample log.

    An agent reads and writes only its own row; the vectorised team path uses all rows at once.
    """

    LOG_FIELDS = ("v", "w", "x", "y", "a", "b")

    def __init__(self, setup: FormationSetup) -> None:
        envs = setup.envelopes
        n = len(envs)
        g1 = 1.0 - GUARD
        self.n = n
        self.fwd = np.ascontiguousarray(setup.phases[:, :, 0])  # (P, N)
        self.right = np.ascontiguousarray(setup.phases[:, :, 1])
        self.vmin = np.array([e.v_min_mps for e in envs]) * (1.0 + GUARD)
        self.vmax = np.array([e.v_max_mps for e in envs]) * g1
        self.sm4 = np.array([(e.stall_margin * e.v_stall_mps) ** 4 for e in envs]) * (1 + GUARD)
        self.ig2 = np.array([1.0 / e.g_mps2**2 for e in envs])
        self.gtan = np.array([e.g_mps2 * math.tan(e.bank_max_rad) for e in envs]) * g1
        self.rmin = np.array([e.r_min_m for e in envs]) * (1.0 + GUARD)
        self.dv_max = np.array([e.accel_max_mps2 for e in envs]) * setup.dt * g1
        self.dw_max = np.array([e.turn_accel_max_rps2 for e in envs]) * setup.dt * g1
        # (n, 1, 1) views for broadcasting over candidates and the horizon
        self.b3 = {
            k: getattr(self, k)[:, None, None]
            for k in ("vmin", "vmax", "sm4", "ig2", "gtan", "rmin", "dv_max", "dw_max")
        }
        self.fwd3 = self.fwd[:, :, None, None]
        self.right3 = self.right[:, :, None, None]
        self.can_stall = bool(np.any(self.sm4 > 0))
        v0 = setup.start[3]
        self.last_v = np.full(n, v0)  # the vehicles fly straight at v0 before t = 0
        self.last_w = np.zeros(n)
        self.last_h = np.full(n, setup.start[2])  # member heading at the last sample (unwrapped)
        self.head_tol = (
            np.array([e.turn_accel_max_rps2 for e in envs]) * setup.dt**2 / 4.0 * (1.0 - 1e-6)
        )
        self.count = np.zeros(n, dtype=np.int64)
        self._cap = 0
        self.log: dict[str, FloatArray] = {}
        self._grow(1024)

    def _grow(self, cap: int) -> None:
        new = {k: np.zeros((cap, self.n)) for k in self.LOG_FIELDS}
        for k, arr in self.log.items():
            new[k][: arr.shape[0]] = arr
        self.log = new
        self._cap = cap

    def record(self, rows: slice, values: dict[str, FloatArray]) -> None:
        """Append one sample for ``rows`` (all rows of the slice share one sample index)."""
        k = int(self.count[rows][0])
        if k >= self._cap:
            self._grow(2 * self._cap)
        for name in self.LOG_FIELDS:
            self.log[name][k, rows] = values[name]
        self.count[rows] += 1
        self.last_v[rows] = values["v"]
        self.last_w[rows] = values["w"]
        self.last_h[rows] = values["h"]


# --------------------------------------------------------------------------------------------
# the check every agent runs (vectorised over its rows, candidates and the backup horizon)
# --------------------------------------------------------------------------------------------
def turn_law(m: int, qp: int, q_max: int) -> int:
    """The turn-rate law on the integer grid: next rate step ``q`` from ``(m, qp)``.

    ``U = m * delta * dt`` and ``B = q * delta``, so ``m`` moves by ``q`` per step and ``q`` by at
    most 1 per step (the turn-rate jerk limit).  The law drives ``m`` to 0 as fast as it can
    without overshoot: it takes the most braking ``q`` in ``{qp-1, qp, qp+1}`` from which the
    stop ``|q|-1, ..., 1, 0`` still lands at ``m = 0`` (needs ``m >= |q|(|q|+1)/2``), holding at
    1 absorbs any remainder.  Integer arithmetic: the sequence is exact, and from
    ``(m + q, q)`` it is the tail of the sequence from ``(m, qp)`` (a state feedback).
    """
    if m < 0 or (m == 0 and qp > 0):
        return -turn_law(-m, -qp, q_max)
    for q in (qp - 1, qp, qp + 1):  # ascending: the first feasible is the most braking
        if -q_max <= q <= q_max and (q >= 0 or 2 * m >= q * (q - 1)):
            return q
    return min(qp + 1, q_max)  # overshoot cannot be avoided: brake as hard as allowed


@lru_cache(maxsize=8192)
def backup_grid(m: int, qp: int, q_max: int) -> tuple[tuple[int, ...], tuple[int, ...], bool]:
    """The backup from grid state ``(m, qp)``: per sample (m_j, q_j) until steady (0, 0).

    Returns (ms, qs, steady); ``steady`` is False if :data:`MAX_BACKUP_SAMPLES` is exceeded.
    """
    ms: list[int] = []
    qs: list[int] = []
    for _ in range(MAX_BACKUP_SAMPLES):
        q = turn_law(m, qp, q_max)
        ms.append(m)
        qs.append(q)
        if m == 0 and q == 0:
            return tuple(ms), tuple(qs), True
        m += q
        qp = q
    return tuple(ms), tuple(qs), False


@dataclass(frozen=True)
class Kernel:
    """The member-side computation, shared by the per-agent and the vectorised paths.

    Attributes:
        dt: sample period, s.
        delta: turn-rate-rate grid step, rad/s^2 (``B = q * delta``, ``U = m * delta * dt``).
        q_max: largest ``|q|``.
        gamma: backup progress ramp per phase (P-1,), 1/s^2 (empty for a rigid formation).
        reconfigurable: True when the slots move.
        n_phases: number of phase shapes.
    """

    dt: float
    delta: float
    q_max: int
    gamma: tuple[float, ...]
    reconfigurable: bool
    n_phases: int

    def backup(self, st: VSState) -> FloatArray:
        """The backup (feasibility) control at ``st``: (A, B[, C])."""
        b = turn_law(st.m, st.q, self.q_max) * self.delta
        if not self.reconfigurable:
            return np.array([0.0, b])
        g = self.gamma[st.phase] if st.phase < len(self.gamma) else 1.0
        c = -min(st.sd, g * self.dt) / self.dt
        return np.array([0.0, b, c])

    def grid_q(self, b: FloatArray) -> NDArray[np.int64]:
        """Grid index of turn-rate rates (candidates are always on the grid)."""
        return np.rint(np.asarray(b) / self.delta).astype(np.int64)

    def sequences(self, st: VSState, cands: FloatArray) -> dict[str, Any]:
        """Shared (K, J) sequences: column 0 is sample k under each candidate, columns 1.. the
        backup from the state each candidate leads to (exact: integer grid for the turn rate,
        closed form for the shape progress), ending in the straight steady sample."""
        dt = self.dt
        k = cands.shape[0]
        acc = cands[:, 0]
        qc = self.grid_q(cands[:, 1])
        v1 = st.v + acc * dt
        grids = {int(q): backup_grid(st.m + int(q), int(q), self.q_max) for q in set(qc.tolist())}
        n_u = max(len(g[0]) for g in grids.values())
        if self.reconfigurable:
            cacc = cands[:, 2]
            sd1 = st.sd + cacc * dt
            s1 = st.s + st.sd * dt + 0.5 * cacc * dt * dt
            g = self.gamma[st.phase] if st.phase < len(self.gamma) else 1.0
            gdt = g * dt
            n_s = math.ceil(float(np.max(sd1)) / gdt) + 1
        else:
            n_s = 0
        n_b = min(max(n_u, n_s), MAX_BACKUP_SAMPLES)
        mm = np.zeros((k, n_b + 1), dtype=np.int64)
        qq = np.zeros((k, n_b + 1), dtype=np.int64)
        mm[:, 0] = st.m
        qq[:, 0] = qc
        steady = np.ones(k, dtype=bool)
        for i, q in enumerate(qc.tolist()):
            ms, qs, ok = grids[q]
            mm[i, 1 : 1 + len(ms)] = ms  # padded with the steady (0, 0)
            qq[i, 1 : 1 + len(qs)] = qs
            steady[i] = ok
        out: dict[str, Any] = {
            "v0": st.v,
            "v1": v1[:, None],
            "A0": acc[:, None],
            "u": mm * (self.delta * dt),
            "B": qq * self.delta,
        }
        if self.reconfigurable:
            jj = np.arange(n_b)
            sd = np.empty((k, n_b + 1))
            sd[:, 0] = st.sd
            sdb = sd[:, 1:]
            np.subtract(sd1[:, None], gdt * jj, out=sdb)
            np.maximum(sdb, 0.0, out=sdb)
            cc = np.empty((k, n_b + 1))
            cc[:, 0] = cacc
            cc[:, 1:] = np.minimum(sdb, gdt) * (-1.0 / dt)
            ss = np.empty((k, n_b + 1))
            ss[:, 0] = st.s
            ss[:, 1] = s1
            if n_b > 1:
                ss[:, 2:] = s1[:, None] + np.cumsum(0.5 * (sdb[:, :-1] + sdb[:, 1:]) * dt, 1)
            out["sd"] = sd
            out["C"] = cc
            out["s"] = ss
            steady &= sdb[:, -1] == 0.0
        out["steady"] = steady
        return out

    def slots(self, tab: MemberTable, rows: slice, st: VSState) -> tuple[FloatArray, ...]:
        """(a0, b0, da, db) of ``rows``: the phase's from-slots and the change to the next."""
        f = st.phase
        a0 = tab.fwd[f, rows]
        b0 = tab.right[f, rows]
        if self.reconfigurable and f + 1 < self.n_phases:
            return a0, b0, tab.fwd[f + 1, rows] - a0, tab.right[f + 1, rows] - b0
        return a0, b0, np.zeros_like(a0), np.zeros_like(b0)

    def motion(
        self,
        tab: MemberTable,
        rows: slice,
        st: VSState,
        seq: dict[str, Any],
    ) -> tuple[FloatArray, ...]:
        """Member (X, Y, V_i, omega_i, a, b) over the shared sequences: (n, K, J) arrays."""
        f = st.phase
        a0 = tab.fwd3[f, rows]
        b0 = tab.right3[f, rows]
        k, j = seq["u"].shape
        v = np.empty((k, j))
        v[:, :1] = seq["v0"]
        v[:, 1:] = seq["v1"]
        acc = np.zeros((k, j))
        acc[:, :1] = seq["A0"]
        if not self.reconfigurable:
            x, y, vi, w = rigid_motion(a0, b0, v, seq["u"], acc, seq["B"])
            return x, y, vi, w, a0, b0
        if f + 1 < self.n_phases:
            da = tab.fwd3[f + 1, rows] - a0
            db = tab.right3[f + 1, rows] - b0
        else:
            da = np.zeros_like(a0)
            db = np.zeros_like(b0)
        sig, d1, d2 = blend(seq["s"])
        sd = seq["sd"]
        r1 = d1 * sd  # d sigma / dt
        r2 = d2 * sd * sd + d1 * seq["C"]  # d2 sigma / dt2
        a = a0 + sig * da
        b = b0 + sig * db
        x, y, vi, w = member_motion(
            a, b, r1 * da, r1 * db, r2 * da, r2 * db, v, seq["u"], acc, seq["B"]
        )
        return x, y, vi, w, a, b

    def accept(
        self, tab: MemberTable, rows: slice, st: VSState, cands: FloatArray
    ) -> NDArray[np.bool_]:
        """Acceptance masks (n, K) of the members in ``rows``."""
        n = len(range(*rows.indices(tab.n)))
        if n * cands.shape[0] >= 2048:
            # large teams: evaluate each distinct candidate once (the backup row usually
            # repeats a grid row); every row is computed independently, so this changes nothing
            uniq, inv = np.unique(cands, axis=0, return_inverse=True)
            if uniq.shape[0] < cands.shape[0]:
                return self._accept(tab, rows, st, uniq)[:, inv.reshape(-1)]
        return self._accept(tab, rows, st, cands)

    def _accept(
        self, tab: MemberTable, rows: slice, st: VSState, cands: FloatArray
    ) -> NDArray[np.bool_]:
        seq = self.sequences(st, cands)
        x, y, vi, w, _, _ = self.motion(tab, rows, st, seq)
        b3 = {k: v[rows] for k, v in tab.b3.items()}
        aw = np.abs(w)
        p = vi * aw
        ok = vi <= b3["vmax"]
        ok &= vi >= b3["vmin"]
        if tab.can_stall:  # stall at the level-turn load factor
            v2 = vi * vi
            ok &= v2 * v2 >= b3["sm4"] * (1.0 + p * p * b3["ig2"])
        ok &= p <= b3["gtan"]
        ok &= aw * b3["rmin"] <= vi
        # rate limits between consecutive samples, the first against the last committed one
        dv = np.empty_like(vi)
        dv[:, :, 0] = vi[:, :, 0] - tab.last_v[rows][:, None]
        np.subtract(vi[:, :, 1:], vi[:, :, :-1], out=dv[:, :, 1:])
        dw = np.empty_like(w)
        dw[:, :, 0] = w[:, :, 0] - tab.last_w[rows][:, None]
        np.subtract(w[:, :, 1:], w[:, :, :-1], out=dw[:, :, 1:])
        ok &= np.abs(dv) <= b3["dv_max"]
        ok &= np.abs(dw) <= b3["dw_max"]
        # kinematic consistency, as skyform verify checks it: each heading increment equals the
        # trapezoid of the turn-rate samples within turn_accel_max dt^2 / 4 (the bound any
        # motion with a turn rate changing no faster than turn_accel_max satisfies)
        dt = self.dt
        ang = np.arctan2(y, x)
        dh = np.empty_like(ang)
        dh[:, :, 0] = st.psi + ang[:, :, 0] - tab.last_h[rows][:, None]
        u, bb = seq["u"], seq["B"]
        dpsi = u[:, :-1] * dt + (0.5 * dt * dt) * bb[:, :-1]
        np.subtract(ang[:, :, 1:], ang[:, :, :-1], out=dh[:, :, 1:])
        dh = np.remainder(dh + math.pi, 2.0 * math.pi) - math.pi
        dh[:, :, 1:] += dpsi
        w_prev = np.empty_like(w)
        w_prev[:, :, 0] = tab.last_w[rows][:, None]
        w_prev[:, :, 1:] = w[:, :, :-1]
        dh -= (0.5 * dt) * (w + w_prev)
        ok &= np.abs(dh) <= tab.head_tol[rows][:, None, None]
        return ok.all(axis=2) & seq["steady"][None, :]

    def commit(self, tab: MemberTable, rows: slice, st: VSState, control: FloatArray) -> None:
        """Record the sample of ``rows`` at ``st`` under ``control`` (what the check verified)."""
        c = np.asarray(control, dtype=float)
        seq: dict[str, Any] = {
            "v0": st.v,
            "v1": np.zeros((1, 0)),
            "A0": np.full((1, 1), c[0]),
            "u": np.full((1, 1), st.u),
            "B": np.full((1, 1), c[1]),
        }
        if self.reconfigurable:
            seq["s"] = np.full((1, 1), st.s)
            seq["sd"] = np.full((1, 1), st.sd)
            seq["C"] = np.full((1, 1), c[2])
        x, y, vi, w, a, b = self.motion(tab, rows, st, seq)
        n = vi.shape[0]
        tab.record(
            rows,
            {
                "v": vi[:, 0, 0],
                "w": w[:, 0, 0],
                "x": x[:, 0, 0],
                "y": y[:, 0, 0],
                "h": st.psi + np.arctan2(y[:, 0, 0], x[:, 0, 0]),
                "a": np.broadcast_to(a, vi.shape)[:, 0, 0] if n else a,
                "b": np.broadcast_to(b, vi.shape)[:, 0, 0] if n else b,
            },
        )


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
        table = self._table(agents)
        return self.kernel.accept(table, slice(0, self.n), shared, candidates)

    def commit_all(
        self, agents: Sequence[Agent[VSState]], shared: VSState, control: FloatArray
    ) -> None:
        """All members commit at once."""
        self.kernel.commit(self._table(agents), slice(0, self.n), shared, control)

    def _table(self, agents: Sequence[Agent[VSState]]) -> MemberTable:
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
        out = self._nominal(st)
        self._nominal_cache = (st, out)
        return out

    def _nominal(self, st: VSState) -> tuple[float, float, float]:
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
        """Row 0: the backup law; then a grid between nominal, previous control and backup."""
        bk = self.kernel.backup(shared)
        a_n, _, c_n = self.nominal(shared)
        a_set = (a_n, 0.0)
        qs = [q for q in (shared.q - 1, shared.q, shared.q + 1) if abs(q) <= self.q_max]
        b_set = tuple(q * self.delta for q in qs)
        if self.setup.reconfigurable:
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
        """Build the plan from the agents' recorded samples (the values they checked)."""
        su = self.setup
        agents = result.agents
        table = self._table(agents)
        states = result.shared
        ns = len(states)
        if int(table.count[0]) == ns - 1:
            # the final sample starts the backup from the final state (verified at the last step)
            self.commit_all(agents, states[-1], self.kernel.backup(states[-1]))
        t = np.array([s.t for s in states])
        pn = np.array([s.north for s in states])[:, None]
        pe = np.array([s.east for s in states])[:, None]
        psi = np.array([s.psi for s in states])[:, None]
        cf, sf = np.cos(psi), np.sin(psi)
        lg = {k: v[:ns] for k, v in table.log.items()}
        north = pn + lg["a"] * cf - lg["b"] * sf
        east = pe + lg["a"] * sf + lg["b"] * cf
        heading = wrap_pi(psi + np.arctan2(lg["y"], lg["x"]))
        dz = self._climb(t, np.array([s.wp for s in states]), lg["v"], lg["w"])
        vehicles = []
        for i in range(len(su.ids)):
            tr = Track(
                t_s=t,
                north_m=north[:, i],
                east_m=east[:, i],
                up_m=float(su.up_m[i]) + dz,
                heading_rad=heading[:, i],
                airspeed_mps=lg["v"][:, i],
                turn_rate_rps=lg["w"][:, i],
            )
            vehicles.append(su.vehicle_plan(i, tr))
        extras = self._extras(result, states, planning or {})
        return Plan(su.name, dict(su.origin), su.dt, vehicles, extras)

    def _climb(
        self, t: FloatArray, wp: NDArray[np.int64], v: FloatArray, w: FloatArray
    ) -> FloatArray:
        """The formation's altitude change at each sample, m (zeros for a level mission).

        The vertical channel of :mod:`planner.core.vertical`: the leg to waypoint k flies to its
        ``up_m``.  The planar plan does not change; every member's samples are re-checked in 3-D
        (turn plus pull-up load factor, flight-path angle) and the climb is made gentler until
        they pass.

        Raises:
            ValueError: no climb profile passes (a member sits at its stall-in-turn floor), or
                the plan ends before the last altitude is reached.
        """
        su = self.setup
        z0 = float(np.mean(su.up_m))
        if np.all(np.isnan(su.waypoint_up)):
            return np.zeros_like(t)
        tgt_wp = np.empty(len(su.waypoints))
        cur = z0
        for k, up in enumerate(su.waypoint_up):
            cur = cur if math.isnan(up) else float(up)
            tgt_wp[k] = cur
        target = tgt_wp[np.minimum(wp, len(su.waypoints) - 1)]
        fraction = 0.7
        for _ in range(5):
            c_max, a_max = vertical_limits(su.envelopes, fraction)
            z, c = altitude_profile(t, target, z0, c_max, a_max)
            ok = all(
                bool(admissibility_3d(env, t, v[:, i], w[:, i], c).ok.all())
                for i, env in enumerate(su.envelopes)
            )
            if ok:
                break
            fraction *= 0.5
        else:
            raise ValueError(
                "no altitude profile keeps every member inside its envelope in 3-D (the planar "
                "plan leaves no stall margin for a pull-up)"
            )
        if abs(z[-1] - tgt_wp[-1]) > 0.5:
            raise ValueError(
                f"the plan ends {abs(z[-1] - tgt_wp[-1]):.0f} m short of the last altitude "
                f"({tgt_wp[-1]:g} m): the legs are too short for the climb at "
                f"{c_max:.2g} m/s; add a waypoint or a longer leg"
            )
        return z - z0

    def _extras(
        self, result: RunResult[VSState], states: list[VSState], planning: dict[str, Any]
    ) -> dict[str, Any]:
        su = self.setup
        offsets_by_wp = []
        for w in range(len(su.waypoints)):
            f = self.target_phase(w)
            offsets_by_wp.append(
                {
                    vid: {
                        "forward_m": float(su.phases[f, i, 0] + su.centre[0]),
                        "right_m": float(su.phases[f, i, 1] + su.centre[1]),
                    }
                    for i, vid in enumerate(su.ids)
                }
            )
        u = [s.u for s in states]
        stats = dict(result.traffic.per_step())
        stats.update(
            steps=len(states) - 1,
            fallback_steps=result.fallback_steps,
            candidates=len(self.candidates(states[0])),
            turn_rate_rate_step_rps2=self.delta,
            turn_rate_rate_max_rps2=self.beta,
            formation_turn_rate_limit_rps=self.u_lim / 0.85,
            max_abs_structure_turn_rate_rps=float(np.max(np.abs(u))),
            waypoints_reached=int(states[-1].wp),
            completed=bool(states[-1].wp >= len(su.waypoints)),
        )
        stats.update(planning)
        guide = [self.guide_point(s) for s in states]
        ref = {
            "t_s": [s.t for s in states],
            "guide_north_m": [g[0] for g in guide],
            "guide_east_m": [g[1] for g in guide],
            "north_m": [s.north for s in states],
            "east_m": [s.east for s in states],
            "heading_rad": [s.psi for s in states],
            "airspeed_mps": [s.v for s in states],
            "turn_rate_rps": u,
        }
        formation: dict[str, Any] = {
            "type": su.mission_type,
            "waypoints": [{"north_m": float(a), "east_m": float(b)} for a, b in su.waypoints],
            "acceptance_radius_m": su.acceptance_radius,
            "cruise_mps": su.cruise,
            "min_separation_m": su.min_separation,
            "shapes": list(su.shapes),
            "phases": [
                {
                    vid: {
                        "forward_m": float(p[i, 0] + su.centre[0]),
                        "right_m": float(p[i, 1] + su.centre[1]),
                    }
                    for i, vid in enumerate(su.ids)
                }
                for p in su.phases
            ],
            "structure_centre": {"forward_m": su.centre[0], "right_m": su.centre[1]},
            "reference": ref,
        }
        if su.reconfigurable:
            formation["reference"]["progress"] = [s.s for s in states]
            formation["reference"]["phase"] = [s.phase for s in states]
        formation["offsets_by_waypoint"] = offsets_by_wp
        return {"offsets": list(su.shapes), "formation": formation, "planning": stats}


# --------------------------------------------------------------------------------------------
# building from a mission
# --------------------------------------------------------------------------------------------
def _slots_array(ids: Sequence[str], offsets: dict[str, Any]) -> FloatArray:
    return np.array(
        [[float(offsets[i]["forward_m"]), float(offsets[i]["right_m"])] for i in ids],
        dtype=float,
    )


def fit_start(
    spec: MissionSpec, slots: FloatArray, tol_m: float | None = None
) -> tuple[float, float, float, float]:
    """Reference point (north, east), heading and speed that fit the vehicles to their slots.

    Raises:
        InfeasibleStartError: naming the vehicle whose heading, airspeed or position does not
            match a common straight flight with the slots.
    """
    vs = spec.vehicles
    h = np.array([v.initial.heading_rad for v in vs])
    spd = np.array([v.initial.airspeed_mps for v in vs])
    psi = math.atan2(float(np.mean(np.sin(h))), float(np.mean(np.cos(h))))
    v0 = float(np.mean(spd))
    for v in vs:
        dh = abs(float(wrap_pi(v.initial.heading_rad - psi)))
        if dh > math.radians(1.0):
            raise InfeasibleStartError(
                f"vehicle {v.id!r}: initial heading differs from the formation's "
                f"{math.degrees(psi):.2f} deg by {math.degrees(dh):.2f} deg (limit 1 deg)"
            )
        if abs(v.initial.airspeed_mps - v0) > 0.01 * v0:
            raise InfeasibleStartError(
                f"vehicle {v.id!r}: initial airspeed {v.initial.airspeed_mps:g} m/s differs from "
                f"the formation's common {v0:g} m/s by more than 1 %"
            )
    c, s = math.cos(psi), math.sin(psi)
    pos = np.array([[v.initial.north_m, v.initial.east_m] for v in vs])
    world = np.stack([slots[:, 0] * c - slots[:, 1] * s, slots[:, 0] * s + slots[:, 1] * c], 1)
    ref = pos - world
    p0 = np.median(ref, axis=0)  # robust: one misplaced vehicle does not drag the others
    if tol_m is None:
        d = np.hypot(*(slots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
        spacing = float(np.min(d[d > 0])) if np.any(d > 0) else 1.0
        tol_m = 0.05 * spacing
    errs = np.hypot(*(ref - p0).T)
    i = int(np.argmax(errs))
    if errs[i] > tol_m:
        raise InfeasibleStartError(
            f"vehicle {vs[i].id!r}: initial position is {float(errs[i]):.3g} m from its slot "
            f"(tolerance {tol_m:.3g} m, 5 % of the smallest spacing)"
        )
    p0 = ref.mean(axis=0)  # all inside the tolerance: the least-squares fit
    return float(p0[0]), float(p0[1]), psi, v0


def setup_from_spec(
    spec: MissionSpec,
    phases: FloatArray,
    shape_phase: Sequence[int],
    shape_from_wp: Sequence[int],
    shapes: Sequence[dict[str, Any]],
    reconfigurable: bool,
    min_separation: float,
) -> FormationSetup:
    """Common part of the rigid and reconfiguration builders."""
    task = spec.task
    phases = np.asarray(phases, dtype=float)
    start = fit_start(spec, phases[0])
    centre = phases.reshape(-1, 2).mean(axis=0)
    c, s = math.cos(start[2]), math.sin(start[2])
    start = (
        start[0] + centre[0] * c - centre[1] * s,
        start[1] + centre[0] * s + centre[1] * c,
        start[2],
        start[3],
    )
    wind = (spec.wind.north_mps, spec.wind.east_mps) if spec.wind else (0.0, 0.0)
    return FormationSetup(
        **team_fields(spec),
        phases=phases - centre,
        shape_phase=tuple(shape_phase),
        shape_from_wp=tuple(shape_from_wp),
        waypoints=np.array([[w["north_m"], w["east_m"]] for w in task["waypoints"]], float),
        waypoint_up=np.array(
            [math.nan if w.get("up_m") is None else w["up_m"] for w in task["waypoints"]], float
        ),
        dt=float(task["dt_s"]),
        duration_max=float(task["duration_max_s"]),
        cruise=float(task["cruise_mps"]),
        acceptance_radius=float(task["acceptance_radius_m"]),
        wind=wind,
        reconfigurable=reconfigurable,
        min_separation=float(min_separation),
        start=start,
        centre=(float(centre[0]), float(centre[1])),
        mission_type=str(task["type"]),
        shapes=tuple(shapes),
    )


def min_spacing(slots: FloatArray) -> float:
    """Smallest pairwise distance between slots (inf for one vehicle), m."""
    n = slots.shape[0]
    if n < 2:
        return math.inf
    i, j = np.triu_indices(n, 1)
    return float(np.min(np.hypot(*(slots[i] - slots[j]).T)))


def build_rigid_formation(spec: MissionSpec) -> FormationProblem:
    """MissionSpec (type ``rigid_formation``) -> problem."""
    ids = [v.id for v in spec.vehicles]
    offsets = spec.task["offsets"]
    slots = _slots_array(ids, offsets)
    shape = {"from_waypoint": 0, "offsets": {k: dict(offsets[k]) for k in ids}}
    setup = setup_from_spec(spec, slots[None], [0], [0], [shape], False, 0.0)
    return FormationProblem(setup)


# --------------------------------------------------------------------------------------------
# scaling workload (benchmarks/ calls these)
# --------------------------------------------------------------------------------------------
def grid_formation_spec(
    n: int,
    spacing_m: float = 50.0,
    airframe_name: str = "c172p",
    dt_s: float = 0.1,
    duration_s: float = 600.0,
) -> MissionSpec:
    """A rigid formation of ``n`` identical airframes on a square grid (``spacing_m``), flying
    north at cruise to a waypoint and then turning 90 degrees right to a second one."""
    from planner.core.airframes import airframe
    from planner.core.spec import InitialState, VehicleSpec

    af = airframe(airframe_name)
    side = math.ceil(math.sqrt(n))
    slots = [
        (-(k // side) * spacing_m, (k % side - 0.5 * (side - 1)) * spacing_m) for k in range(n)
    ]
    vehicles = tuple(
        VehicleSpec(
            id=f"u{k}",
            sysid=1 + k % 254,
            airframe=airframe_name,
            envelope=af.envelope,
            initial=InitialState(a, b, 300.0, 0.0, af.cruise_mps),
            link=f"udpout:127.0.0.1:{20000 + k}",
        )
        for k, (a, b) in enumerate(slots)
    )
    # first leg: one minute of flight; the second starts with a 90 degree right turn and is
    # long enough for the formation's own (outer-member limited) turn radius
    sl = np.array(slots)
    sl = sl - sl.mean(axis=0)
    u_lim = formation_turn_rate_limit([af.envelope] * n, sl[:, 0], sl[:, 1], af.cruise_mps)
    leg = 60.0 * af.cruise_mps
    leg2 = leg + 4.0 * af.cruise_mps / max(0.7 * u_lim, 1e-6)
    task = {
        "type": "rigid_formation",
        "dt_s": dt_s,
        "duration_max_s": duration_s,
        "cruise_mps": af.cruise_mps,
        "acceptance_radius_m": 0.1 * leg,
        "waypoints": [{"north_m": leg, "east_m": 0.0}, {"north_m": leg, "east_m": leg2}],
        "offsets": {
            v.id: {"forward_m": a, "right_m": b} for v, (a, b) in zip(vehicles, slots, strict=True)
        },
    }
    return MissionSpec(
        name=f"grid_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=vehicles,
        wind=None,
        task=task,
    )
