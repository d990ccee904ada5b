"""Telemetry into planner state: one frozen sample per vehicle, in the mission's local frame.

:class:`TelemetryTracker` folds a vehicle's MAVLink stream (HEARTBEAT, GLOBAL_POSITION_INT,
ATTITUDE, VFR_HUD, SYS_STATUS, AOA_SSA) into the latest values; :meth:`~TelemetryTracker.state`
returns a :class:`VehicleState`.  The same tracker rebuilds flown tracks from tlogs
(:mod:`autopilot_bridge.replay`), so live and replayed telemetry are interpreted identically.

Units and conventions: SI, heading clockwise from true north, turn rate positive right, local
north/east/up through :class:`planner.core.frames.LocalFrame`.  Mode names come from the
vehicle's family (:mod:`autopilot_bridge.autopilot`).  ArduPlane reports VFR_HUD airspeed as
equivalent airspeed; with ``airspeed_is_eas`` the tracker converts it to true airspeed with the
ISA density at the reported altitude (the planner's airspeeds are true).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.autopilot import autopilot_for
from planner.core.atmosphere import eas_to_tas
from planner.core.frames import LocalFrame, wrap_2pi

#: HEARTBEAT.base_mode bit of an armed vehicle
MAV_MODE_FLAG_SAFETY_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
#: MAV_RESULT values a COMMAND_ACK may carry (0 ACCEPTED .. 9 COMMAND_INT_ONLY / 10 LONG_ONLY)
_MAV_RESULTS = range(0, 11)
#: MAV_PARAM_TYPE integer types (PX4 sends them bytewise in the float: any bit pattern)
_INT_PARAM_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 8})
_ALT_LIMIT_M = 100_000.0  # |altitude| beyond this is no aircraft of ours
_RATE_LIMIT_RPS = 50.0  # |body rate| beyond this is no aircraft of ours
_SPEED_LIMIT_MPS = 1000.0


def _fin(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def _check_gpi(m: Any) -> str | None:
    if not -900_000_000 <= m.lat <= 900_000_000:
        return "lat out of range"
    if not -1_800_000_000 <= m.lon <= 1_800_000_000:
        return "lon out of range"
    if abs(m.alt) > _ALT_LIMIT_M * 1000 or abs(m.relative_alt) > _ALT_LIMIT_M * 1000:
        return "alt out of range"
    if not (0 <= m.hdg < 36000 or m.hdg == 65535):
        return "hdg out of range"
    return None


def _check_attitude(m: Any) -> str | None:
    if not _fin(m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed):
        return "non-finite field"
    if abs(m.roll) > math.pi + 1e-3 or abs(m.pitch) > math.pi / 2 + 1e-3:
        return "roll/pitch out of range"
    if abs(m.yaw) > 2 * math.pi + 1e-3:
        return "yaw out of range"
    if max(abs(m.rollspeed), abs(m.pitchspeed), abs(m.yawspeed)) > _RATE_LIMIT_RPS:
        return "body rate out of range"
    return None


def _check_hud(m: Any) -> str | None:
    if not _fin(m.airspeed, m.groundspeed, m.alt, m.climb):
        return "non-finite field"
    if not 0 <= m.airspeed <= _SPEED_LIMIT_MPS or not 0 <= m.groundspeed <= _SPEED_LIMIT_MPS:
        return "speed out of range"
    if abs(m.alt) > _ALT_LIMIT_M or abs(m.climb) > _SPEED_LIMIT_MPS:
        return "alt/climb out of range"
    if not 0 <= m.throttle <= 100:
        return "throttle out of range"
    return None


def _check_aoa(m: Any) -> str | None:
    if not _fin(m.AOA, m.SSA) or abs(m.AOA) > 180 or abs(m.SSA) > 180:
        return "angle not finite or out of range"
    return None


def _check_wind(m: Any) -> str | None:
    if not _fin(m.direction, m.speed, m.speed_z):
        return "non-finite field"
    if not 0 <= m.speed <= _SPEED_LIMIT_MPS or abs(m.direction) > 360:
        return "out of range"
    return None


def _check_ack(m: Any) -> str | None:
    return None if m.result in _MAV_RESULTS else "unknown MAV_RESULT"


def _check_param(m: Any) -> str | None:
    if m.param_type not in _INT_PARAM_TYPES and not math.isfinite(m.param_value):
        return "non-finite param_value"
    return None


_CHECKS = {
    "GLOBAL_POSITION_INT": _check_gpi,
    "ATTITUDE": _check_attitude,
    "VFR_HUD": _check_hud,
    "AOA_SSA": _check_aoa,
    "WIND": _check_wind,
    "COMMAND_ACK": _check_ack,
    "PARAM_VALUE": _check_param,
}


def check_message(msg: Any) -> str | None:
    """Why a message the bridge reads cannot be used (a NaN or infinite float, a value out of
    its field's physical range, an unknown enum value), or None when it can. Messages the
    bridge does not interpret always pass (their NaNs are the MAVLink spec's "unknown", e.g.
    HOME_POSITION's q). The link drops and counts what fails (``LinkStats.invalid``); the
    tracker checks again, so a tlog replay is held to the same rules."""
    check = _CHECKS.get(msg.get_type())
    return None if check is None else check(msg)


@dataclass(frozen=True)
class VehicleState:
    """One vehicle's latest telemetry, in the local frame.

    Attributes:
        sysid: MAVLink system id.
        t_s: host time the newest position arrived (monotonic s live, Unix s in replays).
        time_boot_s: the vehicle's clock at that position (GLOBAL_POSITION_INT.time_boot_ms), s.
        north_m, east_m, up_m: position in the local tangent plane, m.
        lat_deg, lon_deg, alt_m: geodetic position, alt above mean sea level, m.
        heading_rad: heading (ATTITUDE yaw), clockwise from north, [0, 2 pi).
        course_rad: ground-track direction from the NED velocity, [0, 2 pi) (nan below
            0.1 m/s ground speed, where it is undefined).
        airspeed_mps: true airspeed, m/s (nan before the first VFR_HUD).
        groundspeed_mps: horizontal ground speed, m/s.
        climb_mps: vertical speed, positive up, m/s.
        velocity_ned_mps: (north, east, down) ground velocity, m/s.
        roll_rad, pitch_rad: attitude, rad.
        turn_rate_rps: heading rate from the body rates, rad/s, positive right.
        alpha_rad: angle of attack when the vehicle reports AOA_SSA, else nan.
        armed: armed flag of the last HEARTBEAT.
        mode: flight mode name (e.g. 'GUIDED', 'OFFBOARD').
        custom_mode: raw HEARTBEAT custom_mode.
        autopilot: HEARTBEAT autopilot (3 ArduPilot, 12 PX4).
        throttle: VFR_HUD throttle, 0..1 (nan when unknown).
    """

    sysid: int
    t_s: float
    time_boot_s: float
    north_m: float
    east_m: float
    up_m: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    heading_rad: float
    course_rad: float
    airspeed_mps: float
    groundspeed_mps: float
    climb_mps: float
    velocity_ned_mps: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    turn_rate_rps: float
    alpha_rad: float
    armed: bool
    mode: str
    custom_mode: int
    autopilot: int
    throttle: float


class TelemetryTracker:
    """Latest telemetry of one vehicle, updated message by message.

    Args:
        sysid: the vehicle's system id (messages from others are ignored).
        frame: the mission's local frame.
        airspeed_is_eas: VFR_HUD airspeed is equivalent airspeed (ArduPlane) -> convert.
    """

    def __init__(self, sysid: int, frame: LocalFrame, airspeed_is_eas: bool = True) -> None:
        self.sysid = sysid
        self.frame = frame
        self.airspeed_is_eas = airspeed_is_eas
        self.gpi: Any = None
        self.att: Any = None
        self.hud: Any = None
        self.hb: Any = None
        self.aoa: Any = None
        self.sys_status: Any = None
        self.wind: Any = None
        self.t_pos: float | None = None
        self.t_att: float | None = None
        self.t_any: float | None = None
        self.n_pos = 0
        #: messages dropped whole because :func:`check_message` refused them
        self.rejected = 0
        self._version = 0
        self._cache: tuple[int, VehicleState] | None = None

    def update(self, msg: Any, t_s: float) -> bool:
        """Fold in one message received at ``t_s``; True when it was a position update."""
        if msg.get_srcSystem() != self.sysid:
            return False
        if check_message(msg) is not None:
            self.rejected += 1  # never half-applied: the last valid message stays
            return False
        mt = msg.get_type()
        if mt == "HEARTBEAT":
            if msg.get_srcComponent() != 1:
                return False
            self.hb = msg
        elif mt == "GLOBAL_POSITION_INT":
            self.gpi = msg
            self.t_pos = t_s
            self.n_pos += 1
        elif mt == "ATTITUDE":
            self.att = msg
            self.t_att = t_s
        elif mt == "VFR_HUD":
            self.hud = msg
        elif mt == "AOA_SSA":
            self.aoa = msg
        elif mt == "SYS_STATUS":
            self.sys_status = msg
        elif mt == "WIND":
            self.wind = msg
        else:
            return False
        self.t_any = t_s
        self._version += 1
        return mt == "GLOBAL_POSITION_INT"

    def wind_ne(self) -> tuple[float, float]:
        """Wind the vehicle estimates, (north, east) towards, m/s ((nan, nan) when unknown).

        ArduPilot's WIND.direction is where the wind comes from, degrees.
        """
        w = self.wind
        if w is None:
            return math.nan, math.nan
        d = math.radians(w.direction)
        return -w.speed * math.cos(d), -w.speed * math.sin(d)

    def airspeed_tas(self) -> float:
        """Latest true airspeed, m/s (nan before VFR_HUD); cheap (no geodesy), for hot paths."""
        h, g = self.hud, self.gpi
        if h is None:
            return math.nan
        v = float(h.airspeed)
        if self.airspeed_is_eas:
            v = eas_to_tas(v, g.alt * 1e-3 if g is not None else self.frame.alt_m)
        return v

    def alt_amsl(self) -> float:
        """Latest altitude above mean sea level, m (the origin's before any position)."""
        g = self.gpi
        return g.alt * 1e-3 if g is not None else self.frame.alt_m

    def local_ne(self) -> tuple[float, float]:
        """Recent local (north, east), m ((0, 0) before any position): the last computed state,
        possibly one sample old, so hot paths never pay for the geodesy."""
        cached = self._cache
        st = cached[1] if cached is not None else self.state()
        return (st.north_m, st.east_m) if st is not None else (0.0, 0.0)

    @property
    def ready(self) -> bool:
        """True once a position has arrived."""
        return self.gpi is not None

    def state(self) -> VehicleState | None:
        """The current :class:`VehicleState` (None before the first GLOBAL_POSITION_INT)."""
        version = self._version
        cached = self._cache
        if cached is not None and cached[0] == version:
            return cached[1]
        g = self.gpi
        if g is None:
            return None
        lat, lon, alt = g.lat * 1e-7, g.lon * 1e-7, g.alt * 1e-3
        n, e, u = self.frame.fast.to_local(lat, lon, alt)
        vn, ve, vd = g.vx * 0.01, g.vy * 0.01, g.vz * 0.01
        gs = math.hypot(vn, ve)
        course = float(wrap_2pi(math.atan2(ve, vn))) if gs > 0.1 else math.nan
        a = self.att
        if a is not None:
            heading = float(wrap_2pi(a.yaw))
            roll, pitch = float(a.roll), float(a.pitch)
            # Euler kinematics: psi_dot = (q sin(phi) + r cos(phi)) / cos(theta)
            c = math.cos(pitch)
            # at +-90 deg pitch the heading rate is undefined: the body yaw rate stands in
            turn = (
                (a.pitchspeed * math.sin(roll) + a.yawspeed * math.cos(roll)) / c
                if abs(c) > 1e-3
                else float(a.yawspeed)
            )
        else:
            heading = math.radians(g.hdg * 0.01) if g.hdg != 65535 else course
            roll = pitch = turn = math.nan
        h = self.hud
        if h is not None:
            v = float(h.airspeed)
            if self.airspeed_is_eas:
                v = eas_to_tas(v, alt)
            throttle = h.throttle * 0.01
        else:
            v = throttle = math.nan
        hb = self.hb
        if hb is not None:
            armed = bool(hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            mode = autopilot_for(hb.autopilot).mode_name(hb.custom_mode)
            cm, ap = int(hb.custom_mode), int(hb.autopilot)
        else:
            armed, mode, cm, ap = False, "", -1, 0
        alpha = math.radians(self.aoa.AOA) if self.aoa is not None else math.nan
        st = VehicleState(
            sysid=self.sysid,
            t_s=float(self.t_pos or 0.0),
            time_boot_s=g.time_boot_ms * 1e-3,
            north_m=n,
            east_m=e,
            up_m=u,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            heading_rad=heading,
            course_rad=course,
            airspeed_mps=v,
            groundspeed_mps=gs,
            climb_mps=-vd,
            velocity_ned_mps=(vn, ve, vd),
            roll_rad=roll,
            pitch_rad=pitch,
            turn_rate_rps=float(turn),
            alpha_rad=alpha,
            armed=armed,
            mode=mode,
            custom_mode=cm,
            autopilot=ap,
            throttle=throttle,
        )
        self._cache = (version, st)  # tagged: an update racing this call invalidates it
        return st
