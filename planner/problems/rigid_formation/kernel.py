"""The member-side feasibility check of the formation problems (pure kinematics, vectorised).

:class:`Kernel` is what every agent runs on its own row of the :class:`MemberTable`, and what
the centralised engine runs on all rows at once (same arithmetic): for each candidate of the
shared structure rates, the member's next sample and the backup from there, simulated exactly
at the sample period until the straight steady state, against its envelope.  The turn rate
lives on an integer grid (:func:`turn_law`, :func:`backup_grid`), so the backup verified at one
step is reproduced bit for bit at the next (see :mod:`planner.problems.rigid_formation.problem`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.virtual_structure import VSState, blend, member_motion, rigid_motion
from planner.problems.rigid_formation.setup import FormationSetup

FloatArray = NDArray[np.float64]

#: Relative shrink of every limit in the agents' checks (covers float rounding, never physics).
GUARD = 1e-7

#: Longest backup horizon allowed, samples (a design bound: beta and gamma are chosen to fit).
MAX_BACKUP_SAMPLES = 2000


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
            if float(np.min(sd1)) < 0.0:  # the backup needs a step to bring s' back to 0
                n_s = max(n_s, 2)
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
            # s' of the backup: sd1 at sample k + 1 as the candidate leaves it (negative only by
            # rounding: the candidates keep s' >= 0), then ramped down by gamma dt to 0 (from a
            # negative sd1 the backup's C = -sd1 / dt brings it to 0 in one step)
            np.maximum(sdb[:, 1:], 0.0, out=sdb[:, 1:])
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
        dh = wrap_pi(dh)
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
