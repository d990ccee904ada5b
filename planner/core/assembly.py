"""Time-coordinated assembly: every vehicle from wherever it flies to its formation entry state at
one common time ``T`` (issue 14, first slice).  Pure numpy, no I/O.

Given each vehicle's envelope and initial state (north, east, up, heading, airspeed; flying
straight, turn rate 0) and its entry state (position, the formation's heading ``psi`` and start
speed ``v_f`` at ``T``, turn rate 0), :func:`plan_assembly` returns sampled tracks at the
mission's ``dt`` (the :class:`planner.core.plan.Track` arrays) from ``t = 0`` to ``t = T``.

**Construction** (per vehicle, on the sample grid):

1. the speed ramps from the initial airspeed to a join speed ``v_j`` (searched in the band), on
   a straight on the initial heading or through what follows; then optionally a detour turn or
   an S-turn and an "extended leg" (time coordination);
2. turn 1 (plus ``k`` full loiter circles for time coordination);
3. a straight whose speed ramps ``v_j -> V_s -> v_j`` (``V_s`` inside the vehicle's own
   straight-flight band: the speed part of the time coordination);
4. turn 2 onto ``psi``, and the ramp from ``v_j`` to the formation's ``v_f`` (through turn 2 or
   on a straight on ``psi``);
5. the common run-in: a straight at ``v_f`` on ``psi`` for ``run_in_s``, ending at the entry.

Turns 1-2-straight are the CSC words of Dubins' shortest paths (Dubins 1957: between two
oriented points a shortest path of bounded curvature is CSC or CCC; for the words used here a
CSC always exists).  The word, the loiter count ``k`` and the extension are searched; then a
2x2 Newton iteration on (turn-1 angle, ``V_s``) puts the run-in start at its point to 1e-7 m,
on the *discrete* model itself (the heading is the trapezoid integral of the sampled turn rates,
the position that of the sampled velocities: exactly what ``skyform verify`` checks, residual 0),
so the Dubins geometry is only the first guess and the ramps need no closed form.

**Guarantees and what they rest on.**

* *Admissible samples* (speed band with stall at the load factor, bank, r_min, acceleration,
  turn-rate change): turn rates are trapezoids (ramps at <= 0.9 ``turn_accel_max``, the
  clothoid-like transitions of continuous-curvature paths) with a plateau <= 0.85 of
  :meth:`Envelope.turn_rate_max` (which contains the stall at the load factor, the bank and
  the radius limits) at the turn's constant speed, or, for the options whose speed ramps run
  through the turns, at every speed between the initial, join and entry speeds; speeds change
  by linear ramps at <= 0.95 ``accel_max``, never two ramps at once.  This rests on
  construction, and every track is re-checked with
  :func:`planner.core.envelope.admissibility_3d` before it is returned (a failing option is
  discarded, never returned).
* *Kinematic consistency*: headings and positions are the trapezoid integrals of the samples
  (residual 0 against the verifier's bound, :mod:`mission.verify.consistency`).
* *Arrival at T exactly*: every vehicle has the same number of samples, ``T / dt``; the
  run-in start is met by the Newton iteration (tolerance 1e-7 m), the run-in is straight.
  The time coordination is McLain and Beard's (McLain & Beard 2000, "Trajectory planning for
  coordinated rendezvous of unmanned air vehicles", AIAA GNC; Beard, McLain et al. 2006,
  "Decentralized cooperative aerial surveillance using fixed-wing miniature UAVs", Proc. IEEE):
  the team agrees on one arrival time ``T >= max_i`` (earliest feasible arrival of vehicle
  ``i``), and each vehicle meets it by lengthening its path and choosing its speed in its band.
  Here ``T`` is the smallest grid time for which every vehicle's search succeeds (``asap``) or
  the one asked for.
* *Separation*: during the join each vehicle flies its own altitude layer, layers
  ``>= separation`` apart, assigned in the order of the initial altitudes (rate-limited climbs,
  :func:`planner.core.vertical.altitude_profile`, inside every member's vertical limits); all
  return to the formation altitude only on the common run-in, where every vehicle flies straight
  on ``psi`` at ``v_f`` on its own lane and reaches its slot at ``T``: their relative positions
  are the slot offsets, so the slots' spacing (>= separation, checked) separates them whatever
  the altitudes.  The layer argument is an assumption during the initial climb to the layers
  (vehicles starting close in both altitude and position), so the result is *checked*: the
  closest approach of every pair over the continuous tracks (the exact minimum distance of the
  linearly interpolated segments between samples, less the chord deviation ``J dt^2 / 8`` of
  each vehicle, bounded from its samples: :func:`segment_min_distance`) must be >=
  ``separation``, else the next ``T`` is tried and finally the plan is refused.

**Lower bound** (:func:`lower_bound_s`): a vehicle cannot reach its entry (position and
heading) sooner than the shortest Dubins path of radius ``r_min`` (all six words; Dubins 1957)
flown at ``v_max``; the team's bound is the largest over the vehicles.

**Limits (stated, not hidden).** Steady wind only, absorbed by the Newton iteration (a strong
wind can make the search fail: refused).  The vehicles start flying straight (the initial
state has no turn rate).  The search is finite (join speeds, extensions ``EXTENSIONS_S``,
detours and S-turns ``PRE_MANOEUVRES``, turn widths ``WIDTHS``, loiter circles up to
``LOITER_MAX``); a vehicle for which nothing fits is refused, naming it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from planner.core.envelope import Envelope, admissibility_3d
from planner.core.fleet import straight_band
from planner.core.frames import wrap_pi
from planner.core.plan import Track
from planner.core.vertical import altitude_profile, vertical_limits

FloatArray = NDArray[np.float64]

#: Turn-rate plateau as a fraction of :meth:`Envelope.turn_rate_max` at the turn's speed.
TURN_FRACTION = 0.85
#: Turn-rate ramps as a fraction of ``turn_accel_max``.
RAMP_FRACTION = 0.9
#: Speed ramps as a fraction of ``accel_max``.
ACCEL_FRACTION = 0.95
#: The straight's speed stays this fraction inside the vehicle's band.
BAND_GUARD = 0.02
#: Extensions of the initial straight tried, s (an "extended leg").
EXTENSIONS_S = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0, 90.0)
#: Manoeuvres tried before the extension: ("turn", angle) turns onto a detour heading (the
#: extended leg then flies away from the straight path), ("s", d) an S-turn +d, -2 d, +d that
#: adds 4 rho (d - sin d) of path where it stands; angles in degrees.
PRE_MANOEUVRES = (
    ("none", 0.0),
    ("turn", 60.0),
    ("turn", -60.0),
    ("turn", 120.0),
    ("turn", -120.0),
    ("turn", 180.0),
    ("s", 90.0),
    ("s", 135.0),
    ("s", 180.0),
)
#: Most loiter circles tried.
LOITER_MAX = 2
#: Turn rates tried, as fractions of the plateau: wider turns lengthen the path continuously
#: (McLain & Beard's rendezvous stretches the path by the turn radius), filling the time
#: between the straight at the band's bottom and a whole loiter circle more.
WIDTHS = (1.0, 0.75, 0.5, 0.3)
#: Separation tolerance, m: float rounding of positions (the run-in keeps the slots' spacing
#: exactly, to rounding).
SEPARATION_TOL_M = 1e-6
#: Most entry times the ``asap`` search tries past the first (each 1 s later).
ASAP_TRIES = 120
#: Most options handed to the Newton iteration per entry time.
NEWTON_TRIES = 12
#: Alternative paths tried per vehicle of a pair that comes too close, before a later T.
ALTERNATIVES = 3
#: Also try joins whose speed ramps run through the turns.
OVERLAP_RAMPS = True
#: Newton tolerance on the run-in start, m.
NEWTON_TOL_M = 1e-7


class AssemblyError(ValueError):
    """No assembly satisfies the request; the message says why (and which vehicle or field)."""


@dataclass(frozen=True)
class JoinState:
    """A vehicle's state at the start or at the entry of the assembly.

    Attributes:
        north_m, east_m, up_m: position, m.
        heading_rad: heading clockwise from north, rad.
        airspeed_mps: true airspeed, m/s.
    """

    north_m: float
    east_m: float
    up_m: float
    heading_rad: float
    airspeed_mps: float


@dataclass(frozen=True)
class Assembly:
    """The assembly's tracks and what was decided.

    Attributes:
        t_end_s: the common entry time T, s (the tracks' last sample).
        tracks: per vehicle, samples ``t = 0, dt, ..., T``.
        lower_bound_s: the team's lower bound on T (:func:`lower_bound_s`), s.
        lower_bound_vmax_s: the team's time on the shortest paths flyable at v_max
            (:func:`lower_bound_vmax_s`), s.
        run_in_s: length of the common straight run-in, s.
        layers_up_m: each vehicle's altitude layer during the join, m.
        loiters: loiter circles each vehicle flies.
        extension_s: each vehicle's extension of its initial straight, s.
        straight_speed_mps: each vehicle's speed ``V_s`` on its middle straight, m/s.
        min_separation_m: lower bound of the closest approach of any two vehicles over the
            continuous tracks, m (inf for one vehicle).
        closest_pair: the two vehicle indices of that approach.
    """

    t_end_s: float
    tracks: list[Track]
    lower_bound_s: float
    run_in_s: float
    layers_up_m: list[float]
    loiters: list[int]
    extension_s: list[float]
    straight_speed_mps: list[float]
    min_separation_m: float
    closest_pair: tuple[int, int] = (-1, -1)
    words: list[str] = field(default_factory=list)
    lower_bound_vmax_s: float = math.nan


# --- Dubins paths (the lower bound and the first guess) ---------------------------------------


def _mod2pi(x: float) -> float:
    return x - 2.0 * math.pi * math.floor(x / (2.0 * math.pi))


def _dubins_words(d: float, a: float, b: float) -> dict[str, tuple[float, float, float]]:
    """Normalised (t, p, q) of the six Dubins words (Shkel & Lumelsky 2001's closed forms);
    'L' is a positive heading rate in the (north, east) frame (a right turn)."""
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    out: dict[str, tuple[float, float, float]] = {}
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        th = math.atan2(cb - ca, d + sa - sb)
        out["LSL"] = (_mod2pi(-a + th), math.sqrt(p2), _mod2pi(b - th))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        th = math.atan2(ca - cb, d - sa + sb)
        out["RSR"] = (_mod2pi(a - th), math.sqrt(p2), _mod2pi(-b + th))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        th = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out["LSR"] = (_mod2pi(-a + th), p, _mod2pi(-_mod2pi(b) + th))
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        th = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out["RSL"] = (_mod2pi(a - th), p, _mod2pi(b - th))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + p / 2.0)
        out["RLR"] = (t, p, _mod2pi(a - b - t + p))
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + p / 2.0)
        out["LRL"] = (t, p, _mod2pi(_mod2pi(b) - a - t + p))
    return out


def _follow(
    x: float, y: float, h: float, rho: float, word: str, tpq: tuple[float, float, float]
) -> tuple[float, float, float]:
    """End pose of a Dubins word flown from (x, y, h) with radius rho (exact arcs)."""
    for ch, s in zip(word, tpq, strict=True):
        if ch == "S":
            x += rho * s * math.cos(h)
            y += rho * s * math.sin(h)
        else:
            sg = 1.0 if ch == "L" else -1.0
            h2 = h + sg * s
            x += sg * rho * (math.sin(h2) - math.sin(h))
            y += sg * rho * (math.cos(h) - math.cos(h2))
            h = h2
    return x, y, h


def dubins(
    start: tuple[float, float, float], goal: tuple[float, float, float], rho_m: float
) -> dict[str, tuple[float, float, float, float]]:
    """Every valid Dubins word from ``start`` to ``goal`` ((north, east, heading) m, m, rad):
    word -> (length m, first turn rad, straight or middle arc, last turn), signed angles
    (positive = heading increasing, a right turn); each word is re-flown and kept only when it
    reaches the goal (within 1e-6 of the scale).

    Args:
        start: (north_m, east_m, heading_rad) at the start.
        goal: (north_m, east_m, heading_rad) to reach.
        rho_m: turn radius, m.
    """
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    dd = math.hypot(dx, dy)
    phi = math.atan2(dy, dx)
    a = _mod2pi(start[2] - phi)
    b = _mod2pi(goal[2] - phi)
    out = {}
    scale = max(dd, rho_m)
    for word, tpq in _dubins_words(dd / rho_m, a, b).items():
        x, y, h = _follow(start[0], start[1], start[2], rho_m, word, tpq)
        miss = math.hypot(x - goal[0], y - goal[1])
        dh = abs(float(wrap_pi(h - goal[2])))
        if miss > 1e-6 * scale or dh > 1e-6:
            continue
        sg = [(1.0 if c == "L" else -1.0 if c == "R" else 1.0) for c in word]
        out[word] = (
            rho_m * sum(tpq),
            sg[0] * tpq[0],
            (rho_m * tpq[1]) if word[1] == "S" else sg[1] * tpq[1],
            sg[2] * tpq[2],
        )
    return out


def lower_bound_vmax_s(env: Envelope, start: JoinState, entry: JoinState) -> float:
    """The shortest path flyable at ``v_max`` (the Dubins path at the radius ``v_max`` allows,
    ``v_max / turn_rate_max(v_max)``) flown at ``v_max``, s: issue 14's yardstick (not a strict
    bound: a slower vehicle turns tighter).

    Args:
        env: the vehicle's envelope.
        start: initial state; entry: state to reach (its speed is not used).
    """
    w = float(env.turn_rate_max(env.v_max_mps))
    rho = max(env.r_min_m, env.v_max_mps / w) if w > 0 else env.r_min_m
    words = dubins(
        (start.north_m, start.east_m, start.heading_rad),
        (entry.north_m, entry.east_m, entry.heading_rad),
        rho,
    )
    return min(x[0] for x in words.values()) / env.v_max_mps


def lower_bound_s(env: Envelope, start: JoinState, entry: JoinState) -> float:
    """Shortest time from ``start`` to ``entry``'s position and heading, s: the shortest Dubins
    path at radius ``r_min`` (no admissible path is shorter: its curvature is <= 1 / r_min at
    every speed) flown at ``v_max`` (Dubins 1957).

    Args:
        env: the vehicle's envelope.
        start: initial state; entry: state to reach (its speed is not used).
    """
    words = dubins(
        (start.north_m, start.east_m, start.heading_rad),
        (entry.north_m, entry.east_m, entry.heading_rad),
        env.r_min_m,
    )
    return min(w[0] for w in words.values()) / env.v_max_mps


# --- the discrete model ------------------------------------------------------------------------


def _turn_counts(env: Envelope, w_top: float, angle: float, dt: float) -> tuple[int, int]:
    """(ramp steps, plateau steps) of a turn by ``angle`` with plateau limit ``w_top`` rad/s."""
    tam = RAMP_FRACTION * env.turn_accel_max_rps2
    a = abs(angle) + 0.05  # room for the Newton iteration to change the angle
    n_r = max(1, min(math.ceil(w_top / (tam * dt)), math.ceil(math.sqrt(a / (tam * dt * dt)))))
    n_p = max(0, math.ceil(a / (w_top * dt) - n_r))
    return n_r, n_p


def _turn_profile(angle: float, n_r: int, n_p: int, dt: float) -> FloatArray:
    """Turn rates at the 2 n_r + n_p + 1 samples of a trapezoid turning by ``angle`` exactly
    (trapezoid rule), rad/s; first and last 0."""
    n = 2 * n_r + n_p
    j = np.arange(n + 1, dtype=float)
    shape = np.minimum(np.minimum(j / n_r, 1.0), (n - j) / n_r)
    return angle / (dt * (n_r + n_p)) * shape


def _ramp(v0: float, v1: float, n: int) -> FloatArray:
    """Speeds at the n + 1 samples of a linear ramp from v0 to v1, m/s."""
    if n == 0:
        return np.array([v1])
    return v0 + (v1 - v0) * np.arange(n + 1, dtype=float) / n


def _integrate(
    p0: tuple[float, float, float],
    v: FloatArray,
    w: FloatArray,
    dt: float,
    wind: tuple[float, float],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(north, east, heading) of every sample: trapezoid integrals of the samples."""
    h = p0[2] + np.concatenate(([0.0], np.cumsum(0.5 * dt * (w[1:] + w[:-1]))))
    vn = v * np.cos(h) + wind[0]
    ve = v * np.sin(h) + wind[1]
    n = p0[0] + np.concatenate(([0.0], np.cumsum(0.5 * dt * (vn[1:] + vn[:-1]))))
    e = p0[1] + np.concatenate(([0.0], np.cumsum(0.5 * dt * (ve[1:] + ve[:-1]))))
    return n, e, h


@dataclass(frozen=True)
class _Layout:
    """Sample counts of one vehicle's join (all integers but the angles and V_s)."""

    n0: int  # initial straight (speed ramp + extension), steps
    n_a: int  # the speed ramp inside it, steps
    t1: tuple[int, int]  # turn 1 (ramp, plateau)
    n_s: int  # middle straight, steps
    m: int  # its speed ramps, steps each
    t2: tuple[int, int]  # turn 2 (ramp, plateau)
    n3: int  # final straight on psi: the speed ramp from the join speed to v_f, steps
    s_turn: FloatArray  # turn rates of the manoeuvre before the extension (empty: none), rad/s
    loops: int
    sign1: float
    vj: float  # the join speed (turns and straights), m/s
    overlap: bool = False  # the speed ramps run through the turns (n0: extension only; n3: tail)


def _samples(
    lay: _Layout, v0: float, vf: float, ang1: float, ang2: float, vs: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Speed and turn-rate samples of a join (speed ramp, manoeuvre, extension, turn 1,
    middle straight, turn 2, final ramp; n0 + manoeuvre + turns + n_s + n3 steps, + 1)."""
    vj = lay.vj
    if lay.overlap:
        return _samples_overlapped(lay, v0, vf, ang1, ang2, vs, dt)
    v_parts = [_ramp(v0, vj, lay.n_a), np.full(lay.n0 - lay.n_a + lay.s_turn.size, vj)]
    w_parts = [np.zeros(lay.n_a + 1), lay.s_turn, np.zeros(lay.n0 - lay.n_a)]
    w1 = _turn_profile(ang1 + lay.sign1 * 2 * math.pi * lay.loops, *lay.t1, dt)
    w_parts.append(w1[1:])
    v_parts.append(np.full(w1.size - 1, vj))
    j = np.arange(1, lay.n_s + 1, dtype=float)
    frac = np.minimum(np.minimum(j / lay.m, 1.0), (lay.n_s - j) / lay.m)
    v_parts.append(vj + (vs - vj) * frac)
    w_parts.append(np.zeros(lay.n_s))
    w2 = _turn_profile(ang2, *lay.t2, dt)
    w_parts.append(w2[1:])
    v_parts.append(np.full(w2.size - 1, vj))
    v_parts.append(_ramp(vj, vf, lay.n3)[1:])
    w_parts.append(np.zeros(lay.n3))
    return np.concatenate(v_parts), np.concatenate(w_parts)


def _samples_overlapped(
    lay: _Layout, v0: float, vf: float, ang1: float, ang2: float, vs: float, dt: float
) -> tuple[FloatArray, FloatArray]:
    """The join with its speed ramps through the turns: turn rates as laid out (extension,
    manoeuvre, turn 1, middle straight, turn 2, tail of ``n3`` less turn 2's steps), speeds
    ``vj`` but for the ramp from ``v0`` over the first ``n_a`` steps, the middle straight's
    ``V_s`` bump and the ramp to ``vf`` over the last ``n3`` steps (never overlapping: checked
    when the option is chosen)."""
    vj = lay.vj
    w1 = _turn_profile(ang1 + lay.sign1 * 2 * math.pi * lay.loops, *lay.t1, dt)
    w2 = _turn_profile(ang2, *lay.t2, dt)
    n_tail = max(0, lay.n3 - (w2.size - 1))
    w = np.concatenate(
        (np.zeros(lay.n0 + 1), lay.s_turn, w1[1:], np.zeros(lay.n_s), w2[1:], np.zeros(n_tail))
    )
    n = w.size - 1
    k = np.arange(n + 1, dtype=float)
    v = np.full(n + 1, vj)
    if lay.n_a:
        v += (v0 - vj) * np.maximum(0.0, 1.0 - k / lay.n_a)
    if lay.n3:
        v += (vf - vj) * np.maximum(0.0, 1.0 - (n - k) / lay.n3)
    s0 = lay.n0 + lay.s_turn.size + w1.size - 1
    j = np.arange(1, lay.n_s + 1, dtype=float)
    v[s0 + 1 : s0 + lay.n_s + 1] += (vs - vj) * np.minimum(
        np.minimum(j / lay.m, 1.0), (lay.n_s - j) / lay.m
    )
    return v, w


def _join_speeds(vf: float, lo: float, hi: float) -> list[float]:
    """Join speeds tried: the formation's, then across the band (fastest first)."""
    out = [vf] + [float(x) for x in np.linspace(hi, lo, 5)]
    return [v for i, v in enumerate(out) if all(abs(v - u) > 0.05 for u in out[:i])]


@dataclass(frozen=True)
class _Option:
    """One combination of the search (join speed, extension, S-turn, width, loiters, word)."""

    vj: float
    ext_s: float
    pre: tuple[str, float]
    s_turn: FloatArray
    n_a: int
    n0: int
    n3: int
    t1: tuple[int, int]
    t2: tuple[int, int]
    loops: int
    word: str
    a1: float
    a2: float
    length: float
    overlap: bool = False

    @property
    def n_fixed(self) -> int:
        """Steps outside the middle straight."""
        t2 = 2 * self.t2[0] + self.t2[1]
        n = self.n0 + self.s_turn.size + 2 * self.t1[0] + self.t1[1] + t2
        return n + (max(0, self.n3 - t2) if self.overlap else self.n3)

    @property
    def n_before(self) -> int:
        """Steps before the middle straight."""
        return self.n0 + self.s_turn.size + 2 * self.t1[0] + self.t1[1]


def _manoeuvre(env: Envelope, w_top: float, pre: tuple[str, float], dt: float) -> FloatArray:
    """Turn rates (after the first sample) of a manoeuvre of :data:`PRE_MANOEUVRES`, rad/s."""
    kind, deg = pre
    d = math.radians(deg)
    if kind == "none" or d == 0:
        return np.zeros(0)
    turns = (d,) if kind == "turn" else (d, -2 * d, d)
    parts = [_turn_profile(a, *_turn_counts(env, w_top, a, dt), dt)[1:] for a in turns]
    return np.concatenate(parts)


def _options(
    env: Envelope,
    start: JoinState,
    goal: tuple[float, float, float],
    vf: float,
    dt: float,
    shift: tuple[float, float],
) -> list[_Option]:
    """Every combination of the search, in the order tried; ``shift`` (m) moves the goal
    (the wind's drift over the join)."""
    lo, hi = straight_band(env)
    lo, hi = lo + BAND_GUARD * (hi - lo), hi - BAND_GUARD * (hi - lo)
    acc = ACCEL_FRACTION * env.accel_max_mps2 * dt
    out: list[_Option] = []
    for vj in _join_speeds(vf, lo, hi):
        w_top = TURN_FRACTION * float(env.turn_rate_max(vj))
        if w_top <= 0:
            continue
        rho = vj / w_top
        n_a = math.ceil(abs(vj - start.airspeed_mps) / acc)
        n3 = math.ceil(abs(vj - vf) / acc)
        d3 = dt * n3 * 0.5 * (vj + vf)
        g_air = (
            goal[0] - shift[0] - d3 * math.cos(goal[2]),
            goal[1] - shift[1] - d3 * math.sin(goal[2]),
            goal[2],
        )
        for pre in PRE_MANOEUVRES:
            st = _manoeuvre(env, w_top, pre, dt)
            for ext in EXTENSIONS_S if pre[0] != "s" else (0.0,):
                n0 = n_a + round(ext / dt)
                v0 = np.concatenate(
                    (_ramp(start.airspeed_mps, vj, n_a), np.full(n0 - n_a + st.size, vj))
                )
                w0 = np.concatenate((np.zeros(n_a + 1), st, np.zeros(n0 - n_a)))
                pn, pe, ph = _integrate(
                    (start.north_m, start.east_m, start.heading_rad), v0, w0, dt, (0.0, 0.0)
                )
                p1 = (float(pn[-1]), float(pe[-1]), float(ph[-1]))
                for wide in WIDTHS:
                    words = dubins(p1, g_air, rho / wide)
                    for word, (_, a1, length, a2) in words.items():
                        if word[1] != "S":
                            continue
                        sign1 = 1.0 if word[0] == "L" else -1.0
                        t2 = _turn_counts(env, w_top * wide, a2, dt)
                        for loops in range(LOITER_MAX + 1):
                            a_l = a1 + sign1 * 2 * math.pi * loops
                            t1 = _turn_counts(env, w_top * wide, a_l, dt)
                            out.append(
                                _Option(
                                    vj,
                                    ext,
                                    pre,
                                    st,
                                    n_a,
                                    n0,
                                    n3,
                                    t1,
                                    t2,
                                    loops,
                                    word,
                                    a1,
                                    a2,
                                    length,
                                )
                            )
    if OVERLAP_RAMPS:
        out += _overlapped_options(env, start, goal, vf, dt, shift, lo, hi, acc)
    return out


def _overlapped_options(
    env: Envelope,
    start: JoinState,
    goal: tuple[float, float, float],
    vf: float,
    dt: float,
    shift: tuple[float, float],
    lo: float,
    hi: float,
    acc: float,
) -> list[_Option]:
    """The options whose speed ramps run through the turns (no straight spent on them): the
    turn-rate plateau is then the limit over every speed between the initial, join and entry
    speeds."""
    out: list[_Option] = []
    for vj in _join_speeds(vf, lo, hi):
        speeds = np.linspace(min(start.airspeed_mps, vj, vf), max(start.airspeed_mps, vj, vf), 9)
        w_top = TURN_FRACTION * float(np.min(env.turn_rate_max(speeds)))
        if w_top <= 0:
            continue
        rho = vj / w_top
        n_a = math.ceil(abs(vj - start.airspeed_mps) / acc)
        n3 = math.ceil(abs(vj - vf) / acc)
        g_air = (goal[0] - shift[0], goal[1] - shift[1], goal[2])
        for pre in PRE_MANOEUVRES:
            st = _manoeuvre(env, w_top, pre, dt)
            for ext in EXTENSIONS_S if pre[0] != "s" else (0.0,):
                n0 = round(ext / dt)
                k = np.arange(n0 + st.size + 1, dtype=float)
                v0 = vj + (start.airspeed_mps - vj) * np.maximum(0.0, 1.0 - k / max(n_a, 1))
                w0 = np.concatenate((np.zeros(n0 + 1), st))
                pn, pe, ph = _integrate(
                    (start.north_m, start.east_m, start.heading_rad), v0, w0, dt, (0.0, 0.0)
                )
                p1 = (float(pn[-1]), float(pe[-1]), float(ph[-1]))
                for wide in WIDTHS:
                    for word, (_, a1, length, a2) in dubins(p1, g_air, rho / wide).items():
                        if word[1] != "S":
                            continue
                        sign1 = 1.0 if word[0] == "L" else -1.0
                        t2 = _turn_counts(env, w_top * wide, a2, dt)
                        for loops in range(LOITER_MAX + 1):
                            a_l = a1 + sign1 * 2 * math.pi * loops
                            t1 = _turn_counts(env, w_top * wide, a_l, dt)
                            out.append(
                                _Option(
                                    vj,
                                    ext,
                                    pre,
                                    st,
                                    n_a,
                                    n0,
                                    n3,
                                    t1,
                                    t2,
                                    loops,
                                    word,
                                    a1,
                                    a2,
                                    length,
                                    overlap=True,
                                )
                            )
    return out


class _Search:
    """One vehicle's search, its options computed once (per wind drift)."""

    def __init__(
        self,
        env: Envelope,
        start: JoinState,
        goal: tuple[float, float, float],
        vf: float,
        dt: float,
        wind: tuple[float, float],
    ) -> None:
        self.env, self.start, self.goal, self.vf, self.dt, self.wind = (
            env,
            start,
            goal,
            vf,
            dt,
            wind,
        )
        lo, hi = straight_band(env)
        self.lo, self.hi = lo + BAND_GUARD * (hi - lo), hi - BAND_GUARD * (hi - lo)
        self.acc = ACCEL_FRACTION * env.accel_max_mps2 * dt
        self._cache: dict[int, tuple[list[_Option], dict[str, FloatArray]]] = {}

    def _table(self, n_join: int) -> tuple[list[_Option], dict[str, FloatArray]]:
        key = n_join if self.wind != (0.0, 0.0) else -1
        if key not in self._cache:
            t = n_join * self.dt
            shift = (self.wind[0] * t, self.wind[1] * t)
            opts = _options(self.env, self.start, self.goal, self.vf, self.dt, shift)
            cols = {
                "n_fixed": np.array([o.n_fixed for o in opts], dtype=float),
                "length": np.array([o.length for o in opts]),
                "vj": np.array([o.vj for o in opts]),
                "overlap": np.array([o.overlap for o in opts]),
                "n_before": np.array([o.n_before for o in opts], dtype=float),
                "n_a": np.array([o.n_a for o in opts], dtype=float),
                "n3": np.array([o.n3 for o in opts], dtype=float),
                # distance the overlapped ramps add to flying at vj all along, m
                "ramp_gain": np.array(
                    [
                        0.5
                        * self.dt
                        * (o.n_a * (self.start.airspeed_mps - o.vj) + o.n3 * (self.vf - o.vj))
                        if o.overlap
                        else 0.0
                        for o in opts
                    ]
                ),
            }
            self._cache[key] = (opts, cols)
        return self._cache[key]

    def solve(
        self, n_join: int, alternative: int = 0
    ) -> tuple[FloatArray, FloatArray, dict[str, float | int | str]] | None:
        """Speed and turn-rate samples (n_join + 1) to the goal, or None; ``alternative`` k > 0
        starts the tries k / (ALTERNATIVES + 1) of the way down the feasible options (another
        path to the same goal at the same time, for the separation)."""
        opts, c = self._table(n_join)
        if not opts:
            return None
        n_s = n_join - c["n_fixed"]
        # the straight's length with ramps of m steps: dt (V_s (n_s - m) + vj m), so
        # V_s - vj = E / (n_s - m) with E the excess; the ramps need |V_s - vj| <= 0.9 acc m:
        # m (n_s - m) >= |E| / (0.9 acc)
        excess = (c["length"] - c["ramp_gain"]) / self.dt - c["vj"] * n_s
        disc = n_s * n_s - 4.0 * np.abs(excess) / (0.9 * self.acc)
        with np.errstate(invalid="ignore", divide="ignore"):
            m = np.maximum(1.0, np.ceil(0.5 * (n_s - np.sqrt(np.maximum(disc, 0.0)))))
            v_s = c["vj"] + excess / (n_s - m)
            ok = (
                (n_s >= 4)
                & (disc >= 0)
                & (2 * m + 1 <= n_s)
                & (v_s >= self.lo)
                & (v_s <= self.hi)
                & (np.abs(v_s - c["vj"]) / m <= 0.95 * self.acc)
                # overlapped ramps: before and after the middle straight, and apart
                & (~c["overlap"] | (c["n_a"] <= c["n_before"]))
                & (~c["overlap"] | (c["n3"] <= n_join - c["n_before"] - n_s))
            )
        feasible = np.flatnonzero(ok)
        if alternative:
            first = alternative * feasible.size // (ALTERNATIVES + 1)
            feasible = feasible[first:]
        for k in feasible[:NEWTON_TRIES]:
            o = opts[int(k)]
            sign1 = 1.0 if o.word[0] == "L" else -1.0
            lay = _Layout(
                o.n0,
                o.n_a,
                o.t1,
                int(n_s[k]),
                int(m[k]),
                o.t2,
                o.n3,
                o.s_turn,
                o.loops,
                sign1,
                o.vj,
                o.overlap,
            )
            got = _newton(
                self.env,
                self.start,
                self.goal,
                lay,
                self.vf,
                o.a1,
                o.a2,
                float(v_s[k]),
                self.dt,
                self.wind,
                self.lo,
                self.hi,
            )
            if got is not None:
                v, w, info = got
                info.update(
                    word=o.word,
                    loops=o.loops,
                    extension_s=o.ext_s,
                    manoeuvre=f"{o.pre[0]} {o.pre[1]:g}",
                    join_speed_mps=o.vj,
                )
                return v, w, info
        return None


def earliest_join_steps(
    env: Envelope, start: JoinState, goal: tuple[float, float, float], vf: float, dt: float
) -> int:
    """A lower guess of the fewest join steps (no extension, no loiter, the straight at the top
    of the band, no speed ramps): where the ``asap`` search starts.

    Args:
        env: the envelope; start: initial state; goal: (north, east, heading) of the run-in
        start, m, m, rad; vf: the formation's speed, m/s; dt: sample period, s.
    """
    _, hi = straight_band(env)
    acc = ACCEL_FRACTION * env.accel_max_mps2 * dt
    n_a = math.ceil(abs(vf - start.airspeed_mps) / acc)
    w_top = TURN_FRACTION * float(env.turn_rate_max(vf))
    d0 = dt * n_a * 0.5 * (vf + start.airspeed_mps)
    p1 = (
        start.north_m + d0 * math.cos(start.heading_rad),
        start.east_m + d0 * math.sin(start.heading_rad),
        start.heading_rad,
    )
    best = math.inf
    for word, (_, a1, length, a2) in dubins(p1, goal, vf / w_top).items():
        if word[1] != "S":
            continue
        t1, t2 = _turn_counts(env, w_top, a1, dt), _turn_counts(env, w_top, a2, dt)
        n = n_a + 2 * t1[0] + t1[1] + 2 * t2[0] + t2[1] + math.ceil(length / (hi * dt))
        best = min(best, n)
    return int(best)


def _newton(
    env: Envelope,
    start: JoinState,
    goal: tuple[float, float, float],
    lay: _Layout,
    vf: float,
    a1: float,
    a2: float,
    v_s: float,
    dt: float,
    wind: tuple[float, float],
    lo: float,
    hi: float,
) -> tuple[FloatArray, FloatArray, dict[str, float | int | str]] | None:
    """Newton on (turn-1 angle, V_s) so that the discrete join ends at ``goal``; None when it
    does not converge or a sample leaves the envelope."""
    p0 = (start.north_m, start.east_m, start.heading_rad)
    total = a1 + a2  # turn 2 takes what turn 1 does not: the final heading is psi exactly

    def end(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        v, w = _samples(lay, start.airspeed_mps, vf, x[0], total - x[0], x[1], dt)
        n, e, _ = _integrate(p0, v, w, dt, wind)
        return np.array([n[-1] - goal[0], e[-1] - goal[1]]), v, w

    x = np.array([a1, v_s])
    for _ in range(12):
        r, v, w = end(x)
        if float(np.hypot(*r)) < NEWTON_TOL_M:
            break
        jac = np.empty((2, 2))
        for k, eps in enumerate((1e-6, 1e-4)):
            xe = x.copy()
            xe[k] += eps
            jac[:, k] = (end(xe)[0] - r) / eps
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            return None
        x = x + step
        if not lo <= x[1] <= hi:
            return None
    else:
        return None
    r, v, w = end(x)
    if float(np.hypot(*r)) >= NEWTON_TOL_M:
        return None
    t = np.arange(v.size) * dt
    if not admissibility_3d(env, t, v, w, np.zeros_like(v)).all_ok:
        return None
    return v, w, {"straight_speed_mps": float(x[1])}


# --- separation over the continuous tracks -------------------------------------------------------


def segment_min_distance(tracks: Sequence[Track]) -> tuple[float, tuple[int, int]]:
    """Lower bound of the closest approach of any two tracks over continuous time, m, and the
    pair.

    Per interval: the exact minimum distance of the linearly interpolated relative position,
    less each vehicle's largest deviation from its chord.  A motion whose acceleration stays
    below ``A`` leaves its chord by at most ``A dt^2 / 8``; with speed and turn rate linear in
    the interval (this module's samples), ``A <= |dV|/dt + max(V) max(|omega|)`` (longitudinal
    plus lateral), which is 0 on a straight at constant speed (the run-in: exact).

    Args:
        tracks: tracks on one time grid.
    """
    best, pair = math.inf, (-1, -1)
    if len(tracks) < 2:
        return best, pair
    t = tracks[0].t_s
    dt = np.diff(t)
    pos = [np.stack([tr.north_m, tr.east_m, tr.up_m], 1) for tr in tracks]
    dev = []
    for tr in tracks:
        v, w = tr.airspeed_mps, np.abs(tr.turn_rate_rps)
        acc = np.abs(np.diff(v)) / dt + np.maximum(v[1:], v[:-1]) * np.maximum(w[1:], w[:-1])
        dev.append(acc * dt**2 / 8.0)
    for i in range(len(tracks) - 1):
        for j in range(i + 1, len(tracks)):
            rel = pos[j] - pos[i]
            r0, d = rel[:-1], np.diff(rel, axis=0)
            dd = np.einsum("ij,ij->i", d, d)
            with np.errstate(divide="ignore", invalid="ignore"):
                tau = np.where(dd > 0, -np.einsum("ij,ij->i", r0, d) / dd, 0.0)
            tau = np.clip(tau, 0.0, 1.0)
            closest = np.linalg.norm(r0 + tau[:, None] * d, axis=1)
            low = closest - dev[i] - dev[j]
            k = int(np.argmin(low))
            if low[k] < best:
                best, pair = float(low[k]), (i, j)
    return best, pair


# --- the team ------------------------------------------------------------------------------------


def run_in_s(envelopes: Sequence[Envelope], climb_m: float, dt: float) -> float:
    """Length of the run-in, s: the altitude change ``climb_m`` (m) by the vertical channel's
    profile, settled to 1 cm and 1 cm/s, plus 2 s, rounded up to the grid.

    Args:
        envelopes: the team's envelopes; climb_m: largest layer offset, m; dt: sample period, s.
    """
    if climb_m <= 0:
        return math.ceil(2.0 / dt) * dt
    c_max, a_max = vertical_limits(envelopes)
    t = np.arange(0.0, 600.0, dt)
    z, c = altitude_profile(t, np.zeros_like(t), climb_m, c_max, a_max)
    settled = (np.abs(z) < 0.01) & (np.abs(c) < 0.01)
    k = int(np.argmax(settled)) if settled.any() else t.size - 1
    return math.ceil((t[k] + 2.0) / dt) * dt


def team_run_in_s(envelopes: Sequence[Envelope], separation_m: float, dt: float) -> float:
    """The run-in :func:`plan_assembly` uses for this team, s (the largest layer offset is
    ``(n - 1) / 2`` layers).

    Args:
        envelopes: the team's envelopes; separation_m: the separation, m; dt: sample period, s.
    """
    n = len(envelopes)
    return run_in_s(envelopes, 0.5 * (n - 1) * 1.05 * separation_m if n > 1 else 0.0, dt)


def _layers(starts: Sequence[JoinState], up_f: float, sep: float) -> list[float]:
    """Each vehicle's join altitude: layers ``sep`` apart, centred on ``up_f``, in the order of
    the initial altitudes (ties by index)."""
    n = len(starts)
    order = sorted(range(n), key=lambda i: (starts[i].up_m, i))
    out = [0.0] * n
    for rank, i in enumerate(order):
        out[i] = up_f + (rank - 0.5 * (n - 1)) * sep
    return out


def plan_assembly(
    envelopes: Sequence[Envelope],
    starts: Sequence[JoinState],
    entries: Sequence[JoinState],
    dt_s: float,
    separation_m: float,
    at_s: float | None = None,
    wind: tuple[float, float] = (0.0, 0.0),
    t_max_s: float = 3600.0,
) -> Assembly:
    """The assembly from ``starts`` to ``entries`` (common heading and speed) at one time T.

    Args:
        envelopes: per vehicle.
        starts: initial states (flying straight).
        entries: entry states at T: positions (m), the common heading (rad) and speed (m/s),
            and the formation altitude (m).
        dt_s: sample period, s.
        separation_m: the smallest distance any two vehicles may come to, m.
        at_s: T asked for, s (None: as soon as possible).
        wind: steady wind (north, east), m/s.
        t_max_s: latest T searched for ``asap``, s.

    Raises:
        AssemblyError: naming the vehicle or the request that cannot be met.
    """
    n = len(starts)
    psi, vf = entries[0].heading_rad, entries[0].airspeed_mps
    up_f = float(np.mean([e.up_m for e in entries]))
    sep_v = 1.05 * separation_m
    layers = _layers(starts, up_f, sep_v) if n > 1 else [up_f]
    climb = max(abs(z - up_f) for z in layers)
    t_run = run_in_s(envelopes, climb, dt_s)
    n_run = round(t_run / dt_s)
    goals = [
        (
            e.north_m - (vf * math.cos(psi) + wind[0]) * t_run,
            e.east_m - (vf * math.sin(psi) + wind[1]) * t_run,
            psi,
        )
        for e in entries
    ]
    searches = [
        _Search(env, s, g, vf, dt_s, wind)
        for env, s, g in zip(envelopes, starts, goals, strict=True)
    ]
    lbs = [lower_bound_s(env, s, e) for env, s, e in zip(envelopes, starts, entries, strict=True)]
    lb = max(lbs)
    if at_s is not None:
        n_total = round(at_s / dt_s)
        if abs(n_total * dt_s - at_s) > 1e-9 * max(1.0, at_s):
            raise AssemblyError(f"at_s: {at_s:g} s is not a multiple of dt_s {dt_s:g} s")
        candidates = [n_total]
    else:
        # each vehicle's earliest join on its own (scanned up from a lower guess), then the team
        step = max(1, round(1.0 / dt_s))
        n_max = round(t_max_s / dt_s) - n_run
        first = 1
        for env, s, g, srch in zip(envelopes, starts, goals, searches, strict=True):
            k = max(first, earliest_join_steps(env, s, g, vf, dt_s))
            while k <= n_max and srch.solve(k) is None:
                k += step
            first = max(first, k)
        first = max(math.ceil(lb / dt_s), n_run + first)
        candidates = list(range(first, n_run + n_max + 1, step))[:ASAP_TRIES]
    last_fail = ""
    for n_total in candidates:
        n_join = n_total - n_run
        if n_join < 1:
            last_fail = f"T = {n_total * dt_s:g} s leaves no time before the {t_run:g} s run-in"
            continue
        sols = []
        for i in range(n):
            got = searches[i].solve(n_join)
            if got is None:
                last_fail = f"vehicle {i}: no feasible join found for T = {n_total * dt_s:g} s"
                break
            sols.append(got)
        if len(sols) < n:
            continue
        tracks = _tracks(envelopes, starts, sols, layers, up_f, n_join, n_run, vf, dt_s, wind)
        if tracks is None:
            last_fail = "no altitude profile inside every member's vertical limits"
            continue
        dmin, pair = segment_min_distance(tracks)
        alt = 0
        while dmin < separation_m - SEPARATION_TOL_M and alt < 2 * ALTERNATIVES:
            # another path for one of the two (alternately), same T
            alt += 1
            i = pair[alt % 2]
            got = searches[i].solve(n_join, 1 + (alt - 1) // 2)
            if got is None:
                continue
            trial = list(sols)
            trial[i] = got
            t2 = _tracks(envelopes, starts, trial, layers, up_f, n_join, n_run, vf, dt_s, wind)
            if t2 is None:
                continue
            d2, p2 = segment_min_distance(t2)
            if d2 > dmin:
                sols, tracks, dmin, pair = trial, t2, d2, p2
        if dmin < separation_m - SEPARATION_TOL_M:
            last_fail = (
                f"vehicles {pair[0]} and {pair[1]} come within {dmin:.1f} m "
                f"(separation {separation_m:g} m) for T = {n_total * dt_s:g} s"
            )
            continue
        return Assembly(
            t_end_s=n_total * dt_s,
            tracks=tracks,
            lower_bound_s=lb,
            run_in_s=t_run,
            layers_up_m=layers,
            loiters=[int(s[2]["loops"]) for s in sols],
            extension_s=[float(s[2]["extension_s"]) for s in sols],
            straight_speed_mps=[float(s[2]["straight_speed_mps"]) for s in sols],
            min_separation_m=dmin,
            closest_pair=pair,
            words=[str(s[2]["word"]) for s in sols],
            lower_bound_vmax_s=max(
                lower_bound_vmax_s(env, s, e)
                for env, s, e in zip(envelopes, starts, entries, strict=True)
            ),
        )
    if at_s is not None:
        raise AssemblyError(
            f"at_s: no assembly at {at_s:g} s ({last_fail}; lower bound {lb:.1f} s: the "
            "slowest vehicle's shortest path at v_max, plus the run-in)"
        )
    raise AssemblyError(f"no assembly before {t_max_s:g} s: {last_fail}")


def _tracks(
    envelopes: Sequence[Envelope],
    starts: Sequence[JoinState],
    sols: Sequence[tuple[FloatArray, FloatArray, dict[str, float | int | str]]],
    layers: Sequence[float],
    up_f: float,
    n_join: int,
    n_run: int,
    vf: float,
    dt: float,
    wind: tuple[float, float],
) -> list[Track] | None:
    """Join + run-in tracks with the vertical channel, each re-checked in 3-D."""
    n_total = n_join + n_run
    t = np.arange(n_total + 1) * dt
    c_max, a_max = vertical_limits(envelopes)
    out = []
    for i, (v_j, w_j, _) in enumerate(sols):
        v = np.concatenate((v_j, np.full(n_run, vf)))
        w = np.concatenate((w_j, np.zeros(n_run)))
        s = starts[i]
        north, east, h = _integrate((s.north_m, s.east_m, s.heading_rad), v, w, dt, wind)
        tgt = np.where(np.arange(n_total + 1) < n_join, layers[i], up_f)
        z, c = altitude_profile(t, tgt, s.up_m, c_max, a_max)
        if not admissibility_3d(envelopes[i], t, v, w, c).all_ok:
            return None
        hw = wrap_pi(h)
        out.append(Track(t, north, east, z, hw, v, w))
    return out
