"""Track metrics: flown (or planned) tracks against a plan, and the line-of-sight geometry.

One implementation each, used by ``skyform verify`` (the plan's own line of sight), the closed
loop's report (``skyform sim`` / ``fly``) and ``skyform replay`` (a log's tracks, loaded by
:func:`autopilot_bridge.replay.load_flight`):

* :func:`los_angle` / :func:`line_of_sight`: the angle between radar -> vehicle and
  radar -> phantom, as ``atan2(|r x q|, r . q)`` (accurate to rounding at any angle; an
  ``arccos`` of the cosine cannot resolve angles below ~2e-8 rad, above the 1e-8 rad LOS
  tolerance);
* :func:`formation_error`: flown minus planned pairwise distances (RMS over pairs, per time
  and overall);
* :func:`altitude_error`: flown minus planned altitude, overall and once the plan is level;
* :func:`los_residual`: for radar-deception plans, each vehicle's line-of-sight angle on the
  common times.

Tracks are :class:`planner.core.plan.Track` in plan time; positions north/east/up in m.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planner.core.plan import Plan, Track

F = NDArray[np.float64]


# --- line of sight ------------------------------------------------------------------------------


def los_angle(r_m: F, q_m: F) -> tuple[F, F]:
    """Angle between two vectors per row, and their dot product.

    Args:
        r_m: (N, 3) radar -> vehicle, m.
        q_m: (N, 3) radar -> phantom, m.

    Returns:
        (angle in rad, ``r . q`` in m^2), each of shape (N,).
    """
    cross = np.linalg.norm(np.cross(r_m, q_m), axis=1)
    dot = np.einsum("ij,ij->i", r_m, q_m)
    return np.arctan2(cross, dot), dot


def shared_samples(t1_s: F, t2_s: F) -> tuple[F, NDArray[np.intp], NDArray[np.intp]]:
    """Sample times two tracks share (exactly equal), and their indices in each.

    Args:
        t1_s: first track's sample times, s.
        t2_s: second track's sample times, s.
    """
    if t1_s.shape == t2_s.shape and np.array_equal(t1_s, t2_s):
        idx = np.arange(t1_s.size)
        return t1_s, idx, idx
    common, i1, i2 = np.intersect1d(t1_s, t2_s, return_indices=True)
    return common, i1, i2


def line_of_sight(
    radar_neu: tuple[float, float, float], track: Track, phantom: Track
) -> tuple[F, F, F]:
    """(times, LOS angle in rad, fraction lam of the radar->phantom distance) of a vehicle, at
    the samples the vehicle's and the phantom's tracks share.

    The vehicle deceives its radar only on the segment from the radar to the phantom:
    angle(radar->vehicle, radar->phantom) = 0 and 0 < lam < 1 (lam = r/R along the line).

    Args:
        radar_neu: the radar's (north, east, up), m.
        track: the vehicle's track.
        phantom: the phantom's track.
    """
    t, iv, ip = shared_samples(track.t_s, phantom.t_s)
    rad = np.asarray(radar_neu, dtype=float)
    r = np.stack([track.north_m[iv], track.east_m[iv], track.up_m[iv]], 1) - rad
    q = np.stack([phantom.north_m[ip], phantom.east_m[ip], phantom.up_m[ip]], 1) - rad
    angle, dot = los_angle(r, q)
    return t, angle, dot / np.einsum("ij,ij->i", q, q)


# --- comparison with the plan -------------------------------------------------------------------


def _positions(tr: Track, t: F) -> F:
    """(N, 3) north/east/up of ``tr`` interpolated at ``t``."""
    return np.stack(
        [
            np.interp(t, tr.t_s, tr.north_m),
            np.interp(t, tr.t_s, tr.east_m),
            np.interp(t, tr.t_s, tr.up_m),
        ],
        axis=1,
    )


def common_times(plan: Plan, flown: Mapping[str, Track], dt_s: float | None = None) -> F:
    """A uniform time grid over the span every planned vehicle that flew has in both its plan
    and its flown track (empty when they share none).

    Args:
        plan: the plan.
        flown: flown tracks by vehicle id (plan time).
        dt_s: grid step, s (default the plan's step).
    """
    lo = -math.inf
    hi = math.inf
    for vp in plan.vehicles:
        if vp.id in flown and len(flown[vp.id]):
            f = flown[vp.id]
            lo = max(lo, vp.track.t_s[0], f.t_s[0])
            hi = min(hi, vp.track.t_s[-1], f.t_s[-1])
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.zeros(0)
    step = dt_s or plan.dt_s
    return np.arange(lo, hi + 1e-9, step)


@dataclass(frozen=True)
class FormationError:
    """Flown vs planned pairwise distances.

    Attributes:
        t_s: common times (plan time), s.
        rms_m: per time, RMS over vehicle pairs of (flown - planned distance), m.
        rms_total_m: RMS over all pairs and times, m.
        max_abs_m: largest |flown - planned| of any pair at any time, m.
        pairs: the (id, id) pairs compared.
    """

    t_s: F
    rms_m: F
    rms_total_m: float
    max_abs_m: float
    pairs: tuple[tuple[str, str], ...]


def formation_error(
    plan: Plan,
    flown: Mapping[str, Track],
    dt_s: float | None = None,
    lost_at_s: Mapping[str, float] | None = None,
) -> FormationError:
    """Pairwise-distance error of the flown tracks against the plan (vehicles in both).

    Args:
        plan: the plan.
        flown: flown tracks by vehicle id (plan time).
        dt_s: time step of the comparison, s (default the plan's).
        lost_at_s: plan time, s, at which a vehicle left the formation (a failsafe loss); its
            pairs count only before it (a loitering vehicle is not a formation error of the
            others).
    """
    lost = dict(lost_at_s or {})
    ids = [vp.id for vp in plan.vehicles if vp.id in flown and len(flown[vp.id])]
    t = common_times(plan, {i: flown[i] for i in ids if i not in lost}, dt_s)
    if t.size == 0:
        t = common_times(plan, flown, dt_s)
    pairs = tuple((a, b) for i, a in enumerate(ids) for b in ids[i + 1 :])
    if not pairs or t.size == 0:
        return FormationError(t, np.zeros(t.size), math.nan, math.nan, pairs)
    planned = {vp.id: _positions(vp.track, t) for vp in plan.vehicles if vp.id in ids}
    got = {i: _positions(flown[i], t) for i in ids}
    rows = []
    for a, b in pairs:
        e = np.linalg.norm(got[a] - got[b], axis=1) - np.linalg.norm(
            planned[a] - planned[b], axis=1
        )
        # outside a vehicle's flown span (or after its loss) its pairs do not count
        for v in (a, b):
            fa = flown[v].t_s
            e[(t < fa[0]) | (t > fa[-1]) | (t >= lost.get(v, math.inf))] = math.nan
        rows.append(e)
    err = np.stack(rows)
    if not np.isfinite(err).any():
        return FormationError(t, np.zeros(t.size), math.nan, math.nan, pairs)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # times where no pair counts
        rms_t = np.sqrt(np.nanmean(err**2, axis=0))
    rms_t = np.nan_to_num(rms_t)
    return FormationError(
        t, rms_t, float(np.sqrt(np.nanmean(err**2))), float(np.nanmax(np.abs(err))), pairs
    )


@dataclass(frozen=True)
class AltitudeError:
    """One vehicle's flown altitude against its plan.

    Attributes:
        rms_m: RMS of flown - planned over the flight, m.
        max_abs_m: largest |flown - planned|, m.
        level_max_abs_m: largest |flown - planned| where the plan has been level for at least
            ``settle_s`` (the altitude "reached": after each climb or descent), m; nan when the
            plan is never level that long.
        level_samples: samples counted in ``level_max_abs_m``.
    """

    rms_m: float
    max_abs_m: float
    level_max_abs_m: float
    level_samples: int


def altitude_error(
    planned: Track, flown: Track, settle_s: float = 10.0, until_s: float = math.inf
) -> AltitudeError | None:
    """Flown vs planned altitude at the flown samples inside the plan (before ``until_s``);
    None when they do not overlap.

    Args:
        planned: the vehicle's planned track.
        flown: its flown track (plan time).
        settle_s: how long the plan must have been level for a sample to count as "reached", s.
        until_s: plan time after which samples are ignored (a loss), s.
    """
    tf = flown.t_s
    keep = (tf >= planned.t_s[0]) & (tf <= min(planned.t_s[-1], until_s))
    if not np.any(keep):
        return None
    t = tf[keep]
    err = flown.up_m[keep] - np.interp(t, planned.t_s, planned.up_m)
    # time since the plan last changed altitude (0.05 m per step counts as level)
    tp, up = planned.t_s, planned.up_m
    moving = np.zeros(tp.size, dtype=bool)
    moving[1:] = np.abs(np.diff(up)) > 0.05
    last_move = np.where(moving, tp, -math.inf)
    last_move = np.maximum.accumulate(last_move)
    since = t - np.interp(t, tp, last_move, left=-math.inf)
    level = since >= settle_s
    lvl = float(np.max(np.abs(err[level]))) if np.any(level) else math.nan
    return AltitudeError(
        float(np.sqrt(np.mean(err**2))), float(np.max(np.abs(err))), lvl, int(np.sum(level))
    )


@dataclass(frozen=True)
class LosResidual:
    """Radar deception: angle between radar -> vehicle and radar -> phantom.

    Attributes:
        t_s: common times, s.
        angle_rad: {vehicle id: residual angle per time, rad}.
        rms_rad: RMS over vehicles and times, rad.
        max_rad: largest residual, rad.
    """

    t_s: F
    angle_rad: dict[str, F]
    rms_rad: float
    max_rad: float


def los_residual(
    plan: Plan,
    flown: Mapping[str, Track],
    dt_s: float | None = None,
) -> LosResidual | None:
    """Line-of-sight residuals (:func:`los_angle`) of the flown tracks when the plan has a
    phantom and one radar per vehicle; None otherwise.

    Args:
        plan: the plan (its ``phantom`` and ``radars`` extras).
        flown: flown tracks by vehicle id (plan time).
        dt_s: time step of the comparison, s (default the plan's).
    """
    ph = plan.extras.get("phantom")
    radars = plan.extras.get("radars")
    if (
        not isinstance(ph, dict)
        or not isinstance(radars, list)
        or len(radars) != len(plan.vehicles)
    ):
        return None
    try:
        phantom = Track.from_dict(ph)
    except (KeyError, TypeError, ValueError):
        return None
    t = common_times(plan, flown, dt_s)
    t = t[(t >= phantom.t_s[0]) & (t <= phantom.t_s[-1])] if t.size else t
    p = _positions(phantom, t)
    out: dict[str, F] = {}
    for vp, rd in zip(plan.vehicles, radars, strict=True):
        if vp.id not in flown or not len(flown[vp.id]):
            continue
        r = np.array([float(rd["north_m"]), float(rd["east_m"]), float(rd.get("up_m", 0.0))])
        out[vp.id] = los_angle(_positions(flown[vp.id], t) - r, p - r)[0]
    if not out or t.size == 0:
        return LosResidual(t, out, math.nan, math.nan)
    allv = np.concatenate(list(out.values()))
    return LosResidual(t, out, float(np.sqrt(np.mean(allv**2))), float(np.max(allv)))
