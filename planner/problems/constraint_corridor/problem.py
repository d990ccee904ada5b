"""Path-dependent constraint corridors (seed 002) for fixed-wing teams, feasible by construction.

Each vehicle ``i`` has its own path, a polyline ``P_i`` given in the mission.  Its bounds are
functions of the path parameter ``s`` (metres of progress along the paths), never of time:

* distance to its path:   ``d_ei(s) = dist(p_i, P_i) <= Omega_H(s)``            (seed eq. 10)
* neighbour distances:    ``Omega_Lij(s) <= d_ij(s) = |p_i - p_j| <= Omega_Hij(s)``  (seed eq. 13)

e.g. a spacing band that shrinks through a gap and widens after it.

Split into *where* and *when* (the seed's timing law is the bridge between the two):

**Where (geometry, checked once at planning time).**  A fixed wing cannot fly a polyline corner,
so each vehicle flies a flyable version of its own polyline: every corner becomes a
ramp-arc-ramp turn (curvature linear in arc length up to ``1/R_i`` and back, ``R_i >= r_min``)
tangent to both legs.  The vehicles are tied together by one shared path parameter ``s``: vehicle
``i`` is at arc length ``u_i(s)`` of its flyable path, where ``u_i' = g_i(s)`` is the ratio of its
path length to the team's on each stretch between corner centres, blended C2 (quintic) across
the corners.  Every bound then depends on ``s`` alone, and :func:`check_geometry` verifies each
of them on a fine ``s`` grid with Lipschitz margins (``d_ei`` changes at most ``g_i ds``,
``d_ij`` at most ``(g_i + g_j) ds`` between grid points), so they hold for *every* ``s``, not only
at samples.  A corner tighter than the corridor allows with ``r_min``, or a spacing band the
paths break, is rejected with a one-line :class:`CorridorError` naming the vehicle(s) and ``s``.

**When (the path-parameter timing law, the receding-horizon engine).**  The shared state is
``(s, V = ds/dt)``, the shared control the path acceleration ``A`` held over one step.  Member
``i`` flies at ``V_i = V g_i(s)`` with turn rate ``omega_i = V h_i(s)``, ``h_i = kappa_i g_i``, so
``dV_i/dt = A g_i + V^2 g_i'`` and ``d omega_i/dt = A h_i + V^2 h_i'``.  For ``|A| <= A_lim`` the
member is admissible on a grid cell of ``s`` for every ``V`` in an interval ``C_i`` (speed band,
stall at the level-turn load factor, bank, the rate limits with ``A_lim`` reserved; the radius
``V_i/|omega_i| = 1/|kappa_i| >= r_min`` is geometric), computed with rigorous in-cell padding.
``S_i(s)``, the intersection of ``C_i`` over ``[s, end)``, is where holding ``V`` is safe forever
(the straight extension beyond the end is admissible at any ``V`` of the last cell); the team's
``S = intersection of S_i`` must not be empty (else: rejected, naming the two vehicles).

* Backup law (candidate 0, a state feedback shared by all): ``A = -A_lim`` while
  ``V > max S(s)``, ``A = +A_lim`` while ``V < min S(s)``, else ``A = 0`` (hold).
* Acceptance (agent ``i``, its own envelope only): ``|A| <= A_lim``; ``V`` and ``V + A dt`` inside
  ``C_i`` on every cell the step can reach (speeds in between are then inside too: convexity);
  and the backup from the next state, rolled out exactly at the sample period with the same
  floating-point additions the engine makes (:meth:`TimingKernel.tails`), stays so until it
  holds a speed inside ``S_i``.  The backup from the next state is the tail of the verified
  one, bit for bit: the recursive-feasibility contract of :mod:`planner.engine.problem`.  The start
  is
  checked the same way (:class:`InfeasibleStartError` naming the vehicle otherwise).  So the
  team may cruise faster than a tight stretch ahead allows and brakes just in time for it.

**Team goal (universal barrier function, seed eqs. 14-21 and 34).**  The path speed error
``e = V - v_d`` to the desired path speed ``v_d(s)`` (cruise, kept inside the team's band
``[lo, hi]`` admissible around ``s``) is transformed by the UBF
``eta = Omega_H Omega_L e / ((Omega_H - e)(Omega_L + e))`` with ``Omega_H = hi - v_d``,
``Omega_L = v_d - lo``; the timing law ``A = -K_s eta / (d eta / d e)`` makes
``d(eta^2/2)/dt = -K_s eta^2`` and slows to zero at either bound.  Candidates: the backup, the
UBF law and a grid of ``A`` in ``[-A_lim, A_lim]``; cost ``(A - A_ubf)^2``.  (The barrier shapes
the team-goal control; the guarantee does not rely on it: the acceptance test does.)

Wind is not supported yet (the member airspeeds would not scale with ``V``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.core.fleet import no_common_speed
from planner.core.frames import wrap_pi
from planner.core.plan import Plan, Track
from planner.core.spec import MissionSpec
from planner.engine.problem import (
    Agent,
    AgentReply,
    InfeasibleStartError,
    Problem,
    RunResult,
    TeamSetup,
    team_fields,
)

FloatArray = NDArray[np.float64]

#: Relative shrink of every envelope limit in the speed intervals (float rounding, never physics).
GUARD = 1e-6
#: Fraction of the turn-acceleration limit the corner ramps are designed for (at 1.15 cruise).
RAMP_TACC_FRACTION = 0.5
#: Default corner radius as a multiple of the vehicle's r_min (when the path gives none).
DEFAULT_RADIUS_FACTOR = 1.25
#: Shortest curvature ramp, m: longer than a few cells of the check grid, so every cell sees
#: at most its two end pieces' curvature rates (the grid step must stay below MIN_RAMP_M / 4).
MIN_RAMP_M = 10.0
#: Largest corner turn angle, rad (a reversal cannot be flown tangent to both legs).
MAX_TURN_RAD = math.radians(170.0)
#: Timing-law acceleration limit as a fraction of the smallest member accel_max.
A_LIM_FRACTION = 0.3
#: Start tolerances: position (m), heading (rad), airspeed (relative).
START_POS_TOL_M = 1.0
START_HEADING_TOL_RAD = math.radians(1.0)
START_SPEED_TOL = 0.01

_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_NODES = 0.5 * (_GL_X + 1.0)
_GL_WEIGHTS = 0.5 * _GL_W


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


# --------------------------------------------------------------------------------------------
# the shared path parameter
# --------------------------------------------------------------------------------------------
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


def _interp_knots(s: FloatArray, ks: FloatArray, vals: FloatArray) -> FloatArray:
    """Piecewise-linear bound through knots, constant outside."""
    return np.interp(s, ks, vals)


# --------------------------------------------------------------------------------------------
# setup and geometry check
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpacingSpec:
    """Bounds on one neighbour distance as functions of the shared path parameter.

    Attributes:
        i, j: vehicle indices.
        s_m, min_m, max_m: knots (piecewise linear in s, constant beyond the ends), m.
    """

    i: int
    j: int
    s_m: FloatArray
    min_m: FloatArray
    max_m: FloatArray


@dataclass(frozen=True)
class CorridorSetup(TeamSetup):
    """Everything the corridor problem needs, SI units.

    Attributes (besides :class:`~planner.engine.problem.TeamSetup`'s team):
        paths: the flyable paths.
        sync: the shared path parameter map.
        corridor_s, corridor_m: knots of the team's distance-to-path bound Omega_H(s), m.
        corridor_by_vehicle: per vehicle (s knots, half widths): its own bound (the team's
            unless its path gives one).
        spacing: neighbour-distance bounds.
        dt, duration_max, cruise: sample period (s), time limit (s), desired path speed (m/s).
        grid: the s grid of the checks, m.
        initial: per vehicle (north_m, east_m, heading_rad, airspeed_mps) at t = 0.
    """

    paths: tuple[FlyablePath, ...]
    sync: SyncMap
    corridor_s: FloatArray
    corridor_m: FloatArray
    corridor_by_vehicle: tuple[tuple[FloatArray, FloatArray], ...]
    spacing: tuple[SpacingSpec, ...]
    dt: float
    duration_max: float
    cruise: float
    grid: FloatArray
    initial: tuple[tuple[float, float, float, float], ...]


def _member_geometry(
    paths: Sequence[FlyablePath], sync: SyncMap, s: FloatArray
) -> dict[str, FloatArray]:
    """Positions, headings, speed ratios and turn ratios of all members at ``s``: (N, M)."""
    u, g, gp = sync.evaluate(s)
    out = {k: np.empty_like(u) for k in ("n", "e", "phi", "kap", "dkap")}
    for i, p in enumerate(paths):
        out["n"][i], out["e"][i], out["phi"][i], out["kap"][i], out["dkap"][i] = p.evaluate(u[i])
    out.update(u=u, g=g, gp=gp)
    out["h"] = out["kap"] * g
    out["hp"] = out["dkap"] * g * g + out["kap"] * gp
    return out


def _where(su: CorridorSetup, i: int, s: float) -> str:
    """'at s = 1234 m (turn at waypoint 2)' style location for messages."""
    u = float(su.sync.evaluate(np.array([s]))[0][i, 0])
    for c in su.paths[i].corners:
        if c.u_in - 1.0 <= u <= c.u_out + 1.0:
            return (
                f"at s = {s:.0f} m (its turn of {math.degrees(abs(c.turn_rad)):.0f} deg at "
                f"waypoint {c.vertex}, radius {c.radius_m:.0f} m)"
            )
    return f"at s = {s:.0f} m"


def check_geometry(su: CorridorSetup) -> dict[str, FloatArray]:
    """Verify every geometric bound for every s (grid + Lipschitz margins); return the grid
    geometry.  Raises :class:`CorridorError` naming the first broken bound."""
    s = su.grid
    geo = _member_geometry(su.paths, su.sync, s)
    ds = float(np.max(np.diff(s)))
    gmax = np.max(geo["g"], axis=1)  # (N,)
    # turn radius (geometric: V_i / |omega_i| = 1 / |kappa_i|)
    for i, env in enumerate(su.envelopes):
        kmax = float(np.max(np.abs(geo["kap"][i])))
        if kmax * env.r_min_m > 1.0 + 1e-9:
            k = int(np.argmax(np.abs(geo["kap"][i])))
            raise CorridorError(
                f"vehicle {su.ids[i]!r}: {_where(su, i, float(s[k]))} its turn radius "
                f"{1 / kmax:.0f} m is below its r_min {env.r_min_m:g} m"
            )
    for i, p in enumerate(su.paths):
        omega = _interp_knots(s, *su.corridor_by_vehicle[i])
        d = p.distance_to_polyline(geo["n"][i], geo["e"][i])
        slack = omega - d - gmax[i] * ds
        k = int(np.argmin(slack))
        if slack[k] < 0:
            raise CorridorError(
                f"vehicle {su.ids[i]!r}: {_where(su, i, float(s[k]))} the flyable path is "
                f"{d[k]:.1f} m from its path, the corridor allows {omega[k]:.1f} m (r_min "
                f"{su.envelopes[i].r_min_m:g} m, turn-acceleration ramps)"
            )
    for sp in su.spacing:
        i, j = sp.i, sp.j
        d = np.hypot(geo["n"][i] - geo["n"][j], geo["e"][i] - geo["e"][j])
        lip = (gmax[i] + gmax[j]) * ds
        lo = _interp_knots(s, sp.s_m, sp.min_m)
        hi = _interp_knots(s, sp.s_m, sp.max_m)
        for slack, word in ((d - lip - lo, "below"), (hi - d - lip, "above")):
            k = int(np.argmin(slack))
            if slack[k] < 0:
                raise CorridorError(
                    f"vehicles {su.ids[i]!r} and {su.ids[j]!r}: {_where(su, i, float(s[k]))} "
                    f"their distance {d[k]:.1f} m is {word} the band [{lo[k]:.1f}, {hi[k]:.1f}] m"
                )
    return geo


def speed_intervals(
    su: CorridorSetup, geo: dict[str, FloatArray], a_lim: float
) -> tuple[FloatArray, FloatArray]:
    """Per member and grid cell, the path speeds V (m/s) admissible for every |A| <= a_lim:
    (lo, hi), each (N, M-1).  Empty cells have lo > hi."""
    s = su.grid
    ds = np.diff(s)[None, :]

    def cmax(x: FloatArray) -> FloatArray:
        return np.maximum(x[:, :-1], x[:, 1:])

    def cmin(x: FloatArray) -> FloatArray:
        return np.minimum(x[:, :-1], x[:, 1:])

    # Within a cell the derivatives move by at most (Lipschitz constant) * ds: g'' is bounded
    # by the blends (|sigma''| <= 10/sqrt(3) over (2 w)^2 per blend), and since kappa is linear
    # on each piece, d(h')/ds = 3 kappa' g g' + kappa g'' (jumps of kappa' sit at cell ends
    # or are covered by the max over both ends).
    sync = su.sync
    dr = np.abs(np.diff(sync.ratios, axis=1))  # (N, W-2)
    w = sync.half_windows
    g2 = (dr * (10.0 / math.sqrt(3.0)) / np.maximum(2.0 * w, 1e-300) ** 2).sum(axis=1)
    lip_gp = g2[:, None]
    lip_hp = (
        3.0
        * np.max(np.abs(geo["dkap"]), axis=1)
        * np.max(geo["g"], axis=1)
        * np.max(np.abs(geo["gp"]), axis=1)
        + np.max(np.abs(geo["kap"]), axis=1) * g2
    )[:, None]
    gp_abs = cmax(np.abs(geo["gp"])) * 1.001 + lip_gp * ds + 1e-12
    hp_abs = cmax(np.abs(geo["hp"])) * 1.001 + lip_hp * ds + 1e-12
    # g and |h| vary by at most |g'| ds and |h'| ds within a cell
    g_lo = cmin(geo["g"]) - gp_abs * ds
    g_hi = cmax(geo["g"]) + gp_abs * ds
    h_hi = cmax(np.abs(geo["h"])) + hp_abs * ds
    g1 = 1.0 - GUARD
    n = len(su.envelopes)
    lo = np.empty((n, s.size - 1))
    hi = np.empty((n, s.size - 1))
    for i, env in enumerate(su.envelopes):
        gl, gh, hh = g_lo[i], g_hi[i], h_hi[i]
        vlo = env.v_min_mps * (1 + GUARD) / gl
        vs = env.stall_margin * env.v_stall_mps * (1 + GUARD)
        coef = gl**4 - vs**4 * gh**2 * hh**2 / env.g_mps2**2
        with np.errstate(divide="ignore", invalid="ignore"):
            v_stall = np.where(coef > 0, vs / np.maximum(coef, 1e-300) ** 0.25, np.inf)
            vhi = env.v_max_mps * g1 / gh
            bank = np.sqrt(
                env.g_mps2 * math.tan(env.bank_max_rad) * g1 / np.maximum(gh * hh, 1e-300)
            )
            acc_room = env.accel_max_mps2 * g1 - a_lim * gh
            acc = np.where(acc_room > 0, np.sqrt(np.maximum(acc_room, 0) / gp_abs[i]), 0.0)
            tac_room = env.turn_accel_max_rps2 * g1 - a_lim * hh
            tac = np.where(tac_room > 0, np.sqrt(np.maximum(tac_room, 0) / hp_abs[i]), 0.0)
        lo[i] = np.maximum(vlo, v_stall)
        hi[i] = np.minimum.reduce([vhi, bank, acc, tac])
    return lo, hi


# --------------------------------------------------------------------------------------------
# engine parts
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimingState:
    """The shared virtual state: the path parameter and its rate.

    Attributes:
        t: time, s.
        s: shared path parameter, m.
        v: path speed ds/dt, m/s.
        a: path acceleration over the step that ended here, m/s^2.
    """

    t: float
    s: float
    v: float
    a: float = 0.0


#: Hysteresis of the backup law's switching and tolerance of the members' checks, m/s (the
#: speed intervals are already shrunk by GUARD, far more than this).
SWITCH_EPS = 1e-9
CHECK_TOL = 2e-9


class TimingKernel:
    """The speed tables and the acceptance test, shared by the agents and the vectorised path.

    Per member ``i`` and grid cell ``k``: ``cell_lo/hi`` (the speeds admissible on that cell),
    ``win_lo/hi`` (on every cell one step can reach from cell ``k``, plus one on each side),
    ``lo/hi_suf`` (on every cell from ``k`` to the end: holding the speed is safe forever).
    The team's suffix band ``team_lo/hi`` drives the backup law.
    """

    def __init__(
        self,
        grid: FloatArray,
        cell_lo: FloatArray,
        cell_hi: FloatArray,
        dt: float,
        a_lim: float,
    ) -> None:
        self.grid = grid
        self.dt = dt
        self.a_lim = a_lim
        self.lo_suf = np.maximum.accumulate(cell_lo[:, ::-1], axis=1)[:, ::-1]
        self.hi_suf = np.minimum.accumulate(cell_hi[:, ::-1], axis=1)[:, ::-1]
        self.team_lo = self.lo_suf.max(axis=0)
        self.team_hi = self.hi_suf.min(axis=0)
        # the fastest path speed any admissible state has (each member's v_max bounds its cells)
        v_top = float(np.max(np.min(cell_hi, axis=0)))
        n_cells = cell_lo.shape[1]
        reach = math.ceil((v_top * dt + a_lim * dt * dt) / float(np.min(np.diff(grid)))) + 1
        pad = reach + 1
        lo_p = np.pad(cell_lo, ((0, 0), (1, pad)), mode="edge")
        hi_p = np.pad(cell_hi, ((0, 0), (1, pad)), mode="edge")
        win = reach + 2  # cells k-1 .. k+reach
        sw = np.lib.stride_tricks.sliding_window_view
        self.win_lo = sw(lo_p, win, axis=1)[:, :n_cells].max(axis=2)
        self.win_hi = sw(hi_p, win, axis=1)[:, :n_cells].min(axis=2)
        band = float(np.max(self.team_hi) - np.min(self.team_lo)) if n_cells else 0.0
        self.j_max = max(2, math.ceil(max(band, 0.0) / (a_lim * dt)) + 2)
        self.n_cells = n_cells
        # the step and its backup tails are a pure function of the shared state and the
        # candidates: every agent would compute the same arrays, so one step's are kept
        self._memo: tuple[tuple[float, float, bytes], dict[str, Any]] | None = None

    def cells(self, s: FloatArray) -> NDArray[np.intp]:
        """Grid cells containing ``s`` (the last cell beyond the grid)."""
        k = np.searchsorted(self.grid, s, side="right") - 1
        return np.clip(k, 0, self.n_cells - 1)

    def backup_a(self, s: float, v: float) -> float:
        """The backup law (a state feedback, the same for every agent): brake at A_lim while the
        path speed is above what the team may hold from here on, accelerate while below, else
        hold the speed."""
        k = int(self.cells(np.array([s]))[0])
        if v > self.team_hi[k] + SWITCH_EPS:
            return -self.a_lim
        if v < self.team_lo[k] - SWITCH_EPS:
            return self.a_lim
        return 0.0

    def tails(self, s1: FloatArray, v1: FloatArray) -> dict[str, Any]:
        """The backup from each state (s1[k], v1[k]) until it holds: (K, J) speeds and cells
        (the same additions in the same order as :meth:`CorridorProblem.advance`, so the run
        reproduces them bit for bit), the index where it holds, and whether it ever does."""
        dt = self.dt
        k1 = self.cells(s1)
        d = np.where(
            v1 > self.team_hi[k1] + SWITCH_EPS,
            -1.0,
            np.where(v1 < self.team_lo[k1] - SWITCH_EPS, 1.0, 0.0),
        )
        if not np.any(d):
            return {
                "v": v1[:, None],
                "k": k1[:, None],
                "hold": np.zeros(v1.size, int),
                "valid": np.ones(v1.size, bool),
            }
        jn = self.j_max
        acc = d * self.a_lim
        inc_v = np.broadcast_to((acc * dt)[:, None], (v1.size, jn))
        v = np.cumsum(np.concatenate([v1[:, None], inc_v], axis=1), axis=1)
        inc_s = v[:, :-1] * dt + (0.5 * acc * dt * dt)[:, None]
        s = np.cumsum(np.concatenate([s1[:, None], inc_s], axis=1), axis=1)
        k = self.cells(s)
        hi_t, lo_t = self.team_hi[k], self.team_lo[k]
        cont = np.where(
            (d < 0)[:, None],
            v > hi_t + SWITCH_EPS,
            np.where((d > 0)[:, None], v < lo_t - SWITCH_EPS, False),
        )
        stop = ~cont
        hold = np.argmax(stop, axis=1)
        rows = np.arange(v1.size)
        vh = v[rows, hold]
        valid = stop.any(axis=1)
        valid &= (vh >= lo_t[rows, hold] - SWITCH_EPS) & (vh <= hi_t[rows, hold] + SWITCH_EPS)
        return {"v": v, "k": k, "hold": hold, "valid": valid}

    def _shared(self, st: TimingState, cands: FloatArray) -> dict[str, Any]:
        """The next states under each candidate and their backup tails (memoised per step)."""
        key = (st.s, st.v, cands.tobytes())
        if self._memo is not None and self._memo[0] == key:
            return self._memo[1]
        dt = self.dt
        a = cands[:, 0]
        v1 = st.v + a * dt
        s1 = st.s + (st.v * dt + 0.5 * a * dt * dt)
        out = {
            "a": a,
            "v1": v1,
            "k0": int(self.cells(np.array([st.s]))[0]),
            "tails": self.tails(s1, v1),
        }
        self._memo = (key, out)
        return out

    def accept(self, rows: slice, st: TimingState, cands: FloatArray) -> NDArray[np.bool_]:
        """Acceptance masks (n, K) of the members in ``rows``: |A| <= A_lim, the step's speeds
        inside the member's window, and the backup from the next state admissible for it
        until it holds a speed that is admissible from there on forever."""
        sh = self._shared(st, cands)
        a, v1, k0, tl = sh["a"], sh["v1"], sh["k0"], sh["tails"]
        wl = self.win_lo[rows, k0][:, None] - CHECK_TOL
        wh = self.win_hi[rows, k0][:, None] + CHECK_TOL
        ok = (np.abs(a) <= self.a_lim * (1 + 1e-12))[None, :]
        ok = ok & (st.v >= wl) & (st.v <= wh) & (v1[None, :] >= wl) & (v1[None, :] <= wh)
        v, k, hold = tl["v"], tl["k"], tl["hold"]
        ok &= tl["valid"][None, :]
        jn = int(np.max(hold)) if hold.size else 0
        if jn > 0:  # braking or accelerating steps before the hold: inside the windows
            kk = k[:, :jn]
            lo = self.win_lo[rows][:, kk] - CHECK_TOL  # (n, K, jn)
            hi = self.win_hi[rows][:, kk] + CHECK_TOL
            va, vb = v[None, :, :jn], v[None, :, 1 : jn + 1]
            step_ok = (va >= lo) & (va <= hi) & (vb >= lo) & (vb <= hi)
            active = np.arange(jn)[None, :] < hold[:, None]
            ok &= np.all(step_ok | ~active[None, :, :], axis=2)
        r = np.arange(v.shape[0])
        kh = k[r, hold]
        vh = v[r, hold]
        ok &= (vh[None, :] >= self.lo_suf[rows][:, kh] - CHECK_TOL) & (
            vh[None, :] <= self.hi_suf[rows][:, kh] + CHECK_TOL
        )
        return ok


class CorridorTable:
    """The sample log (one row per vehicle) over the shared timing kernel."""

    def __init__(self, kernel: TimingKernel, n: int) -> None:
        self.kernel = kernel
        self.log_s: list[list[float]] = [[] for _ in range(n)]
        self.log_v: list[list[float]] = [[] for _ in range(n)]


class CorridorAgent(Agent[TimingState]):
    """One vehicle: its own speed windows and suffix band (its envelope along its own path)."""

    def __init__(self, index: int, table: CorridorTable) -> None:
        self.index = index
        self.table = table
        self.rows = slice(index, index + 1)

    def evaluate(self, shared: TimingState, candidates: FloatArray) -> AgentReply:
        """Accept A when this member stays admissible over the step and the backup after it."""
        return AgentReply(self.index, self.table.kernel.accept(self.rows, shared, candidates)[0])

    def commit(self, shared: TimingState, control: FloatArray) -> None:
        """Record this member's sample (its geometry is a function of s; speed V g_i(s))."""
        self.table.log_s[self.index].append(shared.s)
        self.table.log_v[self.index].append(shared.v)


class CorridorProblem(Problem[TimingState]):
    """Path-dependent constraint corridor: geometry checked at setup, timing law planned."""

    def __init__(self, setup: CorridorSetup) -> None:
        self.setup = setup
        self.dt_s = setup.dt
        self.n = len(setup.ids)
        self.a_lim = A_LIM_FRACTION * min(e.accel_max_mps2 for e in setup.envelopes)
        self.k_s = 1.0 / max(5.0, 10.0 * setup.dt)  # UBF timing-law gain, 1/s
        geo = check_geometry(setup)
        self.geo = geo
        lo, hi = speed_intervals(setup, geo, self.a_lim)
        self.cell_lo, self.cell_hi = lo, hi
        # suffix intersections: admissible from this cell to the end (and beyond: the last cell
        # is the straight extension)
        self.kernel = TimingKernel(setup.grid, lo, hi, setup.dt, self.a_lim)
        self.lo_suf, self.hi_suf = self.kernel.lo_suf, self.kernel.hi_suf
        self.team_lo, self.team_hi = self.kernel.team_lo, self.kernel.team_hi
        self._check_bands()
        self.v0 = self._check_start()
        cands = [-1.0, -0.5, -0.25, -0.1, 0.1, 0.25, 0.5, 1.0]
        self.grid_a = np.array(cands) * self.a_lim

    # --- setup checks --------------------------------------------------------------------------
    def _check_bands(self) -> None:
        su = self.setup
        for i, vid in enumerate(su.ids):
            k = int(np.argmax(self.cell_lo[i] - self.cell_hi[i]))
            if self.cell_lo[i, k] > self.cell_hi[i, k]:
                raise CorridorError(
                    f"vehicle {vid!r}: {_where(su, i, float(su.grid[k]))} no path speed keeps it "
                    f"in its envelope (needs >= {self.cell_lo[i, k]:.1f} m/s for speed/stall, "
                    f"allows <= {self.cell_hi[i, k]:.1f} m/s for v_max/bank/acceleration limits)"
                )
        if self.team_lo[0] > self.team_hi[0]:
            i = int(np.argmax(self.lo_suf[:, 0]))
            j = int(np.argmin(self.hi_suf[:, 0]))
            ki = int(np.argmax(self.cell_lo[i]))
            kj = int(np.argmin(self.cell_hi[j]))
            gi = float(self.geo["g"][i, ki])
            gj = float(self.geo["g"][j, kj])
            raise CorridorError(
                f"no path speed keeps the team in its envelopes: vehicle {su.ids[i]!r} needs "
                f">= {self.cell_lo[i, ki]:.1f} m/s {_where(su, i, float(su.grid[ki]))} (speed "
                f"ratio {gi:.2f}), vehicle {su.ids[j]!r} allows <= {self.cell_hi[j, kj]:.1f} m/s "
                f"{_where(su, j, float(su.grid[kj]))} (speed ratio {gj:.2f})"
            )

    def _check_start(self) -> float:
        su = self.setup
        g0 = self.geo["g"][:, 0]
        v0s = []
        for i, (vid, p) in enumerate(zip(su.ids, su.paths, strict=True)):
            ini = su.initial[i]
            dpos = math.hypot(ini[0] - p.pts[0, 0], ini[1] - p.pts[0, 1])
            if dpos > START_POS_TOL_M:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: starts {dpos:.1f} m from the first waypoint of its path "
                    f"(tolerance {START_POS_TOL_M:g} m)"
                )
            dh = abs(float(wrap_pi(ini[2] - p.seg_heading[0])))
            if dh > START_HEADING_TOL_RAD:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: initial heading differs from its path's first leg by "
                    f"{math.degrees(dh):.1f} deg (limit "
                    f"{math.degrees(START_HEADING_TOL_RAD):g} deg)"
                )
            v0s.append(ini[3] / g0[i])
        v0 = float(np.mean(v0s))
        for i, vid in enumerate(su.ids):
            if abs(v0s[i] - v0) > START_SPEED_TOL * v0:
                raise InfeasibleStartError(
                    f"vehicle {vid!r}: initial airspeed {su.initial[i][3]:g} m/s does not match "
                    f"the team's path speed {v0:.2f} m/s times its speed ratio {g0[i]:.3f}"
                )
        st = TimingState(0.0, 0.0, v0)
        backup = np.array([[self.kernel.backup_a(0.0, v0)]])
        ok = self.kernel.accept(slice(0, self.n), st, backup)[:, 0]
        if not ok.all():
            i = int(np.argmin(ok))
            lo, hi = self.lo_suf[i, 0], self.hi_suf[i, 0]
            raise InfeasibleStartError(
                f"vehicle {su.ids[i]!r}: the team starts at path speed {v0:.2f} m/s and cannot "
                f"change it at {self.a_lim:.2f} m/s^2 in time to keep this vehicle admissible "
                f"(it may hold [{lo:.2f}, {hi:.2f}] m/s along its whole path)"
            )
        return v0

    # --- Problem API ---------------------------------------------------------------------------
    def initial_shared(self) -> TimingState:
        """s = 0 at the common path speed of the vehicles' initial airspeeds."""
        return TimingState(0.0, 0.0, self.v0)

    def make_agents(self) -> list[Agent[TimingState]]:
        """One agent per vehicle over a fresh table (each agent uses only its row)."""
        table = CorridorTable(self.kernel, self.n)
        return [CorridorAgent(i, table) for i in range(self.n)]

    def band(self, s: float) -> tuple[float, float]:
        """The team's path speeds that may be held from ``s`` on (intersection of all
        members')."""
        k = int(self.kernel.cells(np.array([s]))[0])
        return float(self.team_lo[k]), float(self.team_hi[k])

    def local_band(self, s: float) -> tuple[float, float]:
        """The team's path speeds admissible around ``s`` now (every member's window)."""
        k = int(self.kernel.cells(np.array([s]))[0])
        return float(self.kernel.win_lo[:, k].max()), float(self.kernel.win_hi[:, k].min())

    def ubf_control(self, st: TimingState) -> float:
        """The universal-barrier-function timing law A = -K_s eta / (d eta / d e), clipped, on
        the band admissible around s (the acceptance test makes the team slow down in time for
        tighter bands ahead)."""
        lo, hi = self.local_band(st.s)
        w = hi - lo
        vd = min(max(self.setup.cruise, lo + 0.15 * w), hi - 0.15 * w)
        e = st.v - vd
        oh, ol = hi - vd, vd - lo
        if w <= 0 or not (-ol < e < oh):
            a = -self.k_s * e
        else:
            a = -self.k_s * e * (oh - e) * (ol + e) / (oh * ol + e * e)
        return max(-self.a_lim, min(self.a_lim, a))

    def candidates(self, shared: TimingState) -> FloatArray:
        """Row 0: the backup law; then the UBF law and a grid of A."""
        b = self.kernel.backup_a(shared.s, shared.v)
        return np.concatenate([[b, self.ubf_control(shared)], self.grid_a])[:, None]

    def team_cost(self, shared: TimingState, candidates: FloatArray) -> FloatArray:
        """Squared distance to the UBF timing law."""
        return (candidates[:, 0] - self.ubf_control(shared)) ** 2

    def advance(self, shared: TimingState, control: FloatArray) -> TimingState:
        """Exact motion of the path parameter under constant A."""
        a = float(control[0])
        dt = self.dt_s
        # the same additions, in the same order, as TimingKernel.tails verified
        return TimingState(
            shared.t + dt, shared.s + (shared.v * dt + 0.5 * a * dt * dt), shared.v + a * dt, a
        )

    def finished(self, shared: TimingState, step: int) -> bool:
        """Every vehicle reached the end of its path, or the time limit."""
        return shared.s >= self.setup.sync.end or shared.t >= self.setup.duration_max - 1e-9

    def evaluate_all(
        self, agents: Sequence[Agent[TimingState]], shared: TimingState, candidates: FloatArray
    ) -> NDArray[np.bool_]:
        """All members at once (same arithmetic as :meth:`CorridorAgent.evaluate`)."""
        return self._table(agents).kernel.accept(slice(0, self.n), shared, candidates)

    def _table(self, agents: Sequence[Agent[TimingState]]) -> CorridorTable:
        a0 = agents[0]
        if not isinstance(a0, CorridorAgent) or len(agents) != self.n:
            raise ValueError("evaluate_all needs the full team made by make_agents()")
        return a0.table

    # --- plan ----------------------------------------------------------------------------------
    def samples(self, s: FloatArray, v: FloatArray) -> dict[str, FloatArray]:
        """Every member's sample arrays (N, M) at path parameters ``s`` and path speeds ``v``."""
        geo = _member_geometry(self.setup.paths, self.setup.sync, s)
        geo["v"] = v[None, :] * geo["g"]
        geo["w"] = v[None, :] * geo["h"]
        return geo

    def to_plan(
        self, result: RunResult[TimingState], planning: dict[str, Any] | None = None
    ) -> Plan:
        """Build the plan from the recorded (s, V) samples; the final sample is the start of the
        backup from the final state (verified at the last step)."""
        su = self.setup
        table = self._table(result.agents)
        states = result.shared
        for a in result.agents:  # final sample: the backup from the last state
            if len(table.log_s[a.index]) == len(states) - 1:
                a.commit(states[-1], np.array([self.kernel.backup_a(states[-1].s, states[-1].v)]))
        t = np.array([x.t for x in states])
        s = np.array(table.log_s[0])
        v = np.array(table.log_v[0])
        geo = self.samples(s, v)
        vehicles = []
        for i in range(len(su.ids)):
            tr = Track(
                t_s=t,
                north_m=geo["n"][i],
                east_m=geo["e"][i],
                up_m=np.full(t.size, float(su.up_m[i])),
                heading_rad=wrap_pi(geo["phi"][i]),
                airspeed_mps=geo["v"][i],
                turn_rate_rps=geo["w"][i],
            )
            vehicles.append(su.vehicle_plan(i, tr))
        dist = {
            vid: p.distance_to_polyline(geo["n"][i], geo["e"][i]).tolist()
            for i, (vid, p) in enumerate(zip(su.ids, su.paths, strict=True))
        }
        spacing = []
        for sp in su.spacing:
            d = np.hypot(geo["n"][sp.i] - geo["n"][sp.j], geo["e"][sp.i] - geo["e"][sp.j])
            spacing.append(
                {
                    "between": [su.ids[sp.i], su.ids[sp.j]],
                    "distance_m": d.tolist(),
                    "min_m": _interp_knots(s, sp.s_m, sp.min_m).tolist(),
                    "max_m": _interp_knots(s, sp.s_m, sp.max_m).tolist(),
                }
            )
        bands = [self.band(x) for x in s]
        stats: dict[str, Any] = dict(result.traffic.per_step())
        stats.update(
            steps=len(states) - 1,
            fallback_steps=result.fallback_steps,
            candidates=int(self.grid_a.size + 2),
            timing_accel_limit_mps2=self.a_lim,
            path_length_m=su.sync.end,
            completed=bool(states[-1].s >= su.sync.end),
        )
        stats.update(planning or {})
        corridor = {
            "type": "constraint_corridor",
            "paths": {
                vid: [{"north_m": float(a), "east_m": float(b)} for a, b in p.pts]
                for vid, p in zip(su.ids, su.paths, strict=True)
            },
            "corners": {
                vid: [
                    {
                        "waypoint": c.vertex,
                        "turn_deg": math.degrees(c.turn_rad),
                        "radius_m": c.radius_m,
                        "ramp_m": c.ramp_m,
                    }
                    for c in p.corners
                ]
                for vid, p in zip(su.ids, su.paths, strict=True)
            },
            "bounds": {
                "corridor": [
                    {"s_m": float(a), "half_width_m": float(b)}
                    for a, b in zip(su.corridor_s, su.corridor_m, strict=True)
                ],
                "corridor_by_vehicle": {
                    vid: [
                        {"s_m": float(a), "half_width_m": float(b)}
                        for a, b in zip(*su.corridor_by_vehicle[i], strict=True)
                    ]
                    for i, vid in enumerate(su.ids)
                },
                "spacing": [
                    {
                        "between": [su.ids[sp.i], su.ids[sp.j]],
                        "knots": [
                            {"s_m": float(a), "min_m": float(b), "max_m": float(c)}
                            for a, b, c in zip(sp.s_m, sp.min_m, sp.max_m, strict=True)
                        ],
                    }
                    for sp in su.spacing
                ],
            },
            "reference": {
                "t_s": t.tolist(),
                "s_m": s.tolist(),
                "path_speed_mps": v.tolist(),
                "band_low_mps": [b[0] for b in bands],
                "band_high_mps": [b[1] for b in bands],
                "corridor_m": _interp_knots(s, su.corridor_s, su.corridor_m).tolist(),
                "distance_to_path_m": dist,
                "spacing": spacing,
            },
        }
        return Plan(
            su.name, dict(su.origin), su.dt, vehicles, {"corridor": corridor, "planning": stats}
        )


# --------------------------------------------------------------------------------------------
# building from a mission
# --------------------------------------------------------------------------------------------
def _knots(items: Sequence[dict[str, Any]], *keys: str) -> tuple[FloatArray, ...]:
    return tuple(np.array([float(it[k]) for it in items]) for k in keys)


def setup_from_spec(spec: MissionSpec, grid_step_m: float = 1.0) -> CorridorSetup:
    """MissionSpec (type ``constraint_corridor``) -> setup (flyable paths, sync, bounds).

    Raises:
        CorridorError / InfeasibleStartError: the mission cannot be flown within its bounds.
    """
    task = spec.task
    if spec.wind is not None and (spec.wind.north_mps or spec.wind.east_mps):
        raise CorridorError("constraint_corridor does not support wind yet (set it to zero)")
    vs = spec.vehicles
    ids = tuple(v.id for v in vs)
    envs = tuple(v.envelope for v in vs)
    msg = no_common_speed(ids, [v.airframe for v in vs], envs)
    if msg:
        raise CorridorError(msg)
    cruise = float(task["cruise_mps"])
    paths = []
    for v in vs:
        pd = task["paths"][v.id]
        pts = np.array([[w["north_m"], w["east_m"]] for w in pd["waypoints"]], dtype=float)
        r = pd.get("turn_radius_m")
        env = v.envelope
        if r is None:
            r = DEFAULT_RADIUS_FACTOR * env.r_min_m
        elif r < env.r_min_m:
            raise CorridorError(
                f"vehicle {v.id!r}: turn_radius_m {r:g} m is below its r_min {env.r_min_m:g} m"
            )
        ramp_v = min(env.v_max_mps, 1.15 * cruise)
        paths.append(FlyablePath(v.id, pts, float(r), ramp_v, env.turn_accel_max_rps2))
    n_wp = {len(p.pts) for p in paths}
    if len(n_wp) != 1:
        raise CorridorError("every vehicle's path needs the same number of waypoints")
    sync = SyncMap.build(paths)
    cs, cm = _knots(task["corridor"], "s_m", "half_width_m")
    spacing = []
    for sp in task.get("spacing") or []:
        a, b = sp["between"]
        s_m, lo, hi = _knots(sp["bounds"], "s_m", "min_m", "max_m")
        spacing.append(SpacingSpec(ids.index(a), ids.index(b), s_m, lo, hi))
    dt = float(task["dt_s"])
    vmax = max(e.v_max_mps for e in envs)
    end = sync.end + 2.0 * vmax * dt + 10.0
    if not 0 < grid_step_m <= MIN_RAMP_M / 4:
        raise ValueError(f"grid_step_m must be in (0, {MIN_RAMP_M / 4:g}] m, got {grid_step_m:g}")
    m = max(2, math.ceil(end / grid_step_m) + 1)
    extra = [cs, *[sp.s_m for sp in spacing], sync.knots]
    knots = np.unique(np.concatenate([x[x < end] for x in extra]))
    base = np.linspace(0.0, end, m)
    # drop the uniform points next to a knot, so no cell is much shorter than grid_step_m (the
    # timing kernel sizes its one-step windows by the shortest cell)
    near = np.min(np.abs(base[:, None] - knots[None, :]), axis=1) < 0.25 * (end / (m - 1))
    near[[0, -1]] = False
    grid = np.unique(np.concatenate([base[~near], knots]))
    return CorridorSetup(
        **team_fields(spec),
        paths=tuple(paths),
        sync=sync,
        corridor_s=cs,
        corridor_m=cm,
        corridor_by_vehicle=tuple(
            _knots(task["paths"][v.id]["corridor"], "s_m", "half_width_m")
            if task["paths"][v.id].get("corridor")
            else (cs, cm)
            for v in vs
        ),
        spacing=tuple(spacing),
        dt=dt,
        duration_max=float(task["duration_max_s"]),
        cruise=cruise,
        grid=grid,
        initial=tuple(
            (v.initial.north_m, v.initial.east_m, v.initial.heading_rad, v.initial.airspeed_mps)
            for v in vs
        ),
    )


def build_constraint_corridor(spec: MissionSpec) -> CorridorProblem:
    """MissionSpec (type ``constraint_corridor``) -> problem (raises CorridorError when the
    bounds cannot be met with the envelopes)."""
    return CorridorProblem(setup_from_spec(spec))


# --------------------------------------------------------------------------------------------
# scaling workload (benchmarks/ calls this)
# --------------------------------------------------------------------------------------------
def lane_corridor_spec(
    n: int,
    spacing_m: float = 60.0,
    squeeze: float = 0.5,
    turn_deg: float = 10.0,
    airframe_name: str = "c172p",
    dt_s: float = 0.1,
    airspeed_mps: float | None = None,
    length_scale: float = 1.0,
) -> MissionSpec:
    """``n`` identical airframes abreast on parallel lanes ``spacing_m`` apart that squeeze to
    ``squeeze * spacing_m`` through a gap and widen again, then a ``turn_deg`` right turn on
    concentric radii (inner radius 1.6 r_min); corridor 10 m plus 10 % of the outer lane's offset
    (60 m more in the turn), neighbour bands
    +/- 30 % of the lane spacing (wider in the turn); ``length_scale`` stretches the paths (wide
    teams need longer legs for their lane changes)."""
    from planner.core.airframes import airframe
    from planner.core.spec import InitialState, VehicleSpec

    af = airframe(airframe_name)
    env = af.envelope
    v0 = af.cruise_mps if airspeed_mps is None else airspeed_mps
    offs = [(i - 0.5 * (n - 1)) * spacing_m for i in range(n)]
    r_c = 1.6 * env.r_min_m + max(offs)
    th = math.radians(turn_deg)
    k = length_scale
    cen = [(0.0, 0.0), (1500.0, 0.0), (2300.0, 0.0), (3300.0, 0.0), (4100.0, 0.0), (5600.0, 0.0)]
    cen = [(k * a, k * b) for a, b in cen]
    cen.append((k * (5600.0 + 2500.0 * math.cos(th)), k * 2500.0 * math.sin(th)))
    sc = [1.0, 1.0, squeeze, squeeze, 1.0, 1.0, 1.0]

    def lane(b0: float) -> list[dict[str, float]]:
        pts = []
        for k, (pn, pe) in enumerate(cen):
            h0 = math.atan2(pe - cen[k - 1][1], pn - cen[k - 1][0]) if k else None
            h1 = math.atan2(cen[k + 1][1] - pe, cen[k + 1][0] - pn) if k + 1 < len(cen) else None
            h0 = h1 if h0 is None else h0
            h1 = h0 if h1 is None else h1
            assert h0 is not None and h1 is not None
            b = b0 * sc[k] / math.cos(0.5 * (h1 - h0))
            hb = 0.5 * (h0 + h1)
            pts.append({"north_m": pn - b * math.sin(hb), "east_m": pe + b * math.cos(hb)})
        return pts

    vehicles = []
    paths = {}
    for i, b in enumerate(offs):
        p = lane(b)
        vid = f"u{i}"
        vehicles.append(
            VehicleSpec(
                id=vid,
                sysid=1 + i % 254,
                airframe=airframe_name,
                envelope=env,
                initial=InitialState(p[0]["north_m"], p[0]["east_m"], 300.0, 0.0, v0),
                link=f"udpout:127.0.0.1:{20000 + i}",
            )
        )
        paths[vid] = {"waypoints": p, "turn_radius_m": r_c - b}
    knots = [k * x for x in (0.0, 1400.0, 2400.0, 3200.0, 4200.0, 5000.0, 5300.0, 7000.0, 7500.0)]
    scale = [1.0, 1.0, squeeze, squeeze, 1.0, 1.0, 1.0, 1.0, 1.0]
    turn = [1.0] * 6 + [1.6, 1.6, 1.0]
    spacing = [
        {
            "between": [f"u{i}", f"u{i + 1}"],
            "bounds": [
                {"s_m": s, "min_m": 0.7 * spacing_m * f, "max_m": 1.3 * spacing_m * f * t}
                for s, f, t in zip(knots, scale, turn, strict=True)
            ],
        }
        for i in range(n - 1)
    ]
    w = 10.0 + 0.1 * max(offs)  # the lane changes of the outer lanes cut more
    task = {
        "type": "constraint_corridor",
        "dt_s": dt_s,
        "duration_max_s": 900.0,
        "cruise_mps": v0,
        "paths": paths,
        "corridor": [
            {"s_m": 0.0, "half_width_m": w},
            {"s_m": k * 5000.0, "half_width_m": w},
            {"s_m": k * 5300.0, "half_width_m": 60.0 + w},
            {"s_m": k * 7000.0, "half_width_m": 60.0 + w},
            {"s_m": k * 7500.0, "half_width_m": w},
        ],
        "spacing": spacing,
    }
    return MissionSpec(
        name=f"lanes_{n}",
        origin={"lat_deg": 47.0, "lon_deg": 8.0, "alt_m": 500.0},
        vehicles=tuple(vehicles),
        wind=None,
        task=task,
    )
