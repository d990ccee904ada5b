"""Closed-form motion pieces of the circular formation, in the frame moving with the centre.

A **transition** (speed and course-rate ramps by smootherstep, positions by 8-point
Gauss-Legendre) from any state into a circle, and **blends** between two circles that
interpolate centre, radius, speed and phase (C2 at both ends).  Complex positions
``north + i east``; every function returns ``(z, z', z'')`` sampled on the plan's grid.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.quadrature import gauss_legendre_unit
from planner.problems.circular_formation.orbit import FrameCircle, smoother

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

#: Gauss-Legendre nodes/weights on [0, 1] for the transition's position integral.
GL_X, GL_W = gauss_legendre_unit(8)


def ceil_steps(x_s: float, dt: float) -> int:
    """Samples (at least one) that cover ``x_s`` seconds at period ``dt`` (s)."""
    return max(1, math.ceil(x_s / dt - 1e-9))


def transition(
    z0: complex,
    u0: complex,
    kappa0: float,
    speed_to: float,
    rate_to: float,
    radius_to: float,
    straight_s: float,
    accel: float,
    course_accel: float,
    dt: float,
) -> tuple[ComplexArray, ComplexArray, ComplexArray, FrameCircle]:
    """From frame position ``z0`` and velocity ``u0`` (course rate ``kappa0``) at t = 0: ramp the
    frame speed to ``speed_to`` and the course rate to 0 and then, after ``straight_s``, to
    ``rate_to`` (smootherstep ramps, |ramp rates| ~ ``accel``, ``course_accel``); the holding
    circle the end state lies on.  Returns (z, z', z'') for samples 0..n-1 and the circle."""
    big_u0 = abs(u0)
    chi0 = math.atan2(u0.imag, u0.real)
    du = speed_to - big_u0
    tu = ceil_steps(1.875 * abs(du) / accel, dt) * dt if du else dt
    ta = ceil_steps(1.875 * abs(kappa0) / course_accel, dt) * dt if kappa0 else dt
    tb = ceil_steps(1.875 * abs(rate_to) / course_accel, dt) * dt
    ts = round(straight_s / dt) * dt
    n_end = round(max(tu, ta, ts + tb) / dt)

    def prof(t: FloatArray) -> tuple[FloatArray, ...]:
        su, sud, _, _ = smoother(t / tu)
        sa, _, _, ia = smoother(t / ta)
        sb, _, _, ib = smoother((t - ts) / tb)
        u = big_u0 + du * su
        ud = du * sud / tu
        kap = kappa0 * (1.0 - sa) + rate_to * sb
        chi = chi0 + kappa0 * (t - ta * ia) + rate_to * tb * ib
        return u, ud, kap, chi

    t = np.arange(n_end + 1) * dt
    u, ud, kap, chi = prof(t)
    rot = np.exp(1j * chi)
    zd = u * rot
    zdd = (ud + 1j * u * kap) * rot
    tn = (np.arange(n_end)[:, None] + GL_X[None, :]) * dt
    un, _, _, chin = prof(tn)
    inc = dt * np.sum(GL_W[None, :] * un * np.exp(1j * chin), axis=1)
    z = np.empty(n_end + 1, dtype=complex)
    z[0] = z0
    z[1:] = z0 + np.cumsum(inc)
    sgn = 1.0 if rate_to > 0 else -1.0
    ze = complex(z[-1])
    ce = ze + 1j * sgn * radius_to * complex(rot[-1])
    ang = math.atan2((ze - ce).imag, (ze - ce).real)
    circle = FrameCircle(ce, radius_to, rate_to, ang - rate_to * float(t[-1]))
    return z[:-1], zd[:-1], zdd[:-1], circle


def _blend_rate(s: FloatArray, hold: FrameCircle, slot: FrameCircle) -> FloatArray:
    """Angular rate of the blend at progress ``s`` (before the phase correction), rad/s: the
    speed and radius are interpolated, so ``r * rate`` stays between the two speeds."""
    sig = smoother(s)[0]
    sgn = 1.0 if slot.rate > 0 else -1.0
    return sgn * (hold.speed + sig * (slot.speed - hold.speed)) / (hold.r + sig * (slot.r - hold.r))


def blend_psi(s: FloatArray, hold: FrameCircle, slot: FrameCircle) -> FloatArray:
    """``Psi(s) = integral_0^s rate(x) dx`` at increasing ``s`` (``s[0] = 0``), by 8-point
    Gauss-Legendre on each interval (the integrand is smooth)."""
    a, b = s[:-1], s[1:]
    nodes = a[:, None] + (b - a)[:, None] * GL_X[None, :]
    inc = (b - a) * np.sum(GL_W[None, :] * _blend_rate(nodes, hold, slot), axis=1)
    out = np.empty(s.size)
    out[0] = 0.0
    out[1:] = np.cumsum(inc)
    return out


def blend_mean_rate(hold: FrameCircle, slot: FrameCircle) -> float:
    """``Psi(1)``: the blend's mean angular rate before the phase correction, rad/s."""
    return float(blend_psi(np.linspace(0.0, 1.0, 17), hold, slot)[-1])


def blend_motion(
    t: FloatArray,
    t0: float,
    big_t: float,
    hold: FrameCircle,
    slot: FrameCircle,
    e: float,
    psi: FloatArray,
) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """The join blend from ``hold`` (at t0) to ``slot`` (at t0 + T): (z, z', z'').

    ``c = c_h + s (c_o - c_h)``, ``r = r_h + s (R - r_h)``, speed ``U_h + s (U_o - U_h)``, angle
    ``theta_h(t0) + T Psi + s E`` with ``s = sigma(tau / T)``, ``Psi`` (given at the samples,
    :func:`blend_psi`) the integral of ``speed / r``, and ``E`` the phase correction that makes the
    end the slot.  C2 at both ends (sigma' = sigma'' = 0 there)."""
    tau = t - t0
    sig, d1, d2, _ = smoother(tau / big_t)
    sd = d1 / big_t
    sdd = d2 / (big_t * big_t)
    dr = slot.r - hold.r
    du = slot.speed - hold.speed
    sgn = 1.0 if slot.rate > 0 else -1.0
    dc = slot.c - hold.c
    c = hold.c + sig * dc
    cd = sd * dc
    cdd = sdd * dc
    r = hold.r + sig * dr
    rd = sd * dr
    rdd = sdd * dr
    u = hold.speed + sig * du
    th = hold.phase + hold.rate * t0 + big_t * psi + sig * e
    thd = sgn * u / r + sd * e
    thdd = sgn * sd * (du * r - u * dr) / (r * r) + sdd * e
    rot = np.exp(1j * th)
    z = c + r * rot
    zd = cd + (rd + 1j * r * thd) * rot
    zdd = cdd + (rdd - r * thd * thd + 1j * (2.0 * rd * thd + r * thdd)) * rot
    return z, zd, zdd


def blend_phase_error(
    t0: float, big_t: float, hold: FrameCircle, slot: FrameCircle, mean_rate: float
) -> float:
    """The phase correction E of a blend of duration T started at t0 (wrapped to [-pi, pi))."""
    th_end = hold.phase + hold.rate * t0 + big_t * mean_rate
    return float(wrap_pi(slot.phase + slot.rate * (t0 + big_t) - th_end))
