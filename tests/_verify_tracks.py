"""Test helpers for verify and plots: kinematically exact tracks from speed and turn profiles.

Independent of the planner: the motion is integrated finely (V and omega linear within each
step), so the samples are consistent with the kinematics whatever the profile.
"""

from __future__ import annotations

import math

import numpy as np

from planner.core.airframes import airframe
from planner.core.envelope import Envelope
from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track, VehiclePlan


def integrate(
    v: np.ndarray,
    w: np.ndarray,
    dt: float,
    start: tuple[float, float, float, float] = (0.0, 0.0, 300.0, 0.0),
    sub: int = 40,
    wind: tuple[float, float] = (0.0, 0.0),
    up: np.ndarray | None = None,
) -> Track:
    """Track through speeds ``v`` and turn rates ``w`` sampled every ``dt`` (linear between)."""
    n0, e0, up0, h0 = start
    k = v.size
    north = np.empty(k)
    east = np.empty(k)
    head = np.empty(k)
    north[0], east[0], head[0] = n0, e0, h0
    for i in range(1, k):
        s = (np.arange(sub) + 0.5) / sub  # midpoints of the sub-steps
        vi = v[i - 1] + (v[i] - v[i - 1]) * s
        # heading at the sub-step midpoints: exact integral of the linear turn rate
        hi = head[i - 1] + dt * (w[i - 1] * s + 0.5 * (w[i] - w[i - 1]) * s * s)
        north[i] = north[i - 1] + dt / sub * np.sum(vi * np.cos(hi) + wind[0])
        east[i] = east[i - 1] + dt / sub * np.sum(vi * np.sin(hi) + wind[1])
        head[i] = head[i - 1] + dt * 0.5 * (w[i - 1] + w[i])
    head = wrap_pi(head)
    return Track(
        t_s=np.arange(k) * dt,
        north_m=north,
        east_m=east,
        up_m=np.full(k, up0) if up is None else np.asarray(up, dtype=float),
        heading_rad=head,
        airspeed_mps=np.asarray(v, dtype=float),
        turn_rate_rps=np.asarray(w, dtype=float),
    )


def ramp(x0: float, x1: float, rate: float, dt: float) -> np.ndarray:
    """Samples from x0 to x1 changing at ``rate`` per second (last sample exactly x1)."""
    n = max(1, math.ceil(abs(x1 - x0) / (rate * dt)))
    return np.linspace(x0, x1, n + 1)[1:]


def turn_profile(env: Envelope, dt: float, v: float = 40.0, frac: float = 0.9) -> tuple:
    """Straight, roll into a turn at ``frac`` of the turn-rate limit, hold, roll out, straight."""
    w_turn = frac * float(env.turn_rate_max(v))
    rate = 0.9 * env.turn_accel_max_rps2
    w = np.concatenate(
        [
            np.zeros(50),
            ramp(0.0, w_turn, rate, dt),
            np.full(100, w_turn),
            ramp(w_turn, 0.0, rate, dt),
            np.zeros(50),
        ]
    )
    vv = np.full(w.size, v)
    return vv, w


def c172p_plan(dt: float = 0.1, ids: tuple[str, ...] = ("a", "b"), spacing: float = 60.0) -> Plan:
    """A compliant two-vehicle c172p plan: a turn, then a speed change (all inside limits)."""
    env = airframe("c172p").envelope
    vehicles = []
    for j, vid in enumerate(ids):
        v, w = turn_profile(env, dt)
        acc = 0.8 * env.accel_max_mps2
        v = np.concatenate([v, ramp(40.0, 50.0, acc, dt), np.full(30, 50.0)])
        w = np.concatenate([w, np.zeros(v.size - w.size)])
        tr = integrate(v, w, dt, start=(0.0, j * spacing, 300.0, 0.0))
        vehicles.append(VehiclePlan(vid, j + 1, "c172p", env, tr))
    return Plan("synthetic", {"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0}, dt, vehicles)


def replace_arrays(track: Track, **arrays: np.ndarray) -> Track:
    """A copy of ``track`` with some arrays replaced."""
    d = {k: np.array(getattr(track, k)) for k in track.__dataclass_fields__}
    d.update(arrays)
    return Track(**d)
