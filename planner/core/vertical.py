"""Altitude changes of a whole formation: a vertical channel beside the planar guidance.

The formation problems of seed 000 (ch. VI-VII) are planar.  A formation that changes altitude
between waypoints climbs or descends as a whole (every vehicle keeps its vertical offset), on a
profile that respects every member's vertical limits:

* climb rate |c| <= ``c_max`` = ``fraction`` (0.7 unless told: room for the autopilot's lag)
  x min over the team of min(climb_rate_max, v_min sin(flight_path_angle_max)) (at the
  slowest admissible speed the flight-path limit is the tighter one);
* vertical acceleration |dc/dt| <= ``a_max`` = ``fraction`` x min(vertical_accel_max).

The profile is a rest-to-rest law with those bounds: accelerate at ``a_max``, cruise at
``c_max``, brake on the curve c = sqrt(a_max |e| / 2) (following it needs a_max / 4), ending
in a linear zone c = k e below |e| = a_max / (2 k^2) (following it needs at most a_max / 2):
the rate limit never makes it overshoot, and it settles without chattering about the target.
It is integrated in 10 ms sub-steps and sampled at the plan's period: c(t) is a_max-Lipschitz,
so the sampled mean climb rates change by at most ``a_max dt`` per step (what ``skyform
verify`` checks).

It changes nothing horizontally: the planar plan keeps its guarantees, and the 3-D
load factor (turn plus pull-up, :func:`planner.core.envelope.admissibility_3d`) is checked on the
result by the caller (the formation problems:
:func:`planner.problems.rigid_formation.output.climb_offsets`), who retries with a smaller
``fraction`` when a sample fails.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import Envelope

FloatArray = NDArray[np.float64]


def vertical_limits(envelopes: Sequence[Envelope], fraction: float = 0.7) -> tuple[float, float]:
    """(climb rate m/s, vertical acceleration m/s^2) every envelope admits, times ``fraction``."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction: must be within (0, 1], got {fraction}")
    c = min(
        min(e.climb_rate_max_mps, e.v_min_mps * math.sin(e.flight_path_angle_max_rad))
        for e in envelopes
    )
    a = min(e.vertical_accel_max_mps2 for e in envelopes)
    return fraction * c, fraction * a


def altitude_profile(
    t_s: ArrayLike,
    target_m: ArrayLike,
    z0_m: float,
    climb_max_mps: float,
    accel_max_mps2: float,
) -> tuple[FloatArray, FloatArray]:
    """Altitude (m) and climb rate (m/s) at each sample, following the per-sample targets.

    Args:
        t_s: sample times, s (increasing, as the plan's).
        target_m: the altitude aimed at from each sample on, m (a step when a waypoint with
            another altitude becomes the one flown to).
        z0_m: altitude at the first sample (at rest vertically), m.
        climb_max_mps: largest |climb rate|, m/s.
        accel_max_mps2: largest |vertical acceleration|, m/s^2.
    """
    t = np.asarray(t_s, dtype=float)
    tgt = np.asarray(target_m, dtype=float)
    if t.shape != tgt.shape:
        raise ValueError("target_m must have the length of t_s")
    if not (climb_max_mps > 0 and accel_max_mps2 > 0):
        raise ValueError("climb_max_mps and accel_max_mps2 must be > 0")
    z = np.empty_like(t)
    c = np.zeros_like(t)
    if t.size == 0:
        return z, c
    z[0] = z0_m
    a = accel_max_mps2
    gain = 0.5  # 1/s: the linear zone c = gain e (module docstring)
    zz, cc = float(z0_m), 0.0
    for k in range(1, t.size):
        dt = t[k] - t[k - 1]
        n = max(1, math.ceil(dt / 0.01))
        h = dt / n
        goal = float(tgt[k - 1])
        for _ in range(n):
            e = goal - zz
            want = math.copysign(min(climb_max_mps, math.sqrt(0.5 * a * abs(e)), gain * abs(e)), e)
            c_new = min(max(want, cc - a * h), cc + a * h)
            zz += 0.5 * (cc + c_new) * h
            cc = c_new
        z[k], c[k] = zz, cc
    return z, c
