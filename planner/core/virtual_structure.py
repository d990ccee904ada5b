"""Virtual-structure (VS) kinematics shared by the formation problems (seed 000, ch. VI-VII).

The structure has a reference point ``p`` (north, east), heading ``psi`` (clockwise from north),
speed ``V`` along ``psi`` and turn rate ``U``.  The shared controls of one planning step are the
**rates** ``A = dV/dt`` and ``B = dU/dt`` (plus ``C = s''`` for a shape change), held constant
over the step, so ``V`` and ``U`` are continuous and piecewise linear.

A member at slot ``(a, b)`` (forward, right; both may move with a shape change) sits at
``p_i = p + a f + b r`` with ``f = (cos psi, sin psi)`` and ``r = (-sin psi, cos psi)`` in
(north, east), i.e. ``r`` points to the right of the heading.  Since ``df/dt = U r`` and
``dr/dt = -U f``::

    dp_i/dt = X f + Y r,   X = V - b U + a',   Y = a U + b'
    V_i     = sqrt(X^2 + Y^2)
    psi_i   = psi + atan2(Y, X)
    omega_i = U + (X Y' - Y X') / V_i^2,  X' = A - b' U - b B + a'',  Y' = a' U + a B + b''

For a rigid structure (``a' = b' = 0``) this is ``omega_i = U + a (V B - U A) / V_i^2``: the
outer members fly faster (``V - b U``) and the members ahead of the reference point see their
turn rate shifted by the structure's acceleration.  The functions here use only ``+ - * /`` and
``sqrt`` on member arrays, so evaluating one member or all members at once gives bitwise equal
results (the distributed and centralised engines must agree exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import Envelope
from planner.core.quadrature import GL8_NODES, GL8_WEIGHTS

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VSState:
    """State of the virtual structure at one sample (the shared virtual state).

    Attributes:
        t: time, s.
        north, east: reference point position (ground frame, includes wind drift), m.
        psi: heading of the structure (air-relative), rad, clockwise from north.
        v: structure airspeed along ``psi``, m/s.
        u: structure turn rate, rad/s (positive right).
        s: shape-change progress of the current phase (0 = from-shape; >= 1 = to-shape).
        sd: ds/dt, 1/s (never negative).
        phase: index of the shape phase the change starts from
            (:func:`planner.problems.reconfiguration.shapes.plan_phases`).
        wp: index of the waypoint being flown to (len(waypoints) = all reached).
        last: the shared control applied over the previous step (A, B, C); zeros at t = 0.
        m: turn rate in grid units, ``u = m * delta * dt`` exactly
            (:func:`planner.problems.rigid_formation.kernel.turn_law`).
        q: turn-rate rate of the previous step in grid units, ``B = q * delta``.
    """

    t: float
    north: float
    east: float
    psi: float
    v: float
    u: float
    s: float = 0.0
    sd: float = 0.0
    phase: int = 0
    wp: int = 0
    last: tuple[float, float, float] = (0.0, 0.0, 0.0)
    m: int = 0
    q: int = 0


def advance_vs(
    st: VSState,
    a: float,
    b: float,
    c: float,
    dt: float,
    wind_n: float = 0.0,
    wind_e: float = 0.0,
) -> VSState:
    """The structure one step later under constant rates (a = dV/dt, b = dU/dt, c = s'').

    V, U, psi, s and s' are advanced exactly; the position integral of V(t) f(psi(t)) is
    computed with 8-point Gauss-Legendre quadrature (exact to ~1e-15 relative here), plus wind.
    """
    dn = 0.0
    de = 0.0
    # the integrand is smooth (phase change U*dt + B*dt^2/2): the error is far below 1e-12 m
    for x, w in zip(GL8_NODES, GL8_WEIGHTS, strict=True):
        tau = x * dt
        vel = st.v + a * tau
        ang = st.psi + st.u * tau + 0.5 * b * tau * tau
        dn += w * vel * math.cos(ang)
        de += w * vel * math.sin(ang)
    return VSState(
        t=st.t + dt,
        north=st.north + dn * dt + wind_n * dt,
        east=st.east + de * dt + wind_e * dt,
        psi=st.psi + st.u * dt + 0.5 * b * dt * dt,
        v=st.v + a * dt,
        u=st.u + b * dt,
        s=st.s + st.sd * dt + 0.5 * c * dt * dt,
        sd=st.sd + c * dt,
        phase=st.phase,
        wp=st.wp,
        last=(a, b, c),
        m=st.m,
        q=st.q,
    )


def blend(s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Quintic smootherstep ``sigma(s) = 10 s^3 - 15 s^4 + 6 s^5`` clamped to [0, 1].

    Returns (sigma, dsigma/ds, d2sigma/ds2).  The first and second derivatives vanish at both
    ends, so the clamp is C2: a member's offset acceleration is continuous when a change ends.
    """
    x = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    x2 = x * x
    sig = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    d1 = 30.0 * x2 * (1.0 - x) * (1.0 - x)
    d2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return sig, d1, d2


#: max |dsigma/ds| and |d2sigma/ds2| of :func:`blend`
BLEND_D1_MAX = 1.875
BLEND_D2_MAX = 10.0 / math.sqrt(3.0)


def member_motion(
    a: FloatArray,
    b: FloatArray,
    ad: FloatArray | float,
    bd: FloatArray | float,
    add: FloatArray | float,
    bdd: FloatArray | float,
    v: FloatArray | float,
    u: FloatArray | float,
    acc: FloatArray | float,
    uacc: FloatArray | float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Member velocity in the structure frame and its airspeed and turn rate (broadcasting).

    Args:
        a, b: slot (forward, right), m; ad, bd: their rates, m/s; add, bdd: accelerations.
        v, u: structure speed (m/s) and turn rate (rad/s); acc, uacc: dV/dt, dU/dt.

    Returns:
        (X, Y, V_i, omega_i): forward/right velocity components (m/s), airspeed (m/s) and turn
        rate (rad/s) of the member.
    """
    x = v - b * u + ad
    y = a * u + bd
    xd = acc - bd * u - b * uacc + add
    yd = ad * u + a * uacc + bdd
    v2 = x * x + y * y
    w = u + (x * yd - y * xd) / np.maximum(v2, 1e-300)
    return x, y, np.sqrt(v2), w


def rigid_motion(
    a: FloatArray,
    b: FloatArray,
    v: FloatArray | float,
    u: FloatArray | float,
    acc: FloatArray | float,
    uacc: FloatArray | float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`member_motion` for fixed slots: omega_i = U + a (V B - U A) / V_i^2."""
    x = v - b * u
    y = a * u
    v2 = x * x + y * y
    # V_i = 0 is outside every envelope; the floor only avoids a 0/0 there
    w = u + a * (v * uacc - u * acc) / np.maximum(v2, 1e-300)
    return x, y, np.sqrt(v2), w


def steady_turn_ok(
    envs: list[Envelope], a: FloatArray, b: FloatArray, v: float, u: FloatArray
) -> NDArray[np.bool_]:
    """For each structure turn rate in ``u``: is a steady turn at speed ``v`` admissible for all
    members (speed band with stall at the load factor, bank, radius)?  Shape (len(u),)."""
    uu = np.asarray(u, dtype=float)[None, :]
    ok = np.ones(uu.shape[1], dtype=bool)
    for i, env in enumerate(envs):
        vi = np.sqrt((v - b[i] * uu) ** 2 + (a[i] * uu) ** 2)[0]
        wmax = env.turn_rate_max(vi)  # 0 outside the speed band (incl. stall at load factor)
        inside = (vi >= env.speed_min(uu[0])) & (vi <= env.v_max_mps)
        ok &= inside & (np.abs(uu[0]) <= wmax)
    return ok


def formation_turn_rate_limit(
    envs: list[Envelope], a: ArrayLike, b: ArrayLike, v: float, n: int = 2001
) -> float:
    """Largest |U| (rad/s) such that every steady turn up to it, left and right, at structure
    speed ``v`` keeps every member admissible (seed ch. VI: the outer vehicle limits the turn).

    0 when even straight flight at ``v`` is outside some member's band.
    """
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    hi = max(env.omega_max_rps for env in envs)
    grid = np.linspace(0.0, hi, n)
    ok = steady_turn_ok(envs, a_, b_, v, grid) & steady_turn_ok(envs, a_, b_, v, -grid)
    if not ok[0]:
        return 0.0
    bad = np.flatnonzero(~ok)
    return float(grid[bad[0] - 1]) if bad.size else float(grid[-1])
