"""Envelope margins of a plan's samples, each constraint written out on its own.

Part of ``skyform verify`` (:mod:`mission.verify.plan`), deliberately a second code path,
not a call into :func:`planner.core.envelope.admissibility`.

Envelope constraints (margin >= 0 inside the envelope; unit in :data:`UNITS`):

* ``v_min``:      V - v_min
* ``v_max``:      v_max - V
* ``stall``:      V - stall_margin * Vs * sqrt(n), n = 1 / cos(bank), bank = atan(V |omega| / g)
* ``bank``:       bank_max - bank (degrees)
* ``radius``:     V / |omega| - r_min (metres; +inf when flying straight)
* ``accel``:      accel_max - |V[k] - V[k-1]| / (t[k] - t[k-1])
* ``turn_accel``: turn_accel_max - |omega[k] - omega[k-1]| / (t[k] - t[k-1])
* ``climb``:      climb_rate_max - |c[k]|, c[k] = (up[k] - up[k-1]) / (t[k] - t[k-1])
* ``flight_path``: flight_path_angle_max - asin(|c[k]| / max(V[k-1], V[k])) (degrees)
* ``vertical_accel``: vertical_accel_max - 2 |c[k] - c[k-1]| / (t[k] - t[k-2])

(c[k] is the mean climb rate over a step, i.e. the climb rate at some instant in it, and the
last one the second divided difference of ``up``, the vertical acceleration at some instant:
a motion inside its limits can never fail these.)

On a track that climbs or descends (``up_m`` not constant) ``stall`` and ``radius`` take their
3-D forms, with gamma[k] = asin(c[k] / V[k]) (c[0] = c[1]) and the pull-up
gamma'[k] = 2 (gamma[k] - gamma[k-1]) / (t[k] - t[k-2]):

* ``stall``:  the smaller of the level margin and V - stall_margin * Vs * sqrt(n),
  n = hypot(V cos(gamma) |omega|, V gamma' + g cos(gamma)) / g (turn plus pull-up)
* ``radius``: V cos(gamma) / |omega| - r_min (the horizontal airspeed)

A level track gives exactly the level-turn margins above.

A sample violates a constraint when its margin is below ``-rel_tol * scale`` where ``scale`` is
the limit involved (:func:`tolerances`): the tolerance absorbs float rounding, never physics.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.plan import Track

FloatArray = NDArray[np.float64]

#: Envelope constraints in report order, with the unit of their margins.
UNITS: dict[str, str] = {
    "v_min": "m/s",
    "v_max": "m/s",
    "stall": "m/s",
    "bank": "deg",
    "radius": "m",
    "accel": "m/s^2",
    "turn_accel": "rad/s^2",
    "climb": "m/s",
    "flight_path": "deg",
    "vertical_accel": "m/s^2",
}

#: Default relative tolerance on envelope margins (float rounding only).
REL_TOL = 1e-9


# --- envelope constraints, one function each --------------------------------------------------


def bank_angle_rad(env: Envelope, v: FloatArray, w: FloatArray) -> FloatArray:
    """Bank angle of a coordinated level turn at airspeed ``v`` and turn rate ``w`` (rad).

    Lateral acceleration V*omega = g*tan(bank).
    """
    return np.arctan2(np.abs(v * w), env.g_mps2)


def margin_v_min(env: Envelope, v: FloatArray) -> FloatArray:
    """Distance above the commanded-speed floor, m/s."""
    return v - env.v_min_mps


def margin_v_max(env: Envelope, v: FloatArray) -> FloatArray:
    """Distance below the top speed, m/s."""
    return env.v_max_mps - v


def margin_stall(env: Envelope, v: FloatArray, w: FloatArray) -> FloatArray:
    """Distance above the stall floor at the turn's load factor, m/s.

    In a level turn the wing carries n = 1/cos(bank) times the weight, and the stall speed grows
    with sqrt(n); the floor is that stall speed times ``stall_margin``.
    """
    n = 1.0 / np.cos(bank_angle_rad(env, v, w))
    return v - env.stall_margin * env.v_stall_mps * np.sqrt(n)


def margin_bank_deg(env: Envelope, v: FloatArray, w: FloatArray) -> FloatArray:
    """Bank angle left before the bank limit, degrees."""
    return np.degrees(env.bank_max_rad - bank_angle_rad(env, v, w))


def margin_radius(env: Envelope, v: FloatArray, w: FloatArray) -> FloatArray:
    """Turn radius beyond the minimum, m (+inf when not turning)."""
    aw = np.abs(w)
    out = np.full(v.shape, math.inf)
    turning = aw > 0
    out[turning] = v[turning] / aw[turning] - env.r_min_m
    return out


def _rate_margin(limit: float, t: FloatArray, x: FloatArray) -> FloatArray:
    """limit - |dx/dt| by backward differences; the first sample has no predecessor."""
    out = np.full(x.shape, float(limit))
    if x.size > 1:
        out[1:] = limit - np.abs(x[1:] - x[:-1]) / (t[1:] - t[:-1])
    return out


def climb_margins(env: Envelope, track: Track) -> dict[str, FloatArray]:
    """Climb, flight-path-angle (deg) and vertical-acceleration margins from ``up_m``."""
    t, v, up = track.t_s, track.airspeed_mps, track.up_m
    n = up.size
    c = np.zeros(n)
    if n > 1:
        c[1:] = np.diff(up) / np.diff(t)
    out = {"climb": env.climb_rate_max_mps - np.abs(c)}
    fpa_max = getattr(env, "flight_path_angle_max_rad", None)
    if fpa_max is not None:
        fpa = np.full(n, math.degrees(fpa_max))
        if n > 1:
            vmax = np.maximum(np.maximum(v[1:], v[:-1]), 1e-9)
            fpa[1:] = math.degrees(fpa_max) - np.degrees(
                np.arcsin(np.minimum(np.abs(c[1:]) / vmax, 1.0))
            )
        out["flight_path"] = fpa
    vacc_max = getattr(env, "vertical_accel_max_mps2", None)
    if vacc_max is not None:
        va = np.full(n, float(vacc_max))
        if n > 2:
            va[2:] = vacc_max - 2 * np.abs(c[2:] - c[1:-1]) / (t[2:] - t[:-2])
        out["vertical_accel"] = va
    return out


# --- climbing flight: the stall floor with the pull-up and the radius at the horizontal speed --


def sample_climb_rates(track: Track) -> FloatArray:
    """Climb rate of each sample, m/s: the mean climb rate (up[k] - up[k-1]) / dt of the step
    that ends at it; the first sample takes that of the first step (0 for a single sample)."""
    up, t = track.up_m, track.t_s
    c = np.zeros(up.size)
    if up.size > 1:
        c[1:] = np.diff(up) / np.diff(t)
        c[0] = c[1]
    return c


def flight_path_angle_rad(v: FloatArray, c: FloatArray) -> FloatArray:
    """Flight-path angle gamma, rad: sin(gamma) = climb rate / airspeed (V is the 3-D speed)."""
    return np.arcsin(np.clip(c / np.maximum(v, 1e-9), -1.0, 1.0))


def pull_up_rate_rps(t: FloatArray, gamma: FloatArray) -> FloatArray:
    """d gamma / dt, rad/s, per sample: the change of the flight-path angle from the step before,
    over the distance between the two steps' midpoints (t[k] - t[k-2]) / 2; 0 for the first two
    samples (the first step has no predecessor)."""
    out = np.zeros(gamma.size)
    if gamma.size > 2:
        out[2:] = 2.0 * (gamma[2:] - gamma[1:-1]) / (t[2:] - t[:-2])
    return out


def load_factor_climbing(
    env: Envelope, v: FloatArray, w: FloatArray, gamma: FloatArray, gamma_rate: FloatArray
) -> FloatArray:
    """Load factor n = lift / weight of a climbing, turning, pulling-up flight path (1).

    The lift is normal to the velocity. It supplies the horizontal centripetal acceleration of
    the turn, V cos(gamma) |omega|, and, in the vertical plane of the path, the pull-up V gamma'
    plus the share g cos(gamma) of gravity normal to the path. The two are perpendicular.
    """
    turn_acc = v * np.cos(gamma) * np.abs(w)
    vertical_acc = v * gamma_rate + env.g_mps2 * np.cos(gamma)
    return np.hypot(turn_acc, vertical_acc) / env.g_mps2


def margin_stall_climbing(
    env: Envelope, v: FloatArray, w: FloatArray, gamma: FloatArray, gamma_rate: FloatArray
) -> FloatArray:
    """Distance above the stall floor at the climbing turn's load factor, m/s.

    The floor is ``stall_margin * Vs * sqrt(n)``; a push-over can bring n below the level-turn
    value, but the level-turn floor still applies (as in ``admissibility_3d``), so the margin is
    the smaller of the two.
    """
    n = load_factor_climbing(env, v, w, gamma, gamma_rate)
    climbing = v - env.stall_margin * env.v_stall_mps * np.sqrt(n)
    return np.minimum(margin_stall(env, v, w), climbing)


def margin_radius_climbing(
    env: Envelope, v: FloatArray, w: FloatArray, gamma: FloatArray
) -> FloatArray:
    """Horizontal turn radius beyond the minimum, m: the radius of the path's projection,
    V cos(gamma) / |omega| (+inf when not turning)."""
    return margin_radius(env, v * np.cos(gamma), w)


def climbs(track: Track) -> bool:
    """True when the track climbs or descends anywhere (``up_m`` not constant)."""
    return bool(track.up_m.size > 1 and np.any(track.up_m != track.up_m[0]))


def envelope_margins(env: Envelope, track: Track) -> dict[str, FloatArray]:
    """Every envelope margin of every sample, keyed by constraint (see :data:`UNITS`).

    A track that climbs or descends gets the 3-D ``stall`` (load factor of turn plus pull-up)
    and ``radius`` (horizontal airspeed); a level track the level-turn forms, unchanged.
    """
    t, v, w = track.t_s, track.airspeed_mps, track.turn_rate_rps
    if climbs(track):
        gamma = flight_path_angle_rad(v, sample_climb_rates(track))
        stall = margin_stall_climbing(env, v, w, gamma, pull_up_rate_rps(t, gamma))
        radius = margin_radius_climbing(env, v, w, gamma)
    else:
        stall, radius = margin_stall(env, v, w), margin_radius(env, v, w)
    return {
        "v_min": margin_v_min(env, v),
        "v_max": margin_v_max(env, v),
        "stall": stall,
        "bank": margin_bank_deg(env, v, w),
        "radius": radius,
        "accel": _rate_margin(env.accel_max_mps2, t, v),
        "turn_accel": _rate_margin(env.turn_accel_max_rps2, t, w),
        **climb_margins(env, track),
    }


def tolerances(env: Envelope, rel_tol: float = REL_TOL) -> dict[str, float]:
    """Absolute tolerance of each envelope margin: ``rel_tol`` times the limit involved."""
    return {
        "v_min": rel_tol * env.v_min_mps,
        "v_max": rel_tol * env.v_max_mps,
        "stall": rel_tol * env.v_max_mps,
        "bank": rel_tol * math.degrees(env.bank_max_rad),
        "radius": rel_tol * env.r_min_m,
        "accel": rel_tol * env.accel_max_mps2,
        "turn_accel": rel_tol * env.turn_accel_max_rps2,
        "climb": rel_tol * env.climb_rate_max_mps,
        "flight_path": rel_tol * math.degrees(getattr(env, "flight_path_angle_max_rad", 1.0)),
        "vertical_accel": rel_tol * getattr(env, "vertical_accel_max_mps2", 1.0),
    }
