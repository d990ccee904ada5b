"""One radar-deception agent: a UAV engaging one radar, owning lam, lam', lam'' and its envelope."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.plan import Track
from planner.core.spec import VehicleSpec
from planner.engine.problem import Agent, AgentReply
from planner.problems.radar_deception.kernel import (
    EnvArrays,
    lam_for_airspeed,
    pad_sequences,
    start_air_velocity,
    uav_eval,
)
from planner.problems.radar_deception.lattice import OPTIONS, LocalBackup, stop_error
from planner.problems.radar_deception.phantom import PhantomModel, PhantomRollout, PhantomState

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass
class _Eval:
    """One agent's evaluation of one step (kept until commit).

    Attributes:
        shared, key: the state and candidate bytes it belongs to.
        ok: (K, O) candidate x option acceptable.
        opt_cost: (O,) local cost of each option.
        lam1: (O,) lam after the step.
        v, w, vn, ve: (K, O) the UAV's next sample (speed, turn rate, horizontal velocity).
    """

    shared: PhantomState
    key: bytes
    ok: BoolArray
    opt_cost: FloatArray
    lam1: FloatArray
    v: FloatArray
    w: FloatArray
    vn: FloatArray
    ve: FloatArray


class DeceptionAgent(Agent[PhantomState]):
    """One UAV engaging one radar: owns lam, lam', lam'' and its envelope; records samples."""

    def __init__(
        self,
        index: int,
        vehicle: VehicleSpec,
        radar: FloatArray,
        lam0: float,
        phantom: PhantomModel,
        d_ref_m: float,
        phantom_up_m: float,
        wind: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.index = index
        self.vehicle = vehicle
        self.env = env = vehicle.envelope
        self.radar = np.asarray(radar, dtype=float)
        self.phantom = phantom
        self.dt = dt = phantom.dt
        self.lam = float(lam0)
        self.n1 = 0  # lam' = n1 * q1
        self.n2 = 0  # lam'' = n2 * J dt
        # lam''' = J: its turn-rate effect J dt d/v_min is a quarter of the turn-accel budget
        self.jerk = 0.25 * env.turn_accel_max_rps2 * env.v_min_mps / d_ref_m
        self.q1 = self.jerk * dt * dt / 2.0
        # |lam''| * d_ref <= half the speed-rate limit
        self.nmax = max(1, int(0.5 * env.accel_max_mps2 / d_ref_m / (self.jerk * dt)))
        self.backup = LocalBackup(self.nmax)
        #: preferred airspeed (middle of the band): the straightened state's target
        self.v_pref = 0.5 * (env.v_min_mps + env.v_max_mps)
        #: lam' caps (local goal only): radial speed lam'|D| <= 25 % of the speed band, climb
        #: rate lam' * D_up <= half the limit
        du = abs(phantom_up_m - self.radar[2])
        self.radial_cap_mps = 0.25 * (env.v_max_mps - env.v_min_mps)
        self.l1_climb_cap = 0.5 * env.climb_rate_max_mps / du if du > 0 else math.inf
        self.tau_s = 10.0  # time constant of lam -> v_pref / V
        self._eval: _Eval | None = None
        self.samples: list[tuple[float, ...]] = []  # (t, n, e, u, heading, v, w, lam, lamd)
        self.v_last = 0.0
        self.w_last = 0.0
        self.envs = EnvArrays.of([env])
        self.wind = (float(wind[0]), float(wind[1]))
        self._radar1 = self.radar[None, :]
        self._q1_1 = np.array([self.q1])
        self._jerk1 = np.array([self.jerk])

    # --- local options ---------------------------------------------------------------------
    def target_n1(self, shared: PhantomState) -> int:
        """lam' the local goal wants (n1 units, even): lam -> v_pref / V in ~tau_s."""
        target = lam_for_airspeed(self.v_pref, shared, self.wind)
        r = self.radar
        d = math.dist((shared.north_m, shared.east_m, shared.up_m), (r[0], r[1], r[2]))
        cap = min(self.radial_cap_mps / d, self.l1_climb_cap)
        err = target - self.lam
        # a lam' that can still be braked in time at half the lam'' limit
        brake = math.sqrt(2.0 * 0.5 * self.nmax * self.jerk * self.dt * abs(err))
        l1 = math.copysign(min(cap, brake, abs(err) / self.tau_s), err)
        return 2 * round(l1 / (2.0 * self.q1))

    def options(self, shared: PhantomState) -> tuple[NDArray[np.int64], BoolArray, FloatArray]:
        """Per option j in {-1, 0, 1}: the local sequence (O, L+1, 3) padded with zeros, which
        options have a backup, and each option's local cost (stop error to the target)."""
        tgt = self.target_n1(shared)
        n1, n2 = self.n1, self.n2
        seq, valid = self.backup.options(n1, n2)
        brake = -1 if n2 > 0 else (1 if n2 < 0 else 0)
        cost = [
            abs(stop_error(n1 + 2 * n2 + j, n2 + j, tgt))
            + (0.0 if j == brake else 0.5 if j == 0 else 0.75)
            if ok
            else math.inf
            for j, ok in zip((-1, 0, 1), valid.tolist(), strict=True)
        ]
        return seq, valid, np.array(cost)

    # --- Agent interface -------------------------------------------------------------------
    def evaluate(self, shared: PhantomState, candidates: FloatArray) -> AgentReply:
        """K-bit mask: candidate k accepted iff some option keeps the next sample and the
        backup tail admissible."""
        seq, valid, cost = self.options(shared)
        h = max(self.phantom.horizon_for(shared, candidates), seq.shape[1] - 1)
        seq = pad_sequences(seq[None], h)
        ph = self.phantom.rollout(shared, candidates, h)
        ok, lam1, nxt = uav_eval(
            self.dt,
            self._radar1,
            self.envs,
            np.array([self.lam]),
            np.array([self.v_last]),
            np.array([self.w_last]),
            seq,
            valid[None],
            self._q1_1,
            self._jerk1,
            ph,
            shared.up_m,
            self.wind,
        )
        self.store(shared, candidates, ok[0], cost, lam1[0], tuple(a[0] for a in nxt))
        return AgentReply(self.index, ok[0].any(axis=1))

    def store(
        self,
        shared: PhantomState,
        candidates: FloatArray,
        ok: BoolArray,
        cost: FloatArray,
        lam1: FloatArray,
        nxt: tuple[FloatArray, ...],
    ) -> None:
        """Keep one step's evaluation for :meth:`commit`."""
        self._eval = _Eval(shared, candidates.tobytes(), ok, cost, lam1, *nxt)

    def commit(self, shared: PhantomState, control: FloatArray) -> None:
        """Follow the team's choice with the best acceptable local option; record the sample."""
        ev = self._eval
        if ev is None or ev.shared is not shared:
            raise RuntimeError("commit without a matching evaluate")
        cands = np.frombuffer(ev.key, dtype=float).reshape(-1, 2)
        rows = np.flatnonzero(np.all(cands == control[None, :], axis=1))
        if rows.size == 0:
            raise RuntimeError("committed control is not one of the evaluated candidates")
        self.commit_row(shared, int(rows[0]), self.phantom.rollout(shared, cands, 1))

    def commit_row(self, shared: PhantomState, k: int, ph: PhantomRollout) -> None:
        """Commit candidate row ``k`` of the last evaluation (``ph``: its phantom rollout)."""
        ev = self._eval
        if ev is None or ev.shared is not shared:
            raise RuntimeError("commit without a matching evaluate")
        okk = ev.ok[k]
        if not okk.any():
            raise AssertionError(f"agent {self.index}: committed candidate {k} it rejected")
        o = int(np.argmin(np.where(okk, ev.opt_cost, np.inf)))
        j = int(OPTIONS[o])
        self.n1, self.n2 = self.n1 + 2 * self.n2 + j, self.n2 + j
        self.lam = float(ev.lam1[o])
        self.v_last = float(ev.v[k, o])
        self.w_last = float(ev.w[k, o])
        self._record(
            float(ph.north[k, 1]),
            float(ph.east[k, 1]),
            shared.t_s + self.dt,
            shared.up_m,
            float(ev.vn[k, o]),
            float(ev.ve[k, o]),
        )
        self._eval = None

    @property
    def lamd(self) -> float:
        """lam', 1/s."""
        return self.n1 * self.q1

    def _record(self, pn: float, pe: float, t: float, pu: float, vn: float, ve: float) -> None:
        r = self.radar
        lam = self.lam
        n = r[0] + lam * (pn - r[0])
        e = r[1] + lam * (pe - r[1])
        u = r[2] + lam * (pu - r[2])
        hdg = math.atan2(ve, vn)
        gs = math.hypot(vn + self.wind[0], ve + self.wind[1])  # horizontal ground speed
        self.samples.append((t, n, e, u, hdg, self.v_last, self.w_last, lam, self.lamd, gs))

    def start(self, x: PhantomState) -> None:
        """Record sample 0 (lam' = lam'' = 0: parallel to the phantom at lam V, straight)."""
        vn, ve = start_air_velocity(self.lam, x, self.wind)
        self.v_last = math.hypot(vn, ve)
        self.w_last = 0.0  # the phantom starts straight (U = 0) and lam'' = 0
        self._record(x.north_m, x.east_m, x.t_s, x.up_m, vn, ve)

    def track(self) -> Track:
        """The recorded samples as a :class:`~planner.core.plan.Track`."""
        a = np.array(self.samples, dtype=float)
        return Track(
            t_s=a[:, 0],
            north_m=a[:, 1],
            east_m=a[:, 2],
            up_m=a[:, 3],
            heading_rad=np.asarray(wrap_pi(a[:, 4])),
            airspeed_mps=a[:, 5],
            turn_rate_rps=a[:, 6],
        )
