"""Independent re-check of a plan: every sample against its envelope, and the plan's own kinematics.

This is deliberately a second code path, not a call into
:func:`planner.core.envelope.admissibility`:
each constraint is written out on its own, from the physics, in the form a reviewer would check
by hand (bank angle of a coordinated level turn, turn radius in metres, load factor
``n = 1/cos(bank)``), so that a bug in either implementation shows up as a disagreement
(``tests/test_verify.py`` cross-checks both on random samples).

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

Kinematic consistency (the plan must describe a motion that its own speeds and turn rates
produce). Any motion whose turn rate changes no faster than ``turn_accel_max`` and whose velocity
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

Mission constraints, when the plan carries what they need: ``los`` (angle between
radar->vehicle and radar->phantom <= :data:`LOS_TOL_RAD`) and ``between`` (the vehicle strictly
between its radar and the phantom) for radar deception; ``slot_distance`` (distances to three
anchor members equal to the slot geometry within :data:`SLOT_TOL_M`) for a rigid formation;
``corridor`` (distance to the vehicle's own polyline within the path-dependent half width) and
``spacing`` (each bounded neighbour distance inside its band) for a constraint corridor, at the
path parameter the plan records for each sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mission.errors import InputError, Problem
from mission.verify.tracks import line_of_sight
from mission.verify.tracks import shared_samples as _common  # the rows' name for it
from planner.core.envelope import Envelope
from planner.core.plan import TRACK_ARRAYS, Plan, Track

FloatArray = NDArray[np.float64]
#: Wind (north, east), m/s: constants, or per-sample arrays for a time/altitude-varying field.
WindNE = tuple[float | FloatArray, float | FloatArray]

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

#: Consistency checks in report order, with the unit of their residuals.
CONSISTENCY_UNITS: dict[str, str] = {"period": "s", "heading": "rad", "position": "m"}

#: Mission-constraint checks, with the unit of their residuals.
MISSION_UNITS: dict[str, str] = {
    "los": "rad",
    "between": "1",
    "slot_distance": "m",
    "slot_spacing": "m",
    "corridor": "m",
    "spacing": "m",
}

#: Default relative tolerance on envelope margins (float rounding only).
REL_TOL = 1e-9

#: Line-of-sight tolerance: angle between radar->vehicle and radar->phantom (0.3 mm at 30 km).
LOS_TOL_RAD = 1e-8

#: Rigid-formation tolerance on every checked distance (plus 1e-12 of the coordinates), m.
SLOT_TOL_M = 1e-6


@dataclass(frozen=True)
class Worst:
    """The worst sample of one check on one track.

    Attributes:
        name: constraint or consistency check name.
        margin: signed margin at the worst sample (>= -tol is fine), in ``unit``; for a
            consistency check, ``tol - residual``.
        unit: unit of ``margin``.
        t_s: time of the worst sample, s (for rates: the later sample of the pair).
        tol: tolerance of this check, in ``unit``.
        count: samples (or steps) that fail the check.
        residual: for consistency checks, the residual at the worst step, ``tol - margin``
            (``nan`` for envelope checks).
        first_t_s: time of the first failing sample (``nan`` when none fails).
        not_applied: why a required check could not be applied ('' when it was); such a check
            is not ok: a plan is compliant only when every check that applies to it ran.
    """

    name: str
    margin: float
    unit: str
    t_s: float
    tol: float
    count: int
    residual: float = math.nan
    first_t_s: float = math.nan
    not_applied: str = ""

    @classmethod
    def skipped(cls, name: str, why: str) -> Worst:
        """A required check that could not be applied, and why (never ok)."""
        return cls(
            name, math.nan, MISSION_UNITS.get(name, ""), math.nan, math.nan, 0, not_applied=why
        )

    @property
    def ok(self) -> bool:
        """True when the check was applied and no sample fails it."""
        return self.count == 0 and not self.not_applied

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (infinite margins become ``null``)."""
        if self.not_applied:
            return {"applied": False, "not_applied": self.not_applied, "ok": False}
        d: dict[str, Any] = {
            "margin": _finite_or_none(self.margin),
            "unit": self.unit,
            "t_s": self.t_s,
            "tol": self.tol,
            "violations": self.count,
            "first_violation_t_s": None if math.isnan(self.first_t_s) else self.first_t_s,
            "ok": self.ok,
        }
        if not math.isnan(self.residual):
            d["residual"] = self.residual
        return d


@dataclass(frozen=True)
class TrackVerdict:
    """Verdict of one vehicle (or of the phantom).

    Attributes:
        id: vehicle id (``phantom`` for the phantom).
        kind: ``vehicle`` or ``phantom``.
        samples: number of samples.
        envelope: worst margin of each envelope constraint, in :data:`UNITS` order.
        consistency: worst residual of each consistency check.
        bad_samples: samples violating at least one envelope constraint.
        mission: worst residual of each mission constraint that applies (line of sight for
            radar deception, slot distances for a rigid formation); empty otherwise.
    """

    id: str
    kind: str
    samples: int
    envelope: list[Worst]
    consistency: list[Worst]
    bad_samples: int
    mission: list[Worst] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when every envelope constraint, consistency and mission check holds."""
        return all(w.ok for w in [*self.envelope, *self.consistency, *self.mission])


@dataclass(frozen=True)
class Verdict:
    """Verdict of a whole plan.

    Attributes:
        source: the plan file as given.
        mission: mission name.
        tracks: one verdict per vehicle, then the phantom when present.
        rel_tol: relative tolerance used on envelope margins.
    """

    source: str
    mission: str
    tracks: list[TrackVerdict] = field(default_factory=list)
    rel_tol: float = REL_TOL

    @property
    def ok(self) -> bool:
        """True when every track is compliant."""
        return all(t.ok for t in self.tracks)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready report (``skyform verify --json``)."""
        return {
            "plan": self.source,
            "mission": self.mission,
            "compliant": self.ok,
            "rel_tol": self.rel_tol,
            "tracks": [
                {
                    "id": t.id,
                    "kind": t.kind,
                    "samples": t.samples,
                    "compliant": t.ok,
                    "bad_samples": t.bad_samples,
                    "envelope": {w.name: w.to_dict() for w in t.envelope},
                    "consistency": {w.name: w.to_dict() for w in t.consistency},
                    "mission": {w.name: w.to_dict() for w in t.mission},
                }
                for t in self.tracks
            ],
        }

    def table(self) -> str:
        """Human-readable table: one row per track and check, the worst margin and its time."""
        rows = [("track", "check", "worst", "unit", "at t [s]", "tol", "fails", "first [s]", "")]
        for t in self.tracks:
            for w in [*t.envelope, *t.consistency, *t.mission]:
                if w.not_applied:
                    rows.append(
                        (t.id, w.name, f"not applied: {w.not_applied}", *[""] * 5, "NOT APPLIED")
                    )
                    continue
                if not math.isnan(w.residual):  # consistency: the residual, against its tol
                    worst = f"residual {w.residual:.3g}"
                elif math.isinf(w.margin):
                    worst = "margin inf"
                else:
                    worst = f"margin {w.margin:+.6g}"
                rows.append(
                    (
                        t.id,
                        w.name,
                        worst,
                        w.unit,
                        f"{w.t_s:.2f}",
                        f"{w.tol:.2g}",
                        str(w.count),
                        "" if math.isnan(w.first_t_s) else f"{w.first_t_s:.2f}",
                        "ok" if w.ok else "VIOLATION",
                    )
                )
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        lines = [
            "  ".join(c.ljust(wd) for c, wd in zip(r, widths, strict=True)).rstrip() for r in rows
        ]
        lines.insert(1, "-" * len(lines[0]))
        n_bad = sum(not t.ok for t in self.tracks)
        skipped = sorted({w.name for t in self.tracks for w in t.mission if w.not_applied})
        if self.ok:
            verdict = (
                f"COMPLIANT: {len(self.tracks)} track(s), every sample inside its envelope, "
                "the plan consistent"
            )
        elif skipped:
            verdict = (
                f"NOT COMPLIANT: {n_bad} of {len(self.tracks)} track(s) fail or could not be "
                f"fully checked (not applied: {', '.join(skipped)})"
            )
        else:
            verdict = f"VIOLATION: {n_bad} of {len(self.tracks)} track(s) fail"
        return "\n".join([f"plan {self.source} (mission {self.mission})", *lines, verdict])


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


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


# --- kinematic consistency --------------------------------------------------------------------


def _wrap(a: FloatArray) -> FloatArray:
    return (a + math.pi) % (2 * math.pi) - math.pi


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
    dh = _wrap(np.diff(h))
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


# --- mission constraints ----------------------------------------------------------------------


def _residual_row(
    name: str,
    t: FloatArray,
    r: FloatArray,
    tol: FloatArray | float,
    strict: bool = False,
    as_margin: bool = False,
) -> Worst:
    """Worst of residuals ``r`` (per sample at times ``t``) against ``tol`` (``as_margin``:
    report it as the margin ``tol - r`` only, like an envelope constraint)."""
    tol_a = np.broadcast_to(np.asarray(tol, dtype=float), r.shape)
    slack = tol_a - r
    fails = slack <= 0 if strict else slack < 0
    i = int(np.argmin(slack))
    first = float(t[int(np.argmax(fails))]) if fails.any() else math.nan
    return Worst(
        name,
        float(slack[i]),
        MISSION_UNITS[name],
        float(t[i]),
        float(tol_a[i]),
        int(np.count_nonzero(fails)),
        residual=math.nan if as_margin else float(r[i]),
        first_t_s=first,
    )


def _radar_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    radars = plan.extras.get("radars")
    why = ""
    if phantom is None:
        why = "the plan has radars but no phantom track"
    elif radars is None:
        why = "the plan has a phantom but no radars block"
    elif not isinstance(radars, list) or len(radars) != len(plan.vehicles):
        why = "the plan's radars block is not one {north_m, east_m, up_m} per vehicle"
    if why:
        return {
            v.id: [Worst.skipped("los", why), Worst.skipped("between", why)] for v in plan.vehicles
        }
    assert phantom is not None and isinstance(radars, list)
    out: dict[str, list[Worst]] = {}
    for v, rd in zip(plan.vehicles, radars, strict=True):
        try:
            radar = (float(rd["north_m"]), float(rd["east_m"]), float(rd["up_m"]))
        except (KeyError, TypeError, ValueError):
            why = "its radar is not {north_m, east_m, up_m}"
            out[v.id] = [Worst.skipped("los", why), Worst.skipped("between", why)]
            continue
        t, ang, lam = line_of_sight(radar, v.track, phantom)
        if t.size == 0:
            why = "no sample time in common with the phantom"
            out[v.id] = [Worst.skipped("los", why), Worst.skipped("between", why)]
            continue
        out[v.id] = [
            _residual_row("los", t, ang, LOS_TOL_RAD),
            # margin min(lam, 1 - lam) > 0: strictly between the radar and the phantom
            _residual_row(
                "between", t, np.maximum(-lam, lam - 1.0), 0.0, strict=True, as_margin=True
            ),
        ]
    return out


def _rigid_slots(plan: Plan) -> dict[str, tuple[float, float]] | None:
    """The slots of a rigid formation ({id: (forward, right)}), None when not one shape."""
    shapes = plan.extras.get("offsets")
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        parsed = [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    if any(p != parsed[0] for p in parsed[1:]):
        return None  # the shape changes: a reconfiguration, not rigid
    ids = [v.id for v in plan.vehicles]
    return parsed[0] if all(i in parsed[0] for i in ids) else None


def _anchors(slots: FloatArray) -> list[int]:
    """Up to three members whose slots span the plane (distances to them fix a rigid body)."""
    a0 = 0
    d = np.hypot(*(slots - slots[a0]).T)
    a1 = int(np.argmax(d))
    if d[a1] == 0:
        return [a0]
    e = slots[a1] - slots[a0]
    area = np.abs(e[0] * (slots[:, 1] - slots[a0, 1]) - e[1] * (slots[:, 0] - slots[a0, 0]))
    a2 = int(np.argmax(area))
    return [a0, a1, a2] if area[a2] > 1e-9 * d[a1] ** 2 else [a0, a1]


def _rigid_rows(plan: Plan, slots: dict[str, tuple[float, float]]) -> dict[str, list[Worst]]:
    """Per vehicle: the largest error of its distances to the anchor members, m.

    Distances to three non-collinear members determine a point of a rigid planar body, so all
    of them matching the slot geometry means the whole formation keeps its shape (O(N), not
    O(N^2) pairs).
    """
    vs = plan.vehicles
    if len(vs) < 2:
        return {}
    sl = np.array([slots[v.id] for v in vs])  # (forward, right): a rigid planar frame
    anchors = _anchors(sl)
    out: dict[str, list[Worst]] = {}
    for i, v in enumerate(vs):
        worst_t: FloatArray | None = None
        err: FloatArray | None = None
        scale = 0.0
        for j in anchors:
            if j == i:
                continue
            t, ii, jj = _common(v.track.t_s, vs[j].track.t_s)
            dn = v.track.north_m[ii] - vs[j].track.north_m[jj]
            de = v.track.east_m[ii] - vs[j].track.east_m[jj]
            want = math.hypot(*(sl[i] - sl[j]))
            e = np.abs(np.hypot(dn, de) - want)
            scale = max(
                scale, float(np.max(np.abs(v.track.north_m))), float(np.max(np.abs(v.track.east_m)))
            )
            if err is None or e.shape != err.shape:
                err, worst_t = e, t
            else:
                err = np.maximum(err, e)
        if err is not None and worst_t is not None and err.size:
            out[v.id] = [_residual_row("slot_distance", worst_t, err, SLOT_TOL_M + 1e-12 * scale)]
    return out


def _polyline_distance(n: FloatArray, e: FloatArray, pts: FloatArray) -> FloatArray:
    """Distance from points to a polyline whose last leg continues straight beyond its end."""
    best = np.full(n.shape, np.inf)
    for k in range(len(pts) - 1):
        a, d = pts[k], pts[k + 1] - pts[k]
        t = ((n - a[0]) * d[0] + (e - a[1]) * d[1]) / max(float(d @ d), 1e-300)
        t = np.maximum(t, 0.0) if k == len(pts) - 2 else np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.hypot(n - a[0] - t * d[0], e - a[1] - t * d[1]))
    return best


def _corridor_rows(plan: Plan) -> dict[str, list[Worst]]:
    """Constraint corridor (seed 002): each vehicle's distance to its own path against the
    path-dependent bound, and each bounded neighbour distance (reported on the pair's first
    vehicle) inside its band, at the path parameter of every sample (``corridor.reference``)."""
    cor = plan.extras.get("corridor")
    try:
        s = np.asarray(cor["reference"]["s_m"], dtype=float)
        t_ref = np.asarray(cor["reference"]["t_s"], dtype=float)
        by_vehicle = cor["bounds"].get("corridor_by_vehicle") or {}
        widths = {
            vid: np.interp(s, [k["s_m"] for k in kn], [k["half_width_m"] for k in kn])
            for vid, kn in {
                v.id: by_vehicle.get(v.id, cor["bounds"]["corridor"]) for v in plan.vehicles
            }.items()
        }
        paths = {
            vid: np.array([[p["north_m"], p["east_m"]] for p in pts], dtype=float)
            for vid, pts in cor["paths"].items()
        }
        spacing = [
            (
                str(sp["between"][0]),
                str(sp["between"][1]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["min_m"] for k in sp["knots"]]),
                np.interp(s, [k["s_m"] for k in sp["knots"]], [k["max_m"] for k in sp["knots"]]),
            )
            for sp in cor["bounds"]["spacing"]
        ]
    except (KeyError, TypeError, ValueError, IndexError):
        return {}
    tracks = {v.id: v.track for v in plan.vehicles}
    out: dict[str, list[Worst]] = {}
    for vid, tr in tracks.items():
        if vid not in paths or tr.t_s.shape != t_ref.shape or len(paths[vid]) < 2:
            continue
        d = _polyline_distance(tr.north_m, tr.east_m, paths[vid])
        out[vid] = [_residual_row("corridor", tr.t_s, d, widths[vid] + 1e-9, as_margin=True)]
    for a, b, lo, hi in spacing:
        if a not in tracks or b not in tracks or tracks[a].t_s.shape != t_ref.shape:
            continue
        ta, tb = tracks[a], tracks[b]
        d = np.hypot(ta.north_m - tb.north_m, ta.east_m - tb.east_m)
        row = _residual_row("spacing", ta.t_s, np.maximum(lo - d, d - hi), 1e-9, as_margin=True)
        out.setdefault(a, []).append(row)
    return out


def _shapes(plan: Plan) -> list[dict[str, tuple[float, float]]] | None:
    """Every formation shape of the plan ({id: (forward, right)}), None when unreadable."""
    shapes = plan.extras.get("offsets", plan.extras.get("shapes"))
    if not isinstance(shapes, list) or not shapes:
        return None
    try:
        return [
            {k: (float(o["forward_m"]), float(o["right_m"])) for k, o in sh["offsets"].items()}
            for sh in shapes
        ]
    except (KeyError, TypeError, ValueError, AttributeError):
        return None


def _spacing_rows(plan: Plan, shapes: list[dict[str, tuple[float, float]]]) -> dict[str, Worst]:
    """Per vehicle: its slot's smallest distance to another slot of the same shape, against
    :data:`mission.schema.MIN_SLOT_SPACING_M` (the mission format's minimum)."""
    from mission.schema import MIN_SLOT_SPACING_M

    t0 = (
        float(plan.vehicles[0].track.t_s[0])
        if plan.vehicles and len(plan.vehicles[0].track)
        else 0.0
    )
    out: dict[str, Worst] = {}
    for v in plan.vehicles:
        best, bad = math.inf, 0
        for sh in shapes:
            if v.id not in sh:
                continue
            d = min(
                (
                    math.hypot(sh[v.id][0] - p[0], sh[v.id][1] - p[1])
                    for k, p in sh.items()
                    if k != v.id
                ),
                default=math.inf,
            )
            best = min(best, d)
            bad += d < MIN_SLOT_SPACING_M
        if math.isfinite(best):
            out[v.id] = Worst(
                "slot_spacing",
                best - MIN_SLOT_SPACING_M,
                "m",
                t0,
                0.0,
                bad,
                first_t_s=t0 if bad else math.nan,
            )
    return out


def mission_rows(plan: Plan, phantom: Track | None) -> dict[str, list[Worst]]:
    """Mission-constraint rows per vehicle id: line of sight, slot spacing and rigid slot
    distances, or the constraint corridor's bounds.  A check the plan's kind requires but whose
    data the plan lacks (radars, phantom, offsets) is a :meth:`Worst.skipped` row: not ok."""
    if phantom is not None or "radars" in plan.extras:
        return _radar_rows(plan, phantom)
    if isinstance(plan.extras.get("corridor"), dict):
        return _corridor_rows(plan)
    out: dict[str, list[Worst]] = {}
    shapes = _shapes(plan)
    if shapes is None:
        if "formation" in plan.extras:  # a rigid formation or reconfiguration without its slots
            why = "the plan has a formation block but no readable offsets (its slots)"
            return {v.id: [Worst.skipped("slot_spacing", why)] for v in plan.vehicles}
        return out
    for vid, row in _spacing_rows(plan, shapes).items():
        out.setdefault(vid, []).append(row)
    slots = _rigid_slots(plan)
    if slots is not None:
        for vid, rows in _rigid_rows(plan, slots).items():
            out.setdefault(vid, []).extend(rows)
    return out


# --- whole tracks and plans -------------------------------------------------------------------


def check_track(
    track_id: str,
    kind: str,
    env: Envelope,
    track: Track,
    dt_s: float,
    wind_ne: WindNE = (0.0, 0.0),
    rel_tol: float = REL_TOL,
) -> TrackVerdict:
    """Verify one track against its envelope and its own kinematics."""
    t = track.t_s
    margins = envelope_margins(env, track)
    tols = tolerances(env, rel_tol)
    env_rows: list[Worst] = []
    any_bad = np.zeros(len(track), dtype=bool)
    for name, unit in UNITS.items():
        if name not in margins:  # a limit this envelope does not have
            continue
        m = margins[name]
        bad = m < -tols[name]
        any_bad |= bad
        i = int(np.argmin(m))
        first = float(t[int(np.argmax(bad))]) if bad.any() else math.nan
        env_rows.append(
            Worst(name, float(m[i]), unit, float(t[i]), tols[name], int(bad.sum()), first_t_s=first)
        )
    cons_rows: list[Worst] = []
    if len(track) > 1:
        for name, (r, tol) in consistency_residuals(env, track, dt_s, wind_ne).items():
            slack = tol - r
            i = int(np.argmin(slack))
            fails = slack < 0
            first = float(t[int(np.argmax(fails)) + 1]) if fails.any() else math.nan
            cons_rows.append(
                Worst(
                    name,
                    float(slack[i]),
                    CONSISTENCY_UNITS[name],
                    float(t[i + 1]),
                    float(tol[i]),
                    int(np.count_nonzero(fails)),
                    residual=float(r[i]),
                    first_t_s=first,
                )
            )
    return TrackVerdict(track_id, kind, len(track), env_rows, cons_rows, int(any_bad.sum()))


def _check_finite(source: str, where: str, track: Track) -> list[Problem]:
    out: list[Problem] = []
    for name in TRACK_ARRAYS:
        arr = getattr(track, name)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            out.append(
                Problem(source, 0, f"{where}.{name}.{int(bad[0])}", f"not finite ({arr[bad[0]]})")
            )
    t = track.t_s
    if len(track) == 0:
        out.append(Problem(source, 0, f"{where}.t_s", "no samples"))
    elif np.all(np.isfinite(t)):
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0]) + 1
            out.append(
                Problem(
                    source,
                    0,
                    f"{where}.t_s.{k}",
                    f"times must increase strictly: {t[k - 1]:g} then {t[k]:g}",
                )
            )
    return out


def _phantom(source: str, extras: dict[str, Any]) -> tuple[Envelope, Track] | None:
    """The phantom's envelope and track from the plan's ``phantom`` block, if there is one."""
    ph = extras.get("phantom")
    if ph is None:
        return None
    if not isinstance(ph, dict):
        raise InputError(Problem(source, 0, "phantom", "must be an object with the track arrays"))
    missing = [k for k in TRACK_ARRAYS if k not in ph]
    if missing:
        raise InputError(Problem(source, 0, "phantom", f"missing arrays: {', '.join(missing)}"))
    env_d = ph.get("envelope")
    if not isinstance(env_d, dict):
        raise InputError(
            Problem(source, 0, "phantom.envelope", "missing: the phantom cannot be verified")
        )
    try:
        env = Envelope.from_dict(env_d)
        track = Track.from_dict(ph)
    except (TypeError, ValueError) as e:
        raise InputError(Problem(source, 0, "phantom", str(e))) from None
    return env, track


def _wind(source: str, extras: dict[str, Any]) -> tuple[float, float]:
    w = extras.get("wind")
    if w is None:
        return (0.0, 0.0)
    try:
        n, e = float(w.get("north_mps", 0.0)), float(w.get("east_mps", 0.0))
    except (AttributeError, TypeError, ValueError):
        raise InputError(Problem(source, 0, "wind", "must be {north_mps, east_mps}")) from None
    if not (math.isfinite(n) and math.isfinite(e)):
        raise InputError(Problem(source, 0, "wind", "must be finite"))
    return (n, e)


def _track_wind(source: str, extras: dict[str, Any], track: Track) -> WindNE:
    """The wind along ``track``: the steady ``wind`` block, or, when the block also gives a
    ``variation`` (sinusoidal gusts) or ``gradient`` (altitude shear) as in the mission's wind
    (:class:`planner.core.wind.WindField`), the field at each sample's altitude and time."""
    w = extras.get("wind")
    if not isinstance(w, dict) or not (w.get("variation") or w.get("gradient")):
        return _wind(source, extras)
    from planner.core.wind import WindField

    n, e = _wind(source, extras)
    try:
        grad = w.get("gradient")
        field = WindField(
            n,
            e,
            tuple(tuple(float(x) for x in v) for v in w.get("variation") or ()),  # type: ignore[misc]
            None if not grad else tuple(float(x) for x in grad),  # type: ignore[arg-type]
        )
    except (TypeError, ValueError):
        msg = (
            "variation must be [north, east, period, phase] lists and gradient "
            "[north_per_s, east_per_s, ref_up_m]"
        )
        raise InputError(Problem(source, 0, "wind", msg)) from None
    wn, we = field.sample(track.up_m, track.t_s)
    if not (np.all(np.isfinite(wn)) and np.all(np.isfinite(we))):
        raise InputError(Problem(source, 0, "wind", "must be finite"))
    return (wn, we)


def verify_plan(plan: Plan, source: str = "", rel_tol: float = REL_TOL) -> Verdict:
    """Verify every vehicle (and the phantom when present) of ``plan``.

    Raises:
        InputError: located problems when the plan cannot be checked (non-finite values, times
            not increasing, a phantom without an envelope).
    """
    if not (math.isfinite(plan.dt_s) and plan.dt_s > 0):
        raise InputError(Problem(source, 0, "dt_s", f"must be a positive number, got {plan.dt_s}"))
    todo: list[tuple[str, str, Envelope, Track]] = [
        (v.id, "vehicle", v.envelope, v.track) for v in plan.vehicles
    ]
    ph = _phantom(source, plan.extras)
    if ph is not None:
        todo.append(("phantom", "phantom", ph[0], ph[1]))
    problems: list[Problem] = []
    for i, (_, kind, _, track) in enumerate(todo):
        where = "phantom" if kind == "phantom" else f"vehicles.{i}"
        problems += _check_finite(source, where, track)
    if problems:
        raise InputError(problems)
    tracks = [
        # the phantom is what the radars see: its arrays are a ground track, no wind in them
        check_track(
            tid,
            kind,
            env,
            track,
            plan.dt_s,
            _track_wind(source, plan.extras, track) if kind == "vehicle" else (0, 0),
            rel_tol,
        )
        for tid, kind, env, track in todo
    ]
    extra = mission_rows(plan, ph[1] if ph is not None else None)
    tracks = [replace(t, mission=extra.get(t.id, [])) if t.kind == "vehicle" else t for t in tracks]
    return Verdict(source, plan.mission, tracks, rel_tol)


def verify_file(path: str, rel_tol: float = REL_TOL) -> Verdict:
    """Read a plan file (``mission.planfile.read_plan``) and verify it."""
    from mission.planfile import read_plan

    plan = read_plan(path)  # InputError, located, for anything the plan format rejects
    try:
        return verify_plan(plan, source=str(path), rel_tol=rel_tol)
    except InputError as e:
        raise InputError([_with_line(str(path), p) for p in e.problems]) from None


def _with_line(path: str, p: Problem) -> Problem:
    """``p`` with the line of its field in the plan file filled in (best effort)."""
    if p.line or not p.field:
        return p
    try:
        from mission.loader import line_of
        from mission.planfile import _Located  # the plan reader's node locator

        with open(path, encoding="utf-8") as f:
            lines = _Located(f.read()).lines
        return Problem(p.file, line_of(lines, tuple(p.field.split("."))), p.field, p.message)
    except Exception:  # a line number is a convenience; the field path still locates it
        return p
