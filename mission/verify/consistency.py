"""Kinematic consistency of a plan's tracks (part of ``skyform verify``).

The plan (:mod:`mission.verify.plan`) must describe a motion that its own speeds and turn rates
produce. Any motion whose turn rate changes no faster than ``turn_accel_max`` and whose velocity
vector changes no faster than ``J = accel_max + min(g tan(bank_max), v_max^2 / r_min)`` (the
envelope's longitudinal plus lateral acceleration) satisfies, over every step of length dt, the
trapezoid bound ``|integral f - dt (f0 + f1) / 2| <= L dt^2 / 4`` for an L-Lipschitz f. Hence,
whatever integration scheme the planner used:

* ``heading``:  |wrap(h1 - h0) - dt (omega0 + omega1) / 2| <= turn_accel_max dt^2 / 4
* ``position``: |p1 - p0 - dt (vel0 + vel1) / 2| <= J dt^2 / 4, vel = V (cos h, sin h) + wind
* ``period``:   |dt - plan.dt_s| <= 1e-6 plan.dt_s

(plus 1e-9 rad / 1e-6 m for rounding). Vehicle positions are over the ground and headings and
airspeeds air-relative: the wind is taken from the plan's ``wind`` block ({north_mps, east_mps},
plus optional ``variation`` and ``gradient`` as in the mission's wind, evaluated per sample)
when present, else zero. The phantom's arrays are a ground track (what the radars see): no wind.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Track

FloatArray = NDArray[np.float64]
#: Wind (north, east), m/s: constants, or per-sample arrays for a time/altitude-varying field.
WindNE = tuple[float | FloatArray, float | FloatArray]

#: Consistency checks in report order, with the unit of their residuals.
CONSISTENCY_UNITS: dict[str, str] = {"period": "s", "heading": "rad", "position": "m"}


# --- kinematic consistency --------------------------------------------------------------------


def consistency_residuals(
    env: Envelope, track: Track, dt_s: float, wind_ne: WindNE = (0.0, 0.0)
) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Per step (k-1 -> k, indexed by k >= 1): (residual, tolerance) of each consistency check."""
    t = track.t_s
    dt = np.diff(t)
    h = track.heading_rad
    w = track.turn_rate_rps
    v = track.airspeed_mps
    res: dict[str, tuple[FloatArray, FloatArray]] = {}
    res["period"] = (np.abs(dt - dt_s), np.full(dt.shape, 1e-6 * dt_s))
    dh = wrap_pi(np.diff(h))
    res["heading"] = (
        np.abs(dh - 0.5 * dt * (w[1:] + w[:-1])),
        env.turn_accel_max_rps2 * dt**2 / 4 + 1e-9,
    )
    vn = v * np.cos(h) + wind_ne[0]
    ve = v * np.sin(h) + wind_ne[1]
    dn = np.diff(track.north_m) - 0.5 * dt * (vn[1:] + vn[:-1])
    de = np.diff(track.east_m) - 0.5 * dt * (ve[1:] + ve[:-1])
    lateral = min(env.g_mps2 * math.tan(env.bank_max_rad), env.v_max_mps**2 / env.r_min_m)
    jmax = env.accel_max_mps2 + lateral
    scale = np.maximum(np.abs(track.north_m[1:]), np.abs(track.east_m[1:]))
    res["position"] = (np.hypot(dn, de), jmax * dt**2 / 4 + 1e-6 + 1e-12 * scale)
    return res
