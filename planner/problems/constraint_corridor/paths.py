"""Flyable paths and the shared path parameter of the constraint corridor (seed 002's "where").

Each vehicle's polyline becomes a :class:`FlyablePath`: every corner a ramp-arc-ramp turn of
linear curvature tangent to both legs (``R >= r_min``), straight forever beyond the last vertex.
:class:`SyncMap` ties the vehicles together by one shared path parameter ``s``: vehicle ``i`` is
at arc length ``u_i(s)``, ``u_i' = g_i(s)`` blended C2 across the corners.  Pure geometry: no
envelope, no time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.frames import wrap_pi
from planner.core.quadrature import gauss_legendre_unit
from planner.engine.problem import InfeasibleStartError

FloatArray = NDArray[np.float64]

#: Fraction of the turn-acceleration limit the corner ramps are designed for (at 1.15 cruise).
RAMP_TACC_FRACTION = 0.5
#: Shortest curvature ramp, m: longer than a few cells of the check grid, so every cell sees
#: at most its two end pieces' curvature rates (the grid step must stay below MIN_RAMP_M / 4).
MIN_RAMP_M = 10.0
#: Largest corner turn angle, rad (a reversal cannot be flown tangent to both legs).
MAX_TURN_RAD = math.radians(170.0)

_GL_NODES, _GL_WEIGHTS = gauss_legendre_unit(8)


class CorridorError(InfeasibleStartError):
    """The mission's bounds cannot be met with the vehicles' envelopes (one-line message)."""


# --------------------------------------------------------------------------------------------
# flyable paths
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Corner:
    """One smoothed corner of a path.

    Attributes:
        vertex: index of the polyline vertex.
        turn_rad: signed heading change (positive right), rad.
        radius_m: smallest turn radius used, m.
        ramp_m: length of each curvature ramp, m.
        tangent_m: distance from the vertex to where the turn starts/ends along each leg, m.
        u_in, u_out: arc lengths of the flyable path where the turn starts and ends, m.
    """

    vertex: int
    turn_rad: float
    radius_m: float
    ramp_m: float
    tangent_m: float
    u_in: float
    u_out: float


def _piece_offset(
    phi0: FloatArray, k0: FloatArray, c: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Displacement after ``tau`` along a piece with heading phi0 + k0 t + c t^2 (GL-8)."""
    t = tau[..., None] * _GL_NODES
    ang = phi0[..., None] + k0[..., None] * t + c[..., None] * t * t
    dn = tau * np.sum(_GL_WEIGHTS * np.cos(ang), axis=-1)
    de = tau * np.sum(_GL_WEIGHTS * np.sin(ang), axis=-1)
    return dn, de


class FlyablePath:
    """A polyline whose corners are ramp-arc-ramp turns: pieces of linear curvature.

    Arc length ``u`` starts at the first vertex; beyond the last vertex the path continues
    straight forever (the steady state of the timing law's backup).
    """

    def __init__(
        self, name: str, pts: FloatArray, radius_m: float, ramp_speed_mps: float, tacc: float
    ) -> None:
        pts = np.asarray(pts, dtype=float)
        self.name = name
        self.pts = pts
        seg = np.diff(pts, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])
        if np.any(self.seg_len <= 0):
            k = int(np.flatnonzero(self.seg_len <= 0)[0])
            raise CorridorError(f"vehicle {name!r}: path waypoints {k} and {k + 1} coincide")
        self.seg_heading = np.arctan2(seg[:, 1], seg[:, 0])
        self.poly_s = np.concatenate([[0.0], np.cumsum(self.seg_len)])  # polyline arc length
        # per corner: heading change, radius, ramp, tangent length
        specs = []
        for k in range(1, len(pts) - 1):
            th = float(wrap_pi(self.seg_heading[k] - self.seg_heading[k - 1]))
            if abs(th) < 1e-9:
                specs.append((k, 0.0, math.inf, 0.0, 0.0, 0.0, 0.0))
                continue
            if abs(th) > MAX_TURN_RAD:
                raise CorridorError(
                    f"vehicle {name!r}: path turns {math.degrees(abs(th)):.0f} deg at waypoint "
                    f"{k} (at most {math.degrees(MAX_TURN_RAD):.0f} deg can be flown)"
                )
            kap = 1.0 / radius_m
            ramp = ramp_speed_mps**2 * kap / (RAMP_TACC_FRACTION * tacc)
            if abs(th) <= kap * ramp:
                # ramps alone turn enough: keep the curvature rate kap / ramp (what the turn
                # acceleration sees) and lower the peak, which shortens the ramps
                rate = kap / ramp
                kap = math.sqrt(abs(th) * rate)
                ramp = kap / rate
                if ramp < MIN_RAMP_M:  # a tiny kink: spread it (lower rate) over a few cells
                    ramp = MIN_RAMP_M
                    kap = abs(th) / ramp
                hold = 0.0
            else:
                hold = abs(th) / kap - ramp
            sgn = math.copysign(1.0, th)
            phi0 = np.zeros(3)
            k0 = np.array([0.0, kap, kap]) * sgn
            c = np.array([0.5 * kap / ramp, 0.0, -0.5 * kap / ramp]) * sgn
            lens = np.array([ramp, hold, ramp])
            x = y = h = 0.0
            for j in range(3):
                dn, de = _piece_offset(
                    np.array(h) + phi0[j], np.array(k0[j]), np.array(c[j]), np.array(lens[j])
                )
                x += float(dn)
                y += float(de)
                h += k0[j] * lens[j] + c[j] * lens[j] ** 2
            tangent = x - y * math.cos(th) / math.sin(th)
            specs.append((k, th, 1.0 / kap, ramp, hold, tangent, sgn))
        tang = [0.0] + [s[5] for s in specs] + [0.0]
        for k in range(len(self.seg_len)):
            if tang[k] + tang[k + 1] > self.seg_len[k] * (1 - 1e-9):
                raise CorridorError(
                    f"vehicle {name!r}: leg {k}-{k + 1} of its path ({self.seg_len[k]:.0f} m) is "
                    f"too short for its turns ({tang[k] + tang[k + 1]:.0f} m needed with turn "
                    f"radius {radius_m:.0f} m and roll-in ramps)"
                )
        # assemble pieces: (length, phi0, k0, c) with positions of each piece start
        lengths: list[float] = []
        k0s: list[float] = []
        cs: list[float] = []
        corners: list[Corner] = []
        u = 0.0
        for k in range(len(self.seg_len)):
            straight = self.seg_len[k] - tang[k] - tang[k + 1]
            lengths.append(straight)
            k0s.append(0.0)
            cs.append(0.0)
            u += straight
            if k + 1 < len(pts) - 1:
                _, th, rad, ramp, hold, tangent, sgn = specs[k]
                if th == 0.0:
                    continue
                kap = sgn / rad
                u_in = u
                for ln, kk, cc in (
                    (ramp, 0.0, 0.5 * kap / ramp),
                    (hold, kap, 0.0),
                    (ramp, kap, -0.5 * kap / ramp),
                ):
                    lengths.append(ln)
                    k0s.append(kk)
                    cs.append(cc)
                    u += ln
                corners.append(Corner(k + 1, th, rad, ramp, tangent, u_in, u))
        self.corners = tuple(corners)
        self.length = u
        lengths.append(math.inf)  # the straight extension
        k0s.append(0.0)
        cs.append(0.0)
        self.p_len = np.array(lengths)
        self.p_k0 = np.array(k0s)
        self.p_c = np.array(cs)
        n = len(lengths)
        self.p_u0 = np.zeros(n)
        self.p_phi0 = np.zeros(n)
        self.p_n0 = np.zeros(n)
        self.p_e0 = np.zeros(n)
        phi, pn, pe, uu = float(self.seg_heading[0]), float(pts[0, 0]), float(pts[0, 1]), 0.0
        for j in range(n):
            self.p_u0[j], self.p_phi0[j], self.p_n0[j], self.p_e0[j] = uu, phi, pn, pe
            if j == n - 1:
                break
            ln = self.p_len[j]
            dn, de = _piece_offset(
                np.array(phi), np.array(self.p_k0[j]), np.array(self.p_c[j]), np.array(ln)
            )
            pn += float(dn)
            pe += float(de)
            phi += self.p_k0[j] * ln + self.p_c[j] * ln * ln
            uu += ln
        # the assembled path must end on the last vertex (construction check, not physics)
        end = self.evaluate(np.array([self.length]))
        miss = math.hypot(end[0][0] - pts[-1, 0], end[1][0] - pts[-1, 1])
        if miss > 1e-3:
            raise AssertionError(f"flyable path of {name!r} misses its end by {miss:.3g} m")

    def evaluate(self, u: FloatArray) -> tuple[FloatArray, ...]:
        """(north, east, heading, curvature, d curvature / du) at arc lengths ``u`` (m)."""
        u = np.asarray(u, dtype=float)
        j = np.clip(np.searchsorted(self.p_u0, u, side="right") - 1, 0, len(self.p_u0) - 1)
        tau = u - self.p_u0[j]
        k0, c, phi0 = self.p_k0[j], self.p_c[j], self.p_phi0[j]
        dn, de = _piece_offset(phi0, k0, c, tau)
        return (
            self.p_n0[j] + dn,
            self.p_e0[j] + de,
            phi0 + k0 * tau + c * tau * tau,
            k0 + 2.0 * c * tau,
            2.0 * c,
        )

    def corner_centres(self) -> list[float]:
        """Arc length of the middle of each interior vertex's turn (the vertex's own arc length
        on the straight path for a vertex without turn)."""
        out = []
        by_vertex = {c.vertex: c for c in self.corners}
        for k in range(1, len(self.pts) - 1):
            c = by_vertex.get(k)
            if c is not None:
                out.append(0.5 * (c.u_in + c.u_out))
            else:
                out.append(float(self.poly_s[k]))  # no turn: arc length equals polyline length
        return out

    def distance_to_polyline(self, n: FloatArray, e: FloatArray) -> FloatArray:
        """Distance (m) from points to the polyline (the mission path, extended straight beyond
        its last waypoint)."""
        a = self.pts[:-1]
        d = np.diff(self.pts, axis=0)
        rel_n = n[:, None] - a[None, :, 0]
        rel_e = e[:, None] - a[None, :, 1]
        t = (rel_n * d[None, :, 0] + rel_e * d[None, :, 1]) / (self.seg_len**2)[None, :]
        # the path continues straight beyond its last waypoint (the backup's steady state)
        t = np.clip(t, 0.0, np.r_[np.ones(t.shape[1] - 1), np.inf][None, :])
        dn = rel_n - t * d[None, :, 0]
        de = rel_e - t * d[None, :, 1]
        return np.min(np.hypot(dn, de), axis=1)


def _sigma1(x: FloatArray) -> FloatArray:
    """Integral of the quintic smootherstep from 0 to x (x - 0.5 beyond 1, 0 below 0)."""
    xc = np.clip(x, 0.0, 1.0)
    poly = xc**4 * (2.5 + xc * (-3.0 + xc))
    return np.where(x >= 1.0, x - 0.5, poly)


def _sigma(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    xc = np.clip(x, 0.0, 1.0)
    return xc**3 * (10.0 + xc * (-15.0 + 6.0 * xc)), 30.0 * xc**2 * (1.0 - xc) ** 2


@dataclass(frozen=True)
class SyncMap:
    """Arc length ``u_i(s)`` of each vehicle for the shared path parameter ``s``.

    Attributes:
        knots: (W,) shared parameter at the start, the corner centres and the end, m.
        ratios: (N, W-1) path-length ratio of each vehicle on each stretch.
        half_windows: (W-2,) half-width of the C2 blend of the ratios at each interior knot, m.
    """

    knots: FloatArray
    ratios: FloatArray
    half_windows: FloatArray

    @classmethod
    def build(cls, paths: Sequence[FlyablePath]) -> SyncMap:
        """Stretches between corner centres; the shared length of a stretch is the mean."""
        bnd = np.array([[0.0, *p.corner_centres(), p.length] for p in paths])  # (N, W)
        lens = np.diff(bnd, axis=1)
        mean = lens.mean(axis=0)
        knots = np.concatenate([[0.0], np.cumsum(mean)])
        ratios = lens / mean[None, :]
        w = 0.45 * np.minimum(mean[:-1], mean[1:]) if mean.size > 1 else np.zeros(0)
        return cls(knots, ratios, w)

    @property
    def end(self) -> float:
        """Shared parameter at the end of the paths, m."""
        return float(self.knots[-1])

    def evaluate(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(u, g = du/ds, g' = d2u/ds2), each (N, len(s))."""
        s = np.asarray(s, dtype=float)[None, :]
        r = self.ratios
        u = r[:, :1] * s
        g = np.broadcast_to(r[:, :1], (r.shape[0], s.shape[1])).copy()
        gp = np.zeros_like(g)
        for k, w in enumerate(self.half_windows):
            dr = (r[:, k + 1] - r[:, k])[:, None]
            x = (s - self.knots[k + 1] + w) / (2.0 * w)
            sig, d1 = _sigma(x)
            u = u + dr * (2.0 * w) * _sigma1(x)
            g = g + dr * sig
            gp = gp + dr * d1 / (2.0 * w)
        return u, g, gp
