"""Flight logs back into tracks: rebuild, compare with the plan, re-stream.

:func:`load_flight` reads a tlog (ours or anyone's, see :mod:`autopilot_bridge.tlog`) and
rebuilds one flown track per vehicle system id with the same :class:`TelemetryTracker` the live
bridge uses, so replayed and live states agree.  Time axis: the vehicle's own clock
(GLOBAL_POSITION_INT.time_boot_ms), which stays right when a SITL ran faster than real time,
shifted so that t = 0 is the bridge's ``plan_start`` mark (a STATUSTEXT the bridge writes into
the log, never onto the wire) or, without one, the first record of the file.  Gaps in the
position stream, missing ATTITUDE / VFR_HUD streams and clock resets are reported.

:func:`formation_error` compares the flown pairwise distances with the planned ones (RMS over
pairs, per time and overall); :func:`los_residual` gives, for radar-deception plans, the angle
between radar -> vehicle and radar -> phantom for each vehicle.  :func:`restream` plays a log
to a UDP peer (a ground station) at a chosen rate, frames as recorded (signatures included).
"""

from __future__ import annotations

import math
import os
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot_bridge.link import open_transport
from autopilot_bridge.telemetry import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    TelemetryTracker,
    mode_name,
)
from autopilot_bridge.tlog import TlogStats, read_tlog
from planner.core.frames import LocalFrame
from planner.core.plan import Plan, Track

#: STATUSTEXT the bridge records at plan t = 0 (see :meth:`Bridge.mark`)
PLAN_START = "skyform:plan_start"
#: system ids treated as ground side, not vehicles (GCS 255, MAVSDK 245, companions 190-191)
GROUND_SYSIDS = frozenset({255, 245})

F = NDArray[np.float64]


@dataclass(frozen=True)
class FlownTrack:
    """What one vehicle flew, from its telemetry.

    Attributes:
        sysid: MAVLink system id.
        track: planner-style track (t_s in plan time; true airspeed; heading rate).
        t_record_s: record time of each sample, s since the Unix epoch.
        roll_rad, pitch_rad, alpha_rad: attitude (alpha nan when not reported).
        groundspeed_mps, course_rad, climb_mps: ground-referenced motion.
        gaps: (plan time, length s) of each gap in the position stream.
        missing: telemetry streams never seen ('ATTITUDE', 'VFR_HUD').
        modes: (plan time, mode name) at each mode change.
    """

    sysid: int
    track: Track
    t_record_s: F
    roll_rad: F
    pitch_rad: F
    alpha_rad: F
    groundspeed_mps: F
    course_rad: F
    climb_mps: F
    wind_ne_mps: tuple[F, F]
    gaps: tuple[tuple[float, float], ...]
    missing: tuple[str, ...]
    modes: tuple[tuple[float, str], ...]


@dataclass(frozen=True)
class Flight:
    """A tlog read back.

    Attributes:
        path: the log.
        tracks: flown tracks by sysid (vehicles only).
        origin: local frame used for positions.
        origin_source: 'plan', 'given', 'HOME_POSITION', 'GPS_GLOBAL_ORIGIN' or 'first fix'.
        plan_start_record_s: record time of t = 0, s since the epoch.
        marked: True when t = 0 comes from the bridge's plan_start mark.
        stats: what the reader skipped.
        notes: human-readable findings (gaps, missing streams, skipped data).
        ground_sysids: system ids seen that are ground side (bridge, GCS).
        log_origin: the origin the log itself gives ({lat_deg, lon_deg, alt_m}) and its source
            ('HOME_POSITION', 'GPS_GLOBAL_ORIGIN', 'first fix ...' or 'none'), whatever
            ``origin`` was used: lets a caller check a plan's origin against the log's.
    """

    path: str
    tracks: dict[int, FlownTrack]
    origin: LocalFrame
    origin_source: str
    plan_start_record_s: float
    marked: bool
    stats: TlogStats
    notes: list[str] = field(default_factory=list)
    ground_sysids: tuple[int, ...] = ()
    log_origin: tuple[dict[str, float], str] | None = None


def _text(msg: Any) -> str:
    t = msg.text
    if isinstance(t, bytes):
        t = t.decode("utf-8", "replace")
    return t.rstrip("\x00")


def _mark_vehicle_time(text: str) -> float | None:
    """The vehicle time of plan t = 0 carried by a ``skyform:plan_start vehicle_t=X`` mark
    (lock-step SITL flights, whose vehicle clock is the plan clock), else None."""
    for tok in text.split()[1:]:
        if tok.startswith("vehicle_t="):
            try:
                return float(tok.split("=", 1)[1])
            except ValueError:
                return None
    return None


def load_flight(
    path: str | os.PathLike[str],
    origin: Mapping[str, float] | None = None,
    origin_source: str = "given",
    airspeed_is_eas: bool | None = None,
    gap_s: float = 1.0,
) -> Flight:
    """Rebuild every vehicle's flown track from a tlog (see the module docstring).

    Args:
        path: the tlog.
        origin: {'lat_deg', 'lon_deg', 'alt_m'} of the local frame (the plan's); None: taken
            from HOME_POSITION / GPS_GLOBAL_ORIGIN, else the first position fix.
        origin_source: label recorded when ``origin`` is given.
        airspeed_is_eas: the vehicles reported VFR_HUD airspeed as EAS; None (default): each
            vehicle's HEARTBEAT says (ArduPilot reports EAS, the real one and skyform's SITL;
            other autopilots true airspeed).
        gap_s: a position gap longer than this (vehicle time) is reported.

    Raises:
        TlogError: not a tlog (with the byte offset).
    """
    stats = TlogStats()
    records = list(read_tlog(path, stats))
    notes = stats.notes()
    src = origin_source
    log_origin = _find_origin(records)
    if origin is None:
        origin, src = log_origin
    frame = LocalFrame(float(origin["lat_deg"]), float(origin["lon_deg"]), float(origin["alt_m"]))
    t_first = records[0].t_s if records else 0.0
    marker = None
    marker_vt: float | None = None
    trackers: dict[int, TelemetryTracker] = {}
    rows: dict[int, list[tuple[float, ...]]] = {}
    modes: dict[int, list[tuple[float, str]]] = {}
    seen: dict[int, set[str]] = {}
    ground: set[int] = set()
    for r in records:
        m = r.msg
        sysid = m.get_srcSystem()
        mt = m.get_type()
        if mt == "STATUSTEXT" and marker is None and _text(m).startswith(PLAN_START):
            marker = r.t_s
            marker_vt = _mark_vehicle_time(_text(m))
        if mt == "HEARTBEAT" and m.type in (6, 18):  # GCS / onboard controller: ground side
            ground.add(sysid)
        if sysid in GROUND_SYSIDS or sysid == 0:
            ground.add(sysid)
            continue
        tr = trackers.get(sysid)
        if tr is None:
            tr = trackers[sysid] = TelemetryTracker(sysid, frame, bool(airspeed_is_eas))
            rows[sysid], modes[sysid], seen[sysid] = [], [], set()
        seen[sysid].add(mt)
        if mt == "HEARTBEAT" and m.get_srcComponent() == 1:
            if airspeed_is_eas is None:  # converted when read, so the first one decides
                tr.airspeed_is_eas = m.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
            old = tr.hb
            tr.update(m, r.t_s)
            if old is None or old.custom_mode != m.custom_mode:
                modes[sysid].append((r.t_s, mode_name(m.autopilot, m.custom_mode)))
            continue
        if tr.update(m, r.t_s):
            s = tr.state()
            assert s is not None
            rows[sysid].append(
                (
                    r.t_s,
                    s.time_boot_s,
                    s.north_m,
                    s.east_m,
                    s.up_m,
                    s.heading_rad,
                    s.airspeed_mps,
                    s.turn_rate_rps,
                    s.roll_rad,
                    s.pitch_rad,
                    s.alpha_rad,
                    s.groundspeed_mps,
                    s.course_rad,
                    s.climb_mps,
                    *tr.wind_ne(),
                )
            )
    ref = marker if marker is not None else t_first
    tracks: dict[int, FlownTrack] = {}
    for sysid in sorted(rows):
        if sysid in ground:
            continue
        data = rows[sysid]
        if not data:
            notes.append(f"sysid {sysid}: no GLOBAL_POSITION_INT: no track")
            continue
        ft, vnotes = _build(
            sysid, np.asarray(data, dtype=float), ref, seen[sysid], modes[sysid], gap_s, marker_vt
        )
        tracks[sysid] = ft
        notes.extend(vnotes)
    if marker is None and tracks:
        notes.append("no plan_start mark: t = 0 is the first record of the log")
    if not tracks:
        notes.append("no vehicle positions in the log")
    return Flight(
        os.fspath(path),
        tracks,
        frame,
        src,
        ref,
        marker is not None,
        stats,
        notes,
        tuple(sorted(ground)),
        log_origin,
    )


def _find_origin(records: list[Any]) -> tuple[dict[str, float], str]:
    for want in ("HOME_POSITION", "GPS_GLOBAL_ORIGIN"):
        for r in records:
            m = r.msg
            if m.get_type() == want:
                lat, lon, alt = m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3
                return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt}, want
    for r in records:
        m = r.msg
        if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() not in GROUND_SYSIDS:
            return (
                {"lat_deg": m.lat * 1e-7, "lon_deg": m.lon * 1e-7, "alt_m": 0.0},
                "first fix (altitudes above mean sea level)",
            )
    return {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0}, "none"


def _build(
    sysid: int,
    a: F,
    ref_record_s: float,
    seen: set[str],
    modes: list[tuple[float, str]],
    gap_s: float,
    boot_ref_s: float | None = None,
) -> tuple[FlownTrack, list[str]]:
    notes: list[str] = []
    rec, boot = a[:, 0], a[:, 1]
    # keep samples whose vehicle clock moves forward (repeats and resets dropped)
    keep = np.ones(len(a), dtype=bool)
    last = -math.inf
    resets = 0
    for i, b in enumerate(boot):
        if b <= last:
            keep[i] = False
            if b < last - 1.0:
                resets += 1
        else:
            last = b
    if resets:
        notes.append(
            f"sysid {sysid}: vehicle clock went backwards {resets} times "
            "(reboot?); later samples dropped"
        )
    a = a[keep]
    rec, boot = a[:, 0], a[:, 1]
    # vehicle time <-> record time: a straight line (slope = SITL speed-up, 1 for real flight)
    if len(a) >= 2 and rec[-1] > rec[0]:
        slope, icept = np.polyfit(rec - rec[0], boot, 1)
        slope = slope if slope > 0 else 1.0
    else:
        slope, icept = 1.0, boot[0]
    boot_ref = icept + slope * (ref_record_s - rec[0]) if boot_ref_s is None else boot_ref_s
    t = boot - boot_ref
    dt = np.diff(t)
    gaps = tuple((float(t[i]), float(dt[i])) for i in np.nonzero(dt > gap_s)[0])
    for t0, d in gaps[:5]:
        notes.append(f"sysid {sysid}: no position for {d:.1f} s at t = {t0:.1f} s")
    if len(gaps) > 5:
        notes.append(f"sysid {sysid}: {len(gaps) - 5} more position gaps")
    missing = tuple(s for s in ("ATTITUDE", "VFR_HUD") if s not in seen)
    for s in missing:
        notes.append(
            f"sysid {sysid}: no {s} stream"
            + (
                ": heading/turn rate from the ground track"
                if s == "ATTITUDE"
                else ": airspeed unknown"
            )
        )
    heading = a[:, 5]
    turn = a[:, 7]
    if "ATTITUDE" in missing and len(a) > 2:
        heading = a[:, 12]
        turn = np.gradient(np.unwrap(np.nan_to_num(heading)), t)
    track = Track(t, a[:, 2], a[:, 3], a[:, 4], heading, a[:, 6], turn)
    ref_boot_modes = tuple(
        (float(icept + slope * (tm - rec[0]) - boot_ref), name) for tm, name in modes
    )
    return FlownTrack(
        sysid,
        track,
        rec,
        a[:, 8],
        a[:, 9],
        a[:, 10],
        a[:, 11],
        a[:, 12],
        a[:, 13],
        (a[:, 14], a[:, 15]),
        gaps,
        missing,
        ref_boot_modes,
    ), notes


# --- comparison with the plan --------------------------------------------------------------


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


def _interp(tr: Track, t: F) -> F:
    return np.stack(
        [
            np.interp(t, tr.t_s, tr.north_m),
            np.interp(t, tr.t_s, tr.east_m),
            np.interp(t, tr.t_s, tr.up_m),
        ],
        axis=1,
    )


def _common_times(plan: Plan, flown: Mapping[str, Track], dt_s: float | None) -> F:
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


def formation_error(
    plan: Plan,
    flown: Mapping[str, Track],
    dt_s: float | None = None,
    lost_at_s: Mapping[str, float] | None = None,
) -> FormationError:
    """Pairwise-distance error of the flown tracks against the plan (vehicles in both).

    ``lost_at_s``: plan time at which a vehicle left the formation (a failsafe loss); its pairs
    count only before it (a loitering vehicle is not a formation error of the others).
    """
    lost = dict(lost_at_s or {})
    ids = [vp.id for vp in plan.vehicles if vp.id in flown and len(flown[vp.id])]
    t = _common_times(plan, {i: flown[i] for i in ids if i not in lost}, dt_s)
    if t.size == 0:
        t = _common_times(plan, flown, dt_s)
    pairs = tuple((a, b) for i, a in enumerate(ids) for b in ids[i + 1 :])
    if not pairs or t.size == 0:
        return FormationError(t, np.zeros(t.size), math.nan, math.nan, pairs)
    planned = {vp.id: _interp(vp.track, t) for vp in plan.vehicles if vp.id in ids}
    got = {i: _interp(flown[i], t) for i in ids}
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
    None when they do not overlap."""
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
    """Line-of-sight residuals when the plan has a phantom and one radar per vehicle."""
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
    t = _common_times(plan, flown, dt_s)
    t = t[(t >= phantom.t_s[0]) & (t <= phantom.t_s[-1])] if t.size else t
    p = _interp(phantom, t)
    out: dict[str, F] = {}
    for vp, rd in zip(plan.vehicles, radars, strict=True):
        if vp.id not in flown or not len(flown[vp.id]):
            continue
        r = np.array([float(rd["north_m"]), float(rd["east_m"]), float(rd.get("up_m", 0.0))])
        a = _interp(flown[vp.id], t) - r
        b = p - r
        cos = np.sum(a * b, axis=1) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-9
        )
        out[vp.id] = np.arccos(np.clip(cos, -1.0, 1.0))
    if not out or t.size == 0:
        return LosResidual(t, out, math.nan, math.nan)
    allv = np.concatenate(list(out.values()))
    return LosResidual(t, out, float(np.sqrt(np.mean(allv**2))), float(np.max(allv)))


def tracks_by_id(plan: Plan | None, flight: Flight) -> dict[str, Track]:
    """Flown tracks keyed by the plan's vehicle ids (by sysid; 'sysid<N>' without a plan)."""
    by_sysid = {vp.sysid: vp.id for vp in plan.vehicles} if plan is not None else {}
    return {by_sysid.get(s, f"sysid{s}"): ft.track for s, ft in flight.tracks.items()}


# --- re-streaming ---------------------------------------------------------------------------


def restream(
    path: str | os.PathLike[str],
    url: str,
    rate: float = 1.0,
    vehicles_only: bool = True,
    on_progress: Any = None,
) -> int:
    """Send a tlog's frames to ``url`` (e.g. ``udpout:127.0.0.1:14550``) paced at ``rate`` x
    the recorded time (``rate`` <= 0: as fast as possible); returns frames sent.

    Frames go out as recorded; with ``vehicles_only`` the bridge's own frames are left out so a
    ground station sees the vehicles as if it were connected to them.
    """
    stats = TlogStats()
    tx = open_transport(url)
    n = 0
    try:
        t0_rec: float | None = None
        t0_wall = time.monotonic()
        for r in read_tlog(path, stats):
            m = r.msg
            if vehicles_only and m.get_srcSystem() in GROUND_SYSIDS:
                continue
            if t0_rec is None:
                t0_rec = r.t_s
            if rate > 0:
                lag = t0_wall + (r.t_s - t0_rec) / rate - time.monotonic()
                if lag > 0:
                    time.sleep(lag)
            tx.send(bytes(m.get_msgbuf()))
            n += 1
            if on_progress is not None and n % 200 == 0:
                on_progress(n)
    finally:
        tx.close()
    return n
