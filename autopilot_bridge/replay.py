"""Flight logs back into tracks: rebuild them (for the track metrics of mission.verify), re-stream.

:func:`load_flight` reads a tlog (ours or anyone's, see :mod:`autopilot_bridge.tlog`) and
rebuilds one flown track per vehicle system id with the same :class:`TelemetryTracker` the live
bridge uses, so replayed and live states agree.  Time axis: the vehicle's own clock
(GLOBAL_POSITION_INT.time_boot_ms), which stays right when a SITL ran faster than real time,
shifted so that t = 0 is the bridge's ``plan_start`` mark (a STATUSTEXT the bridge writes into
the log, never onto the wire) or, without one, the first record of the file.  Gaps in the
position stream, missing ATTITUDE / VFR_HUD streams and clock resets are reported.

:func:`tracks_by_id` keys the flown tracks by the plan's vehicle ids, for the track metrics
(formation, altitude and line-of-sight error against the plan), which live with the other
verifiers in :mod:`mission.verify.tracks`.  :func:`restream` plays a log to a UDP peer (a ground
station) at a chosen rate, frames as recorded (signatures included).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot_bridge.autopilot import autopilot_for
from autopilot_bridge.link import open_transport
from autopilot_bridge.telemetry import TelemetryTracker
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
                tr.airspeed_is_eas = autopilot_for(m.autopilot).airspeed_is_eas
            old = tr.hb
            tr.update(m, r.t_s)
            if old is None or old.custom_mode != m.custom_mode:
                modes[sysid].append((r.t_s, autopilot_for(m.autopilot).mode_name(m.custom_mode)))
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


# --- tracks by plan id ---------------------------------------------------------------------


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
