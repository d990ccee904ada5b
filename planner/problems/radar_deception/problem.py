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

Backup law (row 0 of the candidates, and the local option :func:`steer` picks towards
``lam' = 0``): ``V' = 0``; ``|U|`` ramps to 0 by ``c_U = j_b dt`` per step; locally
``(lam', lam'')`` is brought to (0, 0) by a jerk-limited integer law.  It reaches the steady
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

from planner.core.envelope import Envelope, admissibility
from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track, VehiclePlan
from planner.core.spec import MissionSpec, VehicleSpec
from planner.engine.centralised import run_centralised
from planner.engine.distributed import run
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Exact state grids (powers of two, so quantising and the backup ramps are exact in floats).
Q_V = 2.0**-36  # phantom speed, m/s   (exact up to 2^53 * Q_V ~ 1.3e5 m/s)
Q_U = 2.0**-44  # phantom turn rate, rad/s   (exact up to ~510 rad/s)

#: Largest distance (m) of a vehicle's initial position from its line of sight.
LOS_START_TOL_M = 1.0
#: Largest relative mismatch between a vehicle's initial airspeed and lam * V.
SPEED_START_TOL = 0.01
#: Largest mismatch between a vehicle's initial heading and the phantom's, rad.
HEADING_START_TOL_RAD = math.radians(2.0)
#: lam is kept in [LAM_MIN, LAM_MAX] (strictly between radar and phantom).
LAM_MIN = 1e-3
LAM_MAX = 1.0 - 1e-3
#: Fraction of a limit the candidate grids use (keeps quantisation inside the limits).
RATE_FRACTION = 0.98

_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)


def _quant(x: FloatArray | float, q: float) -> FloatArray:
    """Round to the grid ``q`` (a power of two: exact)."""
    return np.round(np.asarray(x, dtype=float) / q) * q


def _ramp(x0: FloatArray, c: float | FloatArray, m: FloatArray) -> FloatArray:
    """``sign(x0) * max(|x0| - m c, 0)``: the backup ramp after m steps (exact on the grid)."""
    return np.sign(x0) * np.maximum(np.abs(x0) - m * c, 0.0)


@dataclass(frozen=True)
class PhantomState:
    """The shared virtual state: the phantom at one sample.

    Attributes:
        t_s: time, s.
        north_m, east_m, up_m: position, m (``up_m`` is constant: the phantom flies level).
        heading_rad: heading, rad (not wrapped: the grid arithmetic must stay exact).
        airspeed_mps: speed V, m/s (on the grid :data:`Q_V`).
        turn_rate_rps: turn rate U, rad/s (on the grid :data:`Q_U`).
        accel_mps2: dV/dt over the step that ended here, m/s^2.
        turn_accel_rps2: dU/dt over the step that ended here, rad/s^2.
    """

    t_s: float
    north_m: float
    east_m: float
    up_m: float
    heading_rad: float
    airspeed_mps: float
    turn_rate_rps: float
    accel_mps2: float = 0.0
    turn_accel_rps2: float = 0.0


@dataclass(frozen=True)
class PhantomRollout:
    """Phantom samples 0..H for every candidate: step 0 applies the candidate, then the backup.

    Attributes:
        candidates: (K, 2) rates (dV/dt, dU/dt).
        v, u, psi, north, east: (K, H+1) speed, turn rate, heading, position.
        cpsi, spsi: (K, H+1) cos/sin of the heading.
        acc: (K, H+1) dV/dt over the step ending at each sample (column 0: the state's own).
    """

    candidates: FloatArray
    v: FloatArray
    u: FloatArray
    psi: FloatArray
    north: FloatArray
    east: FloatArray
    cpsi: FloatArray
    spsi: FloatArray
    acc: FloatArray

    @property
    def horizon(self) -> int:
        """Number of steps H."""
        return int(self.v.shape[1] - 1)

    def derivatives(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(P'_N, P'_E, P''_N, P''_E), each (K, H+1); P'' with the step's dV/dt (left limit)."""
        d = self.__dict__.get("_deriv")
        if d is None:
            vu = self.v * self.u
            d = (
                self.v * self.cpsi,
                self.v * self.spsi,
                self.acc * self.cpsi - vu * self.spsi,
                self.acc * self.spsi + vu * self.cpsi,
            )
            object.__setattr__(self, "_deriv", d)
        return d


class PhantomModel:
    """The phantom's envelope, backup law and exact step/rollout (a pure function of its inputs).

    Every agent would hold its own copy in a deployed system (the seed's "necessary redundancy");
    in-process they share one, which memoises the last rollout (same inputs, same numbers).
    """

    def __init__(self, env: Envelope, dt_s: float) -> None:
        self.env = env
        self.dt = float(dt_s)
        #: backup ramp of |U| per step (rad/s), on the grid
        self.c_u = float(_quant(RATE_FRACTION * env.turn_accel_max_rps2 * self.dt, Q_U))
        if self.c_u <= 0:
            raise ValueError("phantom turn_accel_max too small for the turn-rate grid")
        self._memo: tuple[PhantomState, bytes, PhantomRollout] | None = None
        self._h_memo: tuple[PhantomState, FloatArray, int] | None = None

    def horizon_for(self, x: PhantomState, cands: FloatArray) -> int:
        """Rollout length that reaches the steady state for every candidate: the backup steps
        until |U| = 0 from the largest next turn rate, +1 for float rounding of the ratio, +2
        so the last two samples are straight."""
        memo = self._h_memo
        if memo is not None and memo[0] is x and memo[1] is cands:
            return memo[2]
        u1 = _quant(x.turn_rate_rps + cands[:, 1] * self.dt, Q_U)
        m = float(np.max(np.abs(u1))) if u1.size else 0.0
        h = 3 + math.ceil(m / self.c_u)
        self._h_memo = (x, cands, h)
        return h

    def rollout(self, x: PhantomState, cands: FloatArray, horizon: int) -> PhantomRollout:
        """Samples 0..H of every candidate (K, 2) followed by the backup law (exact)."""
        key = cands.tobytes()
        if self._memo is not None:
            mx, mk, mr = self._memo
            if mx is x and mk == key and mr.horizon >= horizon:
                return mr
        r = self._rollout(x, cands, horizon)
        self._memo = (x, key, r)
        return r

    def _rollout(self, x: PhantomState, cands: FloatArray, horizon: int) -> PhantomRollout:
        dt = self.dt
        k = cands.shape[0]
        v1 = _quant(x.airspeed_mps + cands[:, 0] * dt, Q_V)
        u1 = _quant(x.turn_rate_rps + cands[:, 1] * dt, Q_U)
        m = np.arange(horizon, dtype=float)
        v = np.empty((k, horizon + 1))
        u = np.empty((k, horizon + 1))
        v[:, 0] = x.airspeed_mps
        u[:, 0] = x.turn_rate_rps
        v[:, 1:] = v1[:, None]
        u[:, 1:] = _ramp(u1[:, None], self.c_u, m[None, :])
        inc = (u[:, :-1] + u[:, 1:]) * (0.5 * dt)
        psi = np.empty((k, horizon + 1))
        psi[:, 0] = x.heading_rad
        psi[:, 1:] = inc
        psi = np.cumsum(psi, axis=1)
        # position increments: 4-point Gauss-Legendre on the exact (quadratic-heading,
        # linear-speed) step; error ~1e-12 m for the angles a step can turn
        tau = 0.5 * dt * (_GL_X + 1.0)  # (G,)
        w = 0.5 * dt * _GL_W
        u0 = u[:, :-1, None]
        du = (u[:, 1:] - u[:, :-1])[:, :, None]
        ang = psi[:, :-1, None] + u0 * tau + du * (tau * tau / (2.0 * dt))
        vv = v[:, :-1, None] + (v[:, 1:] - v[:, :-1])[:, :, None] * (tau / dt)
        north = np.empty((k, horizon + 1))
        east = np.empty((k, horizon + 1))
        north[:, 0] = x.north_m
        east[:, 0] = x.east_m
        north[:, 1:] = np.sum(w * vv * np.cos(ang), axis=2)
        east[:, 1:] = np.sum(w * vv * np.sin(ang), axis=2)
        north = np.cumsum(north, axis=1)
        east = np.cumsum(east, axis=1)
        acc = np.empty((k, horizon + 1))
        acc[:, 0] = x.accel_mps2
        acc[:, 1:] = (v[:, 1:] - v[:, :-1]) / dt
        return PhantomRollout(cands, v, u, psi, north, east, np.cos(psi), np.sin(psi), acc)

    def next_state(self, x: PhantomState, cands: FloatArray, row: int) -> PhantomState:
        """The phantom state after one step of candidate ``row`` (from the rollout: bit-exact)."""
        r = self.rollout(x, cands, 1)
        return PhantomState(
            t_s=x.t_s + self.dt,
            north_m=float(r.north[row, 1]),
            east_m=float(r.east[row, 1]),
            up_m=x.up_m,
            heading_rad=float(r.psi[row, 1]),
            airspeed_mps=float(r.v[row, 1]),
            turn_rate_rps=float(r.u[row, 1]),
            accel_mps2=float(r.acc[row, 1]),
            turn_accel_rps2=float((r.u[row, 1] - r.u[row, 0]) / self.dt),
        )

    def sample_ok(self, x: PhantomState, cands: FloatArray) -> BoolArray:
        """Which candidates keep the phantom's next sample admissible (its tail then is too)."""
        env, dt = self.env, self.dt
        v1 = _quant(x.airspeed_mps + cands[:, 0] * dt, Q_V)
        u1 = _quant(x.turn_rate_rps + cands[:, 1] * dt, Q_U)
        return _margins_ok(
            env,
            v1,
            np.abs(u1),
            v1,
            np.abs(v1 - x.airspeed_mps) / dt,
            np.abs(u1 - x.turn_rate_rps) / dt,
        )


def _margins_ok(
    env: Envelope,
    v: FloatArray,
    aw: FloatArray,
    vh: FloatArray,
    dv: FloatArray,
    dw: FloatArray,
) -> BoolArray:
    """Every envelope margin >= 0 (same formulas as :func:`planner.core.envelope.admissibility`,
    radius with the horizontal speed ``vh``: stricter)."""
    g = env.g_mps2
    n = np.sqrt(1.0 + (v * aw / g) ** 2)
    floor = np.maximum(env.v_min_mps, env.stall_margin * env.v_stall_mps * np.sqrt(n))
    return (
        (v >= floor)
        & (v <= env.v_max_mps)
        & (aw * v <= g * math.tan(env.bank_max_rad))
        & (aw * env.r_min_m <= vh)
        & (dv <= env.accel_max_mps2)
        & (dw <= env.turn_accel_max_rps2)
    )


@dataclass
class _EnvArrays:
    """Envelope limits of several UAVs as (N,) arrays (for the vectorised check)."""

    v_min: FloatArray
    v_max: FloatArray
    vs_m: FloatArray  # stall_margin * v_stall
    g: FloatArray
    gtan: FloatArray
    r_min: FloatArray
    acc: FloatArray
    tacc: FloatArray
    climb: FloatArray

    @classmethod
    def of(cls, envs: Sequence[Envelope]) -> _EnvArrays:
        def a(f: Any) -> FloatArray:
            return np.array([f(e) for e in envs], dtype=float)

        return cls(
            a(lambda e: e.v_min_mps),
            a(lambda e: e.v_max_mps),
            a(lambda e: e.stall_margin * e.v_stall_mps),
            a(lambda e: e.g_mps2),
            a(lambda e: e.g_mps2 * math.tan(e.bank_max_rad)),
            a(lambda e: e.r_min_m),
            a(lambda e: e.accel_max_mps2),
            a(lambda e: e.turn_accel_max_rps2),
            a(lambda e: e.climb_rate_max_mps),
        )


# --- the local (per-UAV) state: lam and an exact integer lattice for lam', lam'' ----------
#
# lam''' (the local control) is J * j with j in {-1, 0, +1} held over a step, so lam'' is
# continuous (the UAV's acceleration, hence its turn rate, never jumps).  With lam'' = n2 * q2,
# q2 = J dt and lam' = n1 * q1, q1 = J dt^2 / 2, one step is the integer map
#     n2' = n2 + j,    n1' = n1 + 2 n2 + j
# (exact).  n1 + n2 mod 2 is invariant and the start (0, 0) is even, so every reachable state is
# even.  The local backup is the integer law :func:`steer` towards n1 = 0: it reaches (0, 0)
# exactly in finitely many steps (checked exhaustively in the tests), and its tail from the next
# state is the suffix of the tail from this one (integers: no rounding at all).

OPTIONS = np.array([-1, 0, 1])


def _stop_error(n1: int, n2: int, target: int) -> int:
    """Where n1 ends (minus ``target``) if lam'' is ramped to 0 from now on."""
    return n1 - target + (n2 * abs(n2))


def steer(n1: int, n2: int, target: int, nmax: int) -> int:
    """The integer law driving lam' (n1) to ``target`` with |lam''| <= nmax: the option j in
    {-1, 0, 1} whose predicted stop error is smallest; ties prefer braking, then j = 0."""
    best, best_cost = 0, math.inf
    brake = -1 if n2 > 0 else (1 if n2 < 0 else 0)
    for j in (-1, 0, 1):
        m2 = n2 + j
        if abs(m2) > nmax:
            continue
        m1 = n1 + 2 * n2 + j
        cost = abs(_stop_error(m1, m2, target)) + (0.0 if j == brake else 0.5 if j == 0 else 0.75)
        if cost < best_cost:
            best, best_cost = j, cost
    return best


#: longest local backup accepted (steps); beyond this a state counts as not recoverable
TAIL_MAX = 4000


class LocalBackup:
    """Memoised local backup tails: from (n1, n2), the integer sequence to (0, 0)."""

    def __init__(self, nmax: int) -> None:
        self.nmax = int(nmax)
        self._memo: dict[tuple[int, int], NDArray[np.int64] | None] = {}
        self._opt_memo: dict[tuple[int, int], tuple[NDArray[np.int64], BoolArray]] = {}

    def options(self, n1: int, n2: int) -> tuple[NDArray[np.int64], BoolArray]:
        """From (n1, n2), per option j in :data:`OPTIONS`: the sequence (O, L+1, 3) (row 0 the
        current state with j, then the option's backup tail, zero-padded) and which options
        have a backup (memoised per state)."""
        key = (n1, n2)
        got = self._opt_memo.get(key)
        if got is not None:
            return got
        tails = [self.tail(n1 + 2 * n2 + j, n2 + j) for j in OPTIONS.tolist()]
        valid = np.array([t is not None for t in tails])
        length = 1 + max((t.shape[0] for t in tails if t is not None), default=1)
        seq = np.zeros((OPTIONS.size, length, 3), dtype=np.int64)
        for o, t in enumerate(tails):
            seq[o, 0] = (n1, n2, OPTIONS[o])
            if t is not None:
                seq[o, 1 : 1 + t.shape[0]] = t
        seq.setflags(write=False)
        valid.setflags(write=False)
        self._opt_memo[key] = (seq, valid)
        return seq, valid

    def tail(self, n1: int, n2: int) -> NDArray[np.int64] | None:
        """(L+1, 3) rows (n1, n2, j) from (n1, n2) until (0, 0) (last row j = 0), or None when
        the backup does not reach (0, 0) within :data:`TAIL_MAX` steps or breaks |n2| <= nmax.

        Every state on the way is memoised as a suffix of the same array (the law is Markov:
        the tail of a later state *is* the suffix)."""
        memo = self._memo
        key = (n1, n2)
        if key in memo:
            return memo[key]
        rows: list[tuple[int, int, int]] = []
        a, b = n1, n2
        rest: NDArray[np.int64] | None = None
        found = False
        if abs(b) <= self.nmax:
            for _ in range(TAIL_MAX):
                if (a, b) in memo:
                    rest, found = memo[(a, b)], True
                    break
                if (a, b) == (0, 0):
                    rest, found = np.zeros((1, 3), dtype=np.int64), True
                    break
                j = steer(a, b, 0, self.nmax)
                rows.append((a, b, j))
                a, b = a + 2 * b + j, b + j
        if not found or rest is None:
            # only the start is marked: a later state on this path may still have a short tail
            memo[key] = None
            return None
        head = np.array(rows, dtype=np.int64).reshape(-1, 3)
        out = np.concatenate([head, rest])
        for i, r in enumerate(rows):
            memo[(r[0], r[1])] = out[i:]
        memo.setdefault((0, 0), np.zeros((1, 3), dtype=np.int64))
        return out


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


def _uav_eval(
    dt: float,
    radar: FloatArray,
    env: _EnvArrays,
    lam0: FloatArray,
    v_last: FloatArray,
    w_last: FloatArray,
    seq: NDArray[np.int64],
    valid: BoolArray,
    q1: FloatArray,
    jerk: FloatArray,
    ph: PhantomRollout,
    up: float,
    wind: tuple[float, float] = (0.0, 0.0),
) -> tuple[BoolArray, FloatArray, tuple[FloatArray, ...]]:
    """Check N UAVs x K candidates x O options over samples 1..H (vectorised).

    ``seq`` (N, O, H+1, 3) holds the integer local state (n1, n2, j) at samples 0..H (sample 0:
    the current state with j = the option); ``valid`` (N, O) marks options whose backup exists.
    ``wind`` (north, east), m/s: airspeed, heading and turn rate are those of the air-relative
    velocity (ground velocity minus wind; the wind is constant, so the acceleration is the
    same).  Returns ok (N, K, O), lam after one step (N, O) and the next sample's (v, w, vn, ve)
    (air-relative), each (N, K, O).
    """
    h = seq.shape[2] - 1
    q1_ = q1[:, None, None]
    l1 = seq[..., 0] * q1_  # lam' (N, O, H+1)
    l2 = seq[..., 1] * (q1_ * (2.0 / dt))  # lam'' = n2 * J dt
    l3 = seq[..., 2] * jerk[:, None, None]
    inc = l1[..., :-1] * dt + l2[..., :-1] * (0.5 * dt * dt) + l3[..., :-1] * (dt**3 / 6.0)
    lam = np.empty_like(l1)
    lam[..., 0] = lam0[:, None]
    lam[..., 1:] = inc
    lam = np.cumsum(lam, axis=2)
    ld = l1[..., 1:]  # (N, O, H) at samples 1..H
    lm = lam[..., 1:]
    ldd = l2[..., 1:]
    sl = np.s_[:, 1 : h + 1]
    d_n, d_e, dd_n, dd_e = ph.derivatives()
    pn, pe = d_n[sl], d_e[sl]  # P' (K, H)
    qn, qe = dd_n[sl], dd_e[sl]  # P'' (K, H)
    dn = ph.north[sl][None, :, :] - radar[:, 0, None, None]  # D (N, K, H)
    de = ph.east[sl][None, :, :] - radar[:, 1, None, None]
    du = up - radar[:, 2]  # (N,)
    # v = lam' D + lam P' - wind and a = lam'' D + 2 lam' P' + lam P'' (horizontal parts), in
    # separable form: (N, O, H) coefficients times (N, K, H) / (K, H) geometry, so only a few
    # operations run on the full (N, K, O, H) arrays.  x ^ y := x_N y_E - x_E y_N.
    #   |v|^2   = lam'^2 |D|^2 + 2 lam' lam D.P' + lam^2 |P'|^2 - 2 lam' D.w - 2 lam P'.w + |w|^2
    #   v ^ a   = (2 lam'^2 - lam lam'') D^P' + lam' lam D^P'' + lam^2 P'^P''
    #             - lam'' w^D - 2 lam' w^P' - lam w^P''
    c_dd = (ld * ld)[:, None]
    c_dp = (2.0 * ld * lm)[:, None]
    c_pp = (lm * lm)[:, None]
    vh2 = c_dd * (dn * dn + de * de)[:, :, None] + c_dp * (dn * pn + de * pe)[:, :, None]
    vh2 += c_pp * (pn * pn + pe * pe)[None, :, None]
    cross = ((2.0 * ld * ld - lm * ldd)[:, None]) * (dn * pe - de * pn)[:, :, None]
    cross += (0.5 * c_dp) * (dn * qe - de * qn)[:, :, None]
    cross += c_pp * (pn * qe - pe * qn)[None, :, None]
    wn, we = wind
    if wn != 0.0 or we != 0.0:
        vh2 -= (2.0 * ld)[:, None] * (dn * wn + de * we)[:, :, None]
        vh2 -= (2.0 * lm)[:, None] * (pn * wn + pe * we)[None, :, None]
        vh2 += wn * wn + we * we
        cross -= ldd[:, None] * (wn * de - we * dn)[:, :, None]
        cross -= (2.0 * ld)[:, None] * (wn * pe - we * pn)[None, :, None]
        cross -= lm[:, None] * (wn * qe - we * qn)[None, :, None]
    vu = ld * du[:, None, None]  # climb rate (N, O, H)
    v2 = vh2 + (vu * vu)[:, None]
    e = env

    def col(x: FloatArray) -> FloatArray:
        return x[:, None, None, None]

    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.sqrt(v2)
        w = cross / vh2
        vaw = v * np.abs(w)
        vs4 = col(e.vs_m**4)
        dv = np.empty_like(v)
        dv[..., 0] = v[..., 0] - v_last[:, None, None]
        dv[..., 1:] = v[..., 1:] - v[..., :-1]
        dw = np.empty_like(w)
        dw[..., 0] = w[..., 0] - w_last[:, None, None]
        dw[..., 1:] = w[..., 1:] - w[..., :-1]
        good = (
            (v >= col(e.v_min))
            & (v <= col(e.v_max))
            # stall with load factor: V >= m Vs sqrt(n), n = sqrt(1 + (V w / g)^2), squared twice
            & (v2 * v2 >= vs4 + vs4 * (vaw * vaw) / col(e.g * e.g))
            & (vaw <= col(e.gtan))
            # radius with the horizontal speed: |w| r_min <= V_h
            & ((w * w) * col(e.r_min * e.r_min) <= vh2)
            & (np.abs(dv) <= col(e.acc) * dt)
            & (np.abs(dw) <= col(e.tacc) * dt)
        )
    ok = np.all(good, axis=3)
    # local-only conditions (N, O): climb rate, 0 < lam < 1, steady at the horizon's end
    loc = (
        valid
        # climb rate lam' D_up.  Inside a step lam' = q1 (n1 + 2 n2 s + j s^2), s in [0, 1],
        # whose vertex s = -n2 j is an integer: lam' is monotone over the step, so its samples
        # bound it exactly (sample 0 was checked the step before, or is 0 at the start).  No
        # extra margin: one quantum q1 |D_up| may exceed the limit, and the steady state
        # lam' = 0 (climb 0) must stay admissible for the backup (recursive feasibility).
        & np.all(
            np.abs(l1[..., 1:]) * np.abs(du)[:, None, None] <= e.climb[:, None, None],
            axis=2,
        )
        & np.all((lam[..., 1:] >= LAM_MIN) & (lam[..., 1:] <= LAM_MAX), axis=2)
        & np.all(seq[:, :, h, :] == 0, axis=2)
    )
    steady = (ph.u[:, h] == 0.0) & (ph.u[:, h - 1] == 0.0) & (ph.acc[:, h] == 0.0)  # (K,)
    ok &= loc[:, None, :] & steady[None, :, None]
    s0 = np.s_[..., 0]
    # the next sample's air-relative horizontal velocity (for the recorded heading)
    vn1 = ld[:, None, :, 0] * dn[:, :, None, 0] + lm[:, None, :, 0] * pn[None, :, None, 0] - wn
    ve1 = ld[:, None, :, 0] * de[:, :, None, 0] + lm[:, None, :, 0] * pe[None, :, None, 0] - we
    return ok, lam[..., 1], (v[s0], w[s0], vn1, ve1)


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
        self.envs = _EnvArrays.of([env])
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
            abs(_stop_error(n1 + 2 * n2 + j, n2 + j, tgt))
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
        seq = _pad(seq[None], h)
        ph = self.phantom.rollout(shared, candidates, h)
        ok, lam1, nxt = _uav_eval(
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


def start_air_velocity(
    lam: float, x: PhantomState, wind: tuple[float, float]
) -> tuple[float, float]:
    """Air-relative (north, east) velocity of a UAV at lam flying parallel (lam' = 0), m/s."""
    return (
        lam * x.airspeed_mps * math.cos(x.heading_rad) - wind[0],
        lam * x.airspeed_mps * math.sin(x.heading_rad) - wind[1],
    )


def lam_for_airspeed(v_air: float, x: PhantomState, wind: tuple[float, float]) -> float:
    """The lam at which parallel flight (ground velocity lam P') has airspeed ``v_air``."""
    v = x.airspeed_mps
    tw = wind[0] * math.cos(x.heading_rad) + wind[1] * math.sin(x.heading_rad)
    ww = wind[0] ** 2 + wind[1] ** 2
    disc = tw * tw - ww + v_air * v_air
    return (tw + math.sqrt(disc)) / v if disc > 0 else v_air / v


def _pad(seq: NDArray[np.int64], h: int) -> NDArray[np.int64]:
    """Pad local sequences (N, O, L, 3) with steady zeros to H+1 samples."""
    if seq.shape[2] >= h + 1:
        return seq
    out = np.zeros((*seq.shape[:2], h + 1, 3), dtype=np.int64)
    out[:, :, : seq.shape[2]] = seq
    return out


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
            float(_quant(x.airspeed_mps, Q_V)),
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
        if not _margins_ok(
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
            if not _margins_ok(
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
        err = (bearing - x.heading_rad + math.pi) % (2.0 * math.pi) - math.pi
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
        memo = self.model._memo
        if memo is not None and memo[0] is shared:
            cands = memo[2].candidates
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
        and ``planning``."""
        agents = [a for a in result.agents if isinstance(a, DeceptionAgent)]
        ptrack = phantom_track(result.shared)
        vplans = []
        los: dict[str, float] = {}
        ratio_r: dict[str, list[float]] = {}
        ratio_v: dict[str, list[float]] = {}
        conv: dict[str, float] = {}
        for a in agents:
            tr = a.track()
            vid = a.vehicle.id
            vplans.append(VehiclePlan(vid, a.vehicle.sysid, a.vehicle.airframe, a.env, tr))
            los[vid] = float(np.max(los_residual_rad(tr, a.radar, ptrack)))
            rr = np.array(a.samples)[:, 7]
            vv = np.array(a.samples)[:, 9] / ptrack.airspeed_mps  # ground speed (no wind: air)
            ratio_r[vid], ratio_v[vid] = rr.tolist(), vv.tolist()
            conv[vid] = float(abs(rr[-1] - vv[-1]))
        final = result.shared[-1]
        traffic = result.traffic
        extras: dict[str, Any] = {
            "phantom": {
                "id": "phantom",
                "envelope": self.phantom_env.to_dict(),
                **ptrack.to_dict(),
            },
            "radars": [
                {"north_m": float(r[0]), "east_m": float(r[1]), "up_m": float(r[2])}
                for r in self.radars
            ],
            "goal": {
                "north_m": self.goal.north_m,
                "east_m": self.goal.east_m,
                "radius_m": self.goal.radius_m,
                "reached": self.goal_reached(final),
                "t_s": final.t_s,
            },
            "los_residual_rad": {"max": max(los.values(), default=0.0), "per_vehicle": los},
            "range_ratio": {
                "note": "r_i/R_i (= lam_i) and V_i/V per vehicle and sample (seed Fig. 18)",
                "r_over_R": ratio_r,
                "v_over_V": ratio_v,
                "final_abs_diff": conv,
            },
            "traffic": {
                "steps": traffic.steps,
                **traffic.per_step(),
                "fallback_steps": result.fallback_steps,
            },
        }
        if planning:
            extras["planning"] = dict(planning)
        return Plan(self.name, dict(self.origin), self.dt_s, vplans, extras)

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
        memo = self.model._memo
        if memo is None or memo[0] is not shared:
            super().commit_all(agents, shared, control)
            return
        ph = memo[2]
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
            self._envs = _EnvArrays.of([a.env for a in ags])
            self._envs_n = len(ags)
            self._radar_all = np.stack([a.radar for a in ags])
            self._q1 = np.array([a.q1 for a in ags])
            self._jerk = np.array([a.jerk for a in ags])
        oc = [a.options(shared) for a in ags]
        h = max(self.model.horizon_for(shared, candidates), max(o[0].shape[1] for o in oc) - 1)
        seq = np.concatenate([_pad(o[0][None], h) for o in oc])
        ph = self.model.rollout(shared, candidates, h)
        ok, lam1, nxt = _uav_eval(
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


# --- plan assembly -------------------------------------------------------------------------


def phantom_track(states: Sequence[PhantomState]) -> Track:
    """The phantom's samples as a :class:`~planner.core.plan.Track`."""
    a = np.array(
        [
            (s.t_s, s.north_m, s.east_m, s.up_m, s.heading_rad, s.airspeed_mps, s.turn_rate_rps)
            for s in states
        ]
    )
    return Track(a[:, 0], a[:, 1], a[:, 2], a[:, 3], np.asarray(wrap_pi(a[:, 4])), a[:, 5], a[:, 6])


def los_residual_rad(track: Track, radar: FloatArray, phantom: Track) -> FloatArray:
    """Angle between radar->UAV and radar->phantom per sample, rad."""
    r = np.asarray(radar, dtype=float)
    a = np.stack([track.north_m - r[0], track.east_m - r[1], track.up_m - r[2]], axis=1)
    b = np.stack([phantom.north_m - r[0], phantom.east_m - r[1], phantom.up_m - r[2]], axis=1)
    cr = np.linalg.norm(np.cross(a, b), axis=1)
    dt = np.sum(a * b, axis=1)
    return np.arctan2(cr, dt)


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


def plan_radar_deception(spec: MissionSpec, distributed: bool = True) -> Plan:
    """Plan a ``radar_deception`` mission: the :class:`~planner.core.plan.Plan` (see
    :func:`solve`)."""
    return solve(spec, distributed=distributed).plan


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


def check_plan(plan: Plan) -> dict[str, Any]:
    """Re-check a radar-deception plan: admissibility of every vehicle and of the phantom.

    Returns ``{"violations": int, "worst": {...}}`` using
    :func:`planner.core.envelope.admissibility`.
    """
    out: dict[str, Any] = {"violations": 0, "worst": {}}
    items = [(v.id, v.envelope, v.track) for v in plan.vehicles]
    ph = plan.extras["phantom"]
    items.append(("phantom", Envelope.from_dict(ph["envelope"]), Track.from_dict(ph)))
    for vid, env, tr in items:
        adm = admissibility(env, tr.t_s, tr.airspeed_mps, tr.turn_rate_rps)
        out["violations"] += int(np.sum(~adm.ok))
        out["worst"][vid] = float(np.min(adm.margin))
    return out
