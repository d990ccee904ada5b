"""The phantom of a radar deception: its state, its exact grids, rollout and envelope check.

The phantom is the shared virtual state of :mod:`planner.problems.radar_deception.problem`: a
virtual aircraft flying level whose speed and turn rate live on power-of-two grids
(:data:`Q_V`, :data:`Q_U`), so its backup law (``V' = 0``, ``|U|`` ramped to 0 by ``c_U`` per
step) is exact in floating point and the rollout verified at one step is, bit for bit, the
tail of the next.  :class:`PhantomModel` is a pure function of its inputs (every agent would
hold a copy in a deployed system); in-process the agents share one, which memoises the last
rollout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.quadrature import gauss_legendre

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Exact state grids (powers of two, so quantising and the backup ramps are exact in floats).
Q_V = 2.0**-36  # phantom speed, m/s   (exact up to 2^53 * Q_V ~ 1.3e5 m/s)
Q_U = 2.0**-44  # phantom turn rate, rad/s   (exact up to ~510 rad/s)
#: Fraction of a limit the candidate grids use (keeps quantisation inside the limits).
RATE_FRACTION = 0.98

_GL_X, _GL_W = gauss_legendre(4)


def quant(x: FloatArray | float, q: float) -> FloatArray:
    """Round ``x`` to the grid ``q`` (a power of two: exact), in the unit of ``x``."""
    return np.round(np.asarray(x, dtype=float) / q) * q


def ramp(x0: FloatArray, c: float | FloatArray, m: FloatArray) -> FloatArray:
    """``sign(x0) * max(|x0| - m c, 0)``: the backup ramp of ``x0`` after ``m`` steps of ``c``
    (exact on the grid; the unit of ``x0``)."""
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
        self.c_u = float(quant(RATE_FRACTION * env.turn_accel_max_rps2 * self.dt, Q_U))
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
        u1 = quant(x.turn_rate_rps + cands[:, 1] * self.dt, Q_U)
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
        r = self.simulate(x, cands, horizon)
        self._memo = (x, key, r)
        return r

    def last_rollout(self, x: PhantomState) -> PhantomRollout | None:
        """The memoised rollout when it starts from ``x`` (the same object), else None."""
        memo = self._memo
        if memo is not None and memo[0] is x:
            return memo[2]
        return None

    def simulate(self, x: PhantomState, cands: FloatArray, horizon: int) -> PhantomRollout:
        """Samples 0..H of every candidate (K, 2) followed by the backup law, computed afresh
        (:meth:`rollout` without its memo): speeds m/s, turn rates rad/s, positions m."""
        dt = self.dt
        k = cands.shape[0]
        v1 = quant(x.airspeed_mps + cands[:, 0] * dt, Q_V)
        u1 = quant(x.turn_rate_rps + cands[:, 1] * dt, Q_U)
        m = np.arange(horizon, dtype=float)
        v = np.empty((k, horizon + 1))
        u = np.empty((k, horizon + 1))
        v[:, 0] = x.airspeed_mps
        u[:, 0] = x.turn_rate_rps
        v[:, 1:] = v1[:, None]
        u[:, 1:] = ramp(u1[:, None], self.c_u, m[None, :])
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
        v1 = quant(x.airspeed_mps + cands[:, 0] * dt, Q_V)
        u1 = quant(x.turn_rate_rps + cands[:, 1] * dt, Q_U)
        return margins_ok(
            env,
            v1,
            np.abs(u1),
            v1,
            np.abs(v1 - x.airspeed_mps) / dt,
            np.abs(u1 - x.turn_rate_rps) / dt,
        )


def margins_ok(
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
