"""Orbit geometry shared by the orbit formations: circles in a moving frame, with wind.

Positions are complex numbers ``z = north + 1j * east`` (m), so ``arg`` of a velocity is its
heading clockwise from north and a positive angular rate is a right (clockwise) turn, as in
:mod:`planner.core.frames`.

* :func:`smoother` -- the quintic smootherstep ``sigma(s)`` with its derivatives and integral
  (C2 blends whose first and second derivatives vanish at both ends).
* :class:`CentrePath` -- an orbit centre, fixed or moving along waypoints at a constant speed with
  smootherstep velocity blends at the corners (C2, bounded acceleration and jerk; it passes each
  corner's blend symmetrically and stops exactly at the last waypoint).
* :class:`FrameCircle` -- uniform circular motion ``z(t) = c + r exp(i (phi + rate t))`` in the
  frame that moves with the centre; :func:`circle_clearance` is the smallest distance two such
  motions ever come to (exact for equal rates, a tight lower bound otherwise).
* :func:`wind_rates` -- a :class:`planner.core.wind.WindField` at one altitude with its first two
time
  derivatives (complex), for planning in airspeed with the formation defined over the ground.
* :func:`circle_problems` -- analytic proof that flying a frame circle is admissible for an
  envelope **forever**, for every phase and every effective wind ``w_eff = w - dc/dt`` within
  given bounds (``|w_eff| <= W``, ``|dw_eff/dt| <= A``, ``|d2w_eff/dt2| <= J``), downwind included.

Air-relative quantities of a frame motion ``z(t)`` (derivation used by :func:`circle_problems` and
the planners)::

    va = z' - w_eff,  aa = z'' - w_eff',  ja = z''' - w_eff''
    V = |va|,  heading = arg va,  omega = Im(conj(va) aa) / V^2
    dV/dt = Re(conj(va) aa) / V,  d omega/dt = Im(conj(va) ja) / V^2 - 2 omega (dV/dt) / V
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from planner.core.envelope import Envelope

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: max |sigma'| and |sigma''| of :func:`smoother`
SIGMA_D1_MAX = 1.875
SIGMA_D2_MAX = 10.0 / math.sqrt(3.0)


def smoother(s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Smootherstep ``sigma(s) = 10 s^3 - 15 s^4 + 6 s^5`` clamped to [0, 1] (0 before, 1 after).

    Returns (sigma, dsigma/ds, d2sigma/ds2, integral_0^s sigma); the integral continues as
    ``s - 1/2`` after ``s = 1`` and is 0 before 0.
    """
    s_ = np.asarray(s, dtype=float)
    x = np.clip(s_, 0.0, 1.0)
    x2 = x * x
    sig = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    d1 = 30.0 * x2 * (1.0 - x) * (1.0 - x)
    d2 = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    integ = x2 * x2 * (2.5 + x * (-3.0 + x)) + np.maximum(s_ - 1.0, 0.0)
    return sig, d1, d2, integ


# --------------------------------------------------------------------------------------------
# wind at one altitude, with its time derivatives
# --------------------------------------------------------------------------------------------
def wind_rates(field: object, up_m: float, t_s: ArrayLike) -> tuple[ComplexArray, ...]:
    """(w, dw/dt, d2w/dt2) as complex arrays at altitude ``up_m`` and times ``t_s``.

    ``field`` is a :class:`planner.core.wind.WindField` (steady part, altitude gradient and
    sinusoidal gust terms ``(north, east, period, phase)``); the derivatives are analytic.
    """
    t = np.asarray(t_s, dtype=float)
    n, e = field.sample(up_m, t)  # type: ignore[attr-defined]
    w = np.asarray(n) + 1j * np.asarray(e)
    wd = np.zeros(t.shape, dtype=complex)
    wdd = np.zeros(t.shape, dtype=complex)
    for an, ae, period, ph in getattr(field, "variation", ()):
        k = 2.0 * math.pi / period
        arg = k * t + ph
        amp = an + 1j * ae
        wd = wd + amp * (k * np.cos(arg))
        wdd = wdd - amp * (k * k * np.sin(arg))
    return np.broadcast_to(w, t.shape).astype(complex), wd, wdd


def wind_bounds(field: object, up_m: float) -> tuple[float, float, float]:
    """(max |w|, max |dw/dt|, max |d2w/dt2|) over all times at altitude ``up_m`` (bounds)."""
    w = field.bound(up_m, up_m)  # type: ignore[attr-defined]
    a = 0.0
    j = 0.0
    for an, ae, period, _ in getattr(field, "variation", ()):
        k = 2.0 * math.pi / period
        a += k * math.hypot(an, ae)
        j += k * k * math.hypot(an, ae)
    return float(w), a, j


# --------------------------------------------------------------------------------------------
# the orbit centre
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CentrePath:
    """The orbit centre: fixed at ``start`` or moving through ``waypoints`` at ``speed_mps``.

    The motion is the uniform-speed polyline with each velocity change (start, corners, stop)
    spread over ``blend_s`` by a smootherstep centred on the polyline's corner time, so the
    centre's velocity is C2; it starts from rest at t = 0 and comes to rest exactly at the last
    waypoint.

    Attributes:
        start: initial position (complex north + i east), m.
        waypoints: corner positions (complex), m; empty for a fixed centre.
        speed_mps: speed along the legs, m/s.
        blend_s: duration of each velocity blend, s.
    """

    start: complex
    waypoints: tuple[complex, ...] = ()
    speed_mps: float = 0.0
    blend_s: float = 60.0

    def problems(self) -> list[str]:
        """Why the path cannot be flown as described (legs shorter than a blend, ...)."""
        out: list[str] = []
        if self.waypoints and not self.speed_mps > 0:
            out.append("centre speed must be > 0 when the centre has waypoints")
            return out
        pts = (self.start, *self.waypoints)
        for k in range(1, len(pts)):
            length = abs(pts[k] - pts[k - 1])
            need = self.speed_mps * self.blend_s
            if length < need:
                out.append(
                    f"centre leg {k - 1} is {length:.1f} m long, shorter than one velocity blend "
                    f"({self.speed_mps:g} m/s x {self.blend_s:g} s = {need:.1f} m)"
                )
        return out

    def _knots(self) -> tuple[FloatArray, ComplexArray]:
        """Blend centre times t_k and velocity jumps dv_k (one per start, corner and stop)."""
        if not self.waypoints:
            return np.zeros(0), np.zeros(0, dtype=complex)
        pts = np.array((self.start, *self.waypoints), dtype=complex)
        seg = np.diff(pts)
        lengths = np.abs(seg)
        vel = self.speed_mps * seg / lengths
        times = 0.5 * self.blend_s + np.concatenate([[0.0], np.cumsum(lengths / self.speed_mps)])
        v_all = np.concatenate([[0.0], vel, [0.0]])
        return times, np.diff(v_all)

    def at(self, t_s: ArrayLike) -> tuple[ComplexArray, ComplexArray, ComplexArray, ComplexArray]:
        """(c, dc/dt, d2c/dt2, d3c/dt3) at times ``t_s`` (complex arrays)."""
        t = np.asarray(t_s, dtype=float)
        c = np.full(t.shape, self.start, dtype=complex)
        cd = np.zeros(t.shape, dtype=complex)
        cdd = np.zeros(t.shape, dtype=complex)
        cddd = np.zeros(t.shape, dtype=complex)
        tb = self.blend_s
        times, dv = self._knots()
        for tk, d in zip(times.tolist(), dv.tolist(), strict=True):
            s = (t - tk + 0.5 * tb) / tb
            sig, d1, d2, integ = smoother(s)
            c = c + d * (tb * integ)
            cd = cd + d * sig
            cdd = cdd + d * (d1 / tb)
            cddd = cddd + d * (d2 / (tb * tb))
        return c, cd, cdd, cddd

    def bounds(self) -> tuple[float, float, float]:
        """(max |dc/dt|, max |d2c/dt2|, max |d3c/dt3|): the blends do not overlap."""
        _, dv = self._knots()
        if dv.size == 0:
            return 0.0, 0.0, 0.0
        big = float(np.max(np.abs(dv)))
        tb = self.blend_s
        return self.speed_mps, SIGMA_D1_MAX * big / tb, SIGMA_D2_MAX * big / (tb * tb)

    @property
    def arrival_s(self) -> float:
        """Time after which the centre is at rest (0 for a fixed centre), s."""
        times, _ = self._knots()
        return float(times[-1] + 0.5 * self.blend_s) if times.size else 0.0


# --------------------------------------------------------------------------------------------
# circles in the centre's frame
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrameCircle:
    """Uniform circular motion ``z(t) = c + r exp(i (phase + rate t))`` in the centre's frame.

    Attributes:
        c: circle centre (complex), m, relative to the orbit centre.
        r: radius, m.
        rate: angular rate, rad/s (positive = clockwise on the map = right turn).
        phase: angle at t = 0, rad (bearing from ``c``, clockwise from north).
    """

    c: complex
    r: float
    rate: float
    phase: float

    @property
    def speed(self) -> float:
        """Speed along the circle in the frame, m/s."""
        return self.r * abs(self.rate)

    def motion(self, t_s: ArrayLike) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
        """(z, dz/dt, d2z/dt2) at times ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        rot = np.exp(1j * (self.phase + self.rate * t))
        z = self.c + self.r * rot
        zd = (1j * self.rate * self.r) * rot
        zdd = (-self.rate * self.rate * self.r) * rot
        return z, zd, zdd


def circle_clearance(a: FrameCircle, b: FrameCircle) -> float:
    """Smallest distance (m) between the two motions over all future time.

    Equal rates: the relative position is ``dc + rho exp(i rate t)`` with constant
    ``rho = |r_a e^{i phase_a} - r_b e^{i phase_b}|``, so the distance ranges over
    ``[| |dc| - rho |, |dc| + rho]`` exactly.  Different rates: the relative phase takes every
    value (or comes arbitrarily close), so the infimum is the distance between the two circles
    as sets, ``max(|dc| - r_a - r_b, |r_a - r_b| - |dc|, 0)``.
    """
    dc = abs(a.c - b.c)
    if a.rate == b.rate:
        rho = abs(
            a.r * complex(math.cos(a.phase), math.sin(a.phase))
            - b.r * complex(math.cos(b.phase), math.sin(b.phase))
        )
        return abs(dc - rho)
    return max(dc - a.r - b.r, abs(a.r - b.r) - dc, 0.0)


def circle_problems(
    env: Envelope,
    speed_mps: float,
    radius_m: float,
    wind_max_mps: float,
    wind_rate_max_mps2: float,
    wind_jerk_max_mps3: float,
    guard: float = 0.0,
) -> list[str]:
    """Why flying a frame circle (speed U, radius r) might leave ``env`` at some time (empty: it
    is admissible forever, at every phase, for every effective wind within the bounds).

    Bounds (U over the ground relative to the centre, W/A/J on the effective wind, ``a = U^2/r``):
    airspeed in ``[U - W, U + W]``; ``|aa| <= a + A``; bank: ``V |omega| <= |aa|``; turn radius
    through the air ``V / |omega| >= (U - W)^2 / (a + A)`` (the downwind case); stall at the load
    factor ``n <= sqrt(1 + ((a + A)/g)^2)``; ``|dV/dt| <= (U A + W a + W A) / (U - W)``;
    ``|d omega/dt| <= (U a / r + J) / (U - W) + 2 (a + A) |dV/dt|_max / (U - W)^2``.
    ``guard`` shrinks every limit by that fraction.
    """
    u, r = float(speed_mps), float(radius_m)
    w, aw, jw = float(wind_max_mps), float(wind_rate_max_mps2), float(wind_jerk_max_mps3)
    g1 = 1.0 - guard
    g = env.g_mps2
    out: list[str] = []
    ac = u * u / r
    vlo, vhi = u - w, u + w
    if vlo <= 0:
        return [f"wind {w:.3g} m/s is not below the orbit speed {u:.3g} m/s"]
    ab = ac + aw
    if vlo < env.v_min_mps * (1 + guard):
        out.append(f"airspeed falls to {vlo:.3g} m/s (upwind), below v_min {env.v_min_mps:g} m/s")
    if vhi > env.v_max_mps * g1:
        out.append(f"airspeed reaches {vhi:.3g} m/s (downwind), above v_max {env.v_max_mps:g} m/s")
    stall = env.stall_margin * env.v_stall_mps * (1.0 + (ab / g) ** 2) ** 0.25
    if vlo < stall * (1 + guard):
        out.append(f"airspeed {vlo:.3g} m/s is below the turning stall limit {stall:.3g} m/s")
    if ab > g * math.tan(env.bank_max_rad) * g1:
        bank = math.degrees(math.atan(ab / g))
        out.append(
            f"needs up to {bank:.3g} deg of bank, above bank_max "
            f"{math.degrees(env.bank_max_rad):g} deg"
        )
    r_air = vlo * vlo / ab
    if r_air < env.r_min_m * (1 + guard):
        out.append(
            f"turn radius through the air falls to {r_air:.4g} m (downwind), below r_min "
            f"{env.r_min_m:g} m"
        )
    dv = (u * aw + w * ac + w * aw) / vlo
    if dv > env.accel_max_mps2 * g1:
        out.append(
            f"airspeed changes by up to {dv:.3g} m/s^2 around the orbit, above accel_max "
            f"{env.accel_max_mps2:g} m/s^2"
        )
    dw = (u * ac / r + jw) / vlo + 2.0 * ab * dv / (vlo * vlo)
    if dw > env.turn_accel_max_rps2 * g1:
        out.append(
            f"turn rate changes by up to {dw:.3g} rad/s^2, above turn_accel_max "
            f"{env.turn_accel_max_rps2:g} rad/s^2"
        )
    return out


def min_feasible_radius(
    env: Envelope,
    speed_mps: float,
    wind_max_mps: float,
    wind_rate_max_mps2: float,
    wind_jerk_max_mps3: float,
    guard: float = 0.0,
    r_hi: float = 1e6,
) -> float:
    """Smallest radius (m) whose circle at ``speed_mps`` passes :func:`circle_problems`
    (``inf`` when none up to ``r_hi`` does).  Every failing bound shrinks as r grows, so bisect."""
    args = (env, speed_mps)
    wb = (wind_max_mps, wind_rate_max_mps2, wind_jerk_max_mps3, guard)
    if circle_problems(*args, r_hi, *wb):
        return math.inf
    lo, hi = 1.0, r_hi
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        if circle_problems(*args, mid, *wb):
            lo = mid
        else:
            hi = mid
    return hi
