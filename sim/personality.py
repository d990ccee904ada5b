"""Autopilot personalities: what a SITL vehicle means by modes, commands and parameters.

The MAVLink endpoint (:mod:`sim.endpoint`) owns transport, signing, telemetry rates and the
parameter and mission protocols; everything that differs between autopilots lives behind
:class:`Personality` (the skybrush-server idea of one driver per autopilot flavour):

* ``autopilot`` (MAV_AUTOPILOT_*), :meth:`Personality.heartbeat` (base_mode, custom_mode,
  system_status) and :meth:`Personality.mode_name`;
* :attr:`Personality.params`: the parameter table (name -> value), :meth:`param_type`,
  :meth:`param_names` (the order PARAM_REQUEST_LIST reports);
* :meth:`Personality.command` handles a COMMAND_LONG/COMMAND_INT and returns a MAV_RESULT, or
  None when the personality does not know the command (the endpoint answers UNSUPPORTED);
* :meth:`Personality.message` handles other incoming messages (SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_GLOBAL_INT, HEARTBEAT of the ground station, RADIO_STATUS, ...);
* :meth:`Personality.update` runs the navigation layer (10 Hz of simulation time): it reads the
  flown state and writes inner-loop targets into the :class:`~sim.vehicle.JsbsimVehicle`;
* :meth:`Personality.nav` reports what NAV_CONTROLLER_OUTPUT / POSITION_TARGET_GLOBAL_INT show;
* :meth:`Personality.pop_statustexts` drains (severity, text) messages to send;
* the mission store (``supports_mission``, :meth:`mission_item`, :meth:`mission_replace`, ...)
  behind the endpoint's mission protocol, and what SYS_STATUS, AUTOPILOT_VERSION, GPS_RAW_INT
  and HOME_POSITION say (:meth:`sys_status_sensors`, :meth:`autopilot_version`).

Times are simulation seconds (the endpoint passes its vehicle's clock), so a run is
deterministic however fast it goes.

:class:`ArduPlane` follows ArduPlane 4.7 as measured against the real ArduPlane SITL binary
(``tests/real_autopilot/test_conformance_ardupilot.py`` runs the same exchanges against both;
``sim/README.md`` lists what still differs and why); :class:`Px4` is a fixed-wing PX4 with
OFFBOARD by SET_ATTITUDE_TARGET and COM_OF_LOSS_T.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, field
from typing import ClassVar

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.core.atmosphere import eas_to_tas, tas_to_eas
from planner.core.envelope import G0_MPS2, Envelope
from planner.core.frames import wrap_pi
from sim.arduplane_params import load_table
from sim.vehicle import FlownState, JsbsimVehicle

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMP_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = mavlink.MAV_RESULT_DENIED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FAILED = mavlink.MAV_RESULT_FAILED

_ABSOLUTE_FRAMES = frozenset({mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT})
_RELATIVE_FRAMES = frozenset(
    {
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
        mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)

#: ArduPlane's magic param2 of MAV_CMD_COMPONENT_ARM_DISARM that forces a disarm in flight
FORCE_DISARM_MAGIC = 21196.0


def finite(*xs: float) -> bool:
    """True when every value is a finite number (MAVLink floats may carry NaN or inf)."""
    return all(math.isfinite(x) for x in xs)


def as_int(x: float, lo: int, hi: int) -> int | None:
    """A MAVLink float field read as an integer: ``x`` truncated toward zero (as ArduPilot's
    casts do) when it is finite and within [lo, hi], else None (the caller refuses)."""
    if not math.isfinite(x) or not lo <= x <= hi:
        return None
    return int(x)


def valid_quaternion(q: tuple[float, ...]) -> tuple[float, float, float, float] | None:
    """SET_ATTITUDE_TARGET's (w, x, y, z), normalised, or None when it is not a rotation
    (a non-finite component, or a norm far from 1: a NaN quaternion must never become a bank)."""
    if len(q) != 4 or not finite(*q):
        return None
    n = math.sqrt(sum(c * c for c in q))
    if not 0.5 <= n <= 1.5:
        return None
    return q[0] / n, q[1] / n, q[2] / n, q[3] / n


#: accepted PARAM_SET ranges of the ArduPlane parameters that act in our SITL (ArduPilot's own
#: @Range where it has one, else what keeps the simulation sane); a PARAM_SET outside is refused
ARDUPLANE_PARAM_LIMITS: dict[str, tuple[float, float]] = {
    "AIRSPEED_MIN": (5.0, 100.0),
    "AIRSPEED_MAX": (5.0, 200.0),
    "AIRSPEED_CRUISE": (5.0, 200.0),
    "ROLL_LIMIT_DEG": (0.0, 90.0),
    "PTCH_LIM_MAX_DEG": (0.0, 90.0),
    "PTCH_LIM_MIN_DEG": (-90.0, 0.0),
    "WP_RADIUS": (1.0, 32767.0),
    "RTL_ALTITUDE": (-1.0, 10000.0),
    "TKOFF_ALT": (0.0, 10000.0),
    "LEVEL_ROLL_LIMIT": (0.0, 45.0),
    "AUTOLAND_WP_ALT": (0.0, 10000.0),
    "MIN_GROUNDSPEED": (0.0, 100.0),
    "TRIM_THROTTLE": (0.0, 100.0),
    "SCHED_LOOP_RATE": (50.0, 400.0),
    "MAV_GCS_SYSID": (1.0, 255.0),
    "FS_LONG_TIMEOUT": (1.0, 300.0),
    "FS_SHORT_TIMEOUT": (0.1, 100.0),
}
#: the same for PX4 (its FW_* airspeeds, roll limit, loiter radius, offboard loss timeout)
PX4_PARAM_LIMITS: dict[str, tuple[float, float]] = {
    "COM_OF_LOSS_T": (0.0, 60.0),
    "FW_AIRSPD_MIN": (0.5, 100.0),
    "FW_AIRSPD_MAX": (0.5, 200.0),
    "FW_AIRSPD_TRIM": (0.5, 200.0),
    "FW_R_LIM": (35.0, 90.0),
    "NAV_LOITER_RAD": (25.0, 1000.0),
}


def euler_from_quaternion(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(w, x, y, z) -> (roll, pitch, yaw) rad, aerospace ZYX convention."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT, normalised.

    Attributes:
        command: MAV_CMD id.
        params: param1..param4.
        x, y: COMMAND_INT x/y (degE7 as float) or COMMAND_LONG param5/param6.
        z: COMMAND_INT z or COMMAND_LONG param7.
        frame: MAV_FRAME of a COMMAND_INT, -1 for COMMAND_LONG.
        is_int: True for COMMAND_INT.
    """

    command: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    frame: int
    is_int: bool

    @property
    def lat_lon_deg(self) -> tuple[float, float]:
        """(lat, lon) of the command's position, deg (COMMAND_INT carries degE7)."""
        if self.is_int:
            return self.x * 1e-7, self.y * 1e-7
        return self.x, self.y

    @property
    def alt_frame(self) -> int:
        """MAV_FRAME of ``z``: a COMMAND_INT's own; a COMMAND_LONG's altitude is relative to
        home (ArduPilot converts COMMAND_LONG to COMMAND_INT with that frame)."""
        return self.frame if self.is_int else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT


class Guidance:
    """Lateral guidance shared by the personalities: loiter circles and course hold."""

    def __init__(self, vehicle: JsbsimVehicle) -> None:
        self.vehicle = vehicle

    def loiter(
        self,
        s: FlownState,
        center_ne: tuple[float, float],
        radius_m: float,
        ccw: bool,
        bank_limit_rad: float,
    ) -> float:
        """Command a turn rate that converges on a circle; returns the bearing to the centre.

        Vector-field orbit guidance (Beard and McLain, Small Unmanned Aircraft, ch. 10): desired
        course chi = gamma + lam*(pi/2 + atan(k (d - R)/R)), gamma the bearing from the centre.
        A radius tighter than the bank limit allows settles on the tightest feasible circle.
        """
        lam = -1.0 if ccw else 1.0
        dn, de = s.north_m - center_ne[0], s.east_m - center_ne[1]
        d = math.hypot(dn, de)
        gamma = math.atan2(de, dn)
        r = max(radius_m, 1.0)
        chi_c = gamma + lam * (math.pi / 2 + math.atan(2.0 * (d - r) / r))
        vg = max(s.groundspeed_mps, 1.0)
        ff = lam * vg / r if d < 2 * r else 0.0
        self.course(s, chi_c, bank_limit_rad, feedforward_rps=ff)
        return math.atan2(-de, -dn)

    def course(
        self, s: FlownState, chi_c: float, bank_limit_rad: float, feedforward_rps: float = 0.0
    ) -> None:
        """Command a turn rate that steers the course over ground to ``chi_c`` (rad)."""
        v = max(s.airspeed_mps, 1.0)
        w_max = G0_MPS2 * math.tan(bank_limit_rad) / v
        w = feedforward_rps + 0.4 * float(wrap_pi(chi_c - s.course_rad))
        self.vehicle.bank_limit_rad = bank_limit_rad
        self.vehicle.set_targets(turn_rate_rps=max(-w_max, min(w_max, w)))


@dataclass
class NavReport:
    """What the navigation layer is doing (for NAV_CONTROLLER_OUTPUT and POSITION_TARGET_*).

    Attributes:
        nav_roll_rad, nav_pitch_rad: commanded attitude, rad.
        nav_bearing_rad: bearing the controller steers to, rad.
        target_bearing_rad: bearing to the target point, rad.
        wp_dist_m: distance to the target point, m.
        alt_error_m: target altitude minus altitude, m.
        aspd_error_mps: target airspeed minus airspeed, m/s.
        xtrack_error_m: cross-track error (loiter: distance to the centre minus the radius), m.
        target_lat_deg, target_lon_deg, target_alt_m: target point (AMSL).
    """

    nav_roll_rad: float = 0.0
    nav_pitch_rad: float = 0.0
    nav_bearing_rad: float = 0.0
    target_bearing_rad: float = 0.0
    wp_dist_m: float = 0.0
    alt_error_m: float = 0.0
    aspd_error_mps: float = 0.0
    xtrack_error_m: float = 0.0
    target_lat_deg: float = 0.0
    target_lon_deg: float = 0.0
    target_alt_m: float = 0.0


@dataclass(frozen=True)
class MissionItem:
    """One mission item as the mission protocol carries it (MISSION_ITEM_INT fields).

    Attributes:
        seq: index in the mission (0 = home, as ArduPilot stores it).
        frame: MAV_FRAME of the position.
        command: MAV_CMD id.
        current, autocontinue: the protocol's flags.
        params: param1..param4.
        x, y: latitude / longitude, degE7 (or the command's own integer params).
        z: altitude in ``frame``, m (or the command's own param7).
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@dataclass
class MissionStatus:
    """What MISSION_CURRENT reports.

    Attributes:
        seq: current item.
        total: items excluding home.
        state: MISSION_STATE (1 no mission, 2 not started, 3 active, 4 paused, 5 complete).
        in_mission_mode: 1 while the vehicle flies the mission (AUTO), else 0.
    """

    seq: int
    total: int
    state: int
    in_mission_mode: int


@dataclass
class AutopilotVersion:
    """AUTOPILOT_VERSION fields (see the MAVLink message).

    Attributes:
        capabilities: MAV_PROTOCOL_CAPABILITY bits.
        flight_sw_version: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE.
        flight_custom_version: 8 bytes (ArduPilot: the git hash's first 8 hex digits).
        uid2: 18 bytes of unique id.
    """

    capabilities: int
    flight_sw_version: int = 0
    flight_custom_version: bytes = bytes(8)
    uid2: bytes = field(default=bytes(18))


class Personality:
    """Base class: arming, parameters and the hooks the endpoint calls (see module doc)."""

    autopilot: int = mavlink.MAV_AUTOPILOT_GENERIC
    name = "generic"
    #: the mission protocol is answered (MISSION_REQUEST_LIST, upload, MISSION_CURRENT)
    supports_mission = False
    #: GPS_RAW_INT.fix_type reported
    gps_fix_type = mavlink.GPS_FIX_TYPE_3D_FIX
    #: EKF_STATUS_REPORT (an ArduPilot message) is streamed
    sends_ekf_status = False
    #: NAV_CONTROLLER_OUTPUT.aspd_error = aspd_error_mps * this (ArduPilot sends cm/s)
    aspd_error_scale = 1.0

    def __init__(
        self,
        vehicle: JsbsimVehicle,
        sysid: int,
        envelope: Envelope,
        cruise_mps: float,
        home: tuple[float, float, float],
    ) -> None:
        self.vehicle = vehicle
        self.sysid = sysid
        self.envelope = envelope
        self.cruise_mps = cruise_mps
        #: home (lat_deg, lon_deg, alt_m AMSL): GLOBAL_RELATIVE_ALT frames are relative to it
        self.home = home
        self.armed = True
        self.guidance = Guidance(vehicle)
        self.params: dict[str, float] = {}
        self._int_params: set[str] = set()
        self._texts: list[tuple[int, str]] = []
        #: messages refused because a field they use was NaN, infinite or out of range
        self.invalid = 0
        self.nav_report = NavReport()
        self.last_state: FlownState | None = None

    # --- parameters ------------------------------------------------------------------------
    def param_type(self, name: str) -> int:
        """MAV_PARAM_TYPE of parameter ``name``."""
        if name in self._int_params:
            return mavlink.MAV_PARAM_TYPE_INT32
        return mavlink.MAV_PARAM_TYPE_REAL32

    def param_wire_value(self, name: str) -> float:
        """The float carried in PARAM_VALUE (ArduPilot: value cast to float)."""
        return float(self.params[name])

    def param_from_wire(self, name: str, value: float, ptype: int) -> float:
        """Inverse of :meth:`param_wire_value`."""
        return float(round(value)) if name in self._int_params else float(value)

    #: PARAM_SET ranges of parameters with an effect (name -> (lo, hi)); others: any finite
    param_limits: ClassVar[dict[str, tuple[float, float]]] = {}

    def param_ok(self, name: str, value: float) -> bool:
        """Whether a PARAM_SET of ``value`` (already decoded by :meth:`param_from_wire`) may be
        applied: finite (ArduPilot ignores NaN and inf sets) and inside ``param_limits``."""
        if name not in self.params or not math.isfinite(value):
            return False
        lo, hi = self.param_limits.get(name, (-math.inf, math.inf))
        return lo <= value <= hi

    def set_param(self, name: str, value: float) -> bool:
        """Set a known parameter (False when unknown); subclasses apply side effects."""
        if name not in self.params:
            return False
        self.params[name] = value
        return True

    def param_names(self) -> list[str]:
        """Parameter names in PARAM_REQUEST_LIST order (their indices on the wire)."""
        return sorted(self.params)

    def param_reply_index(self, index: int, by_name: bool) -> int:
        """param_index of a PARAM_VALUE answering a read by name or a PARAM_SET (``by_name``)
        or by index / in a list; PX4 always reports the index."""
        return index

    # --- hooks -------------------------------------------------------------------------------
    def heartbeat(self) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status) for HEARTBEAT."""
        raise NotImplementedError

    def mode_name(self) -> str:
        """Human-readable flight mode."""
        raise NotImplementedError

    #: the mode (as :meth:`mode_name` spells it) that reads the most GCS input, one
    #: DO_SET_MODE away (ArduPlane: GUIDED; PX4: AUTO.LOITER, where DO_REPOSITION applies)
    input_mode: ClassVar[str] = ""

    @classmethod
    def mode_names(cls) -> frozenset[str]:
        """Every mode name the personality flies (as :meth:`mode_name` spells them)."""
        return frozenset()

    @classmethod
    def mode_params(cls, name: str) -> tuple[int, int, int]:
        """DO_SET_MODE p1..p3 (base_mode, custom mode, sub mode) selecting mode ``name``
        (KeyError for a mode the personality does not fly)."""
        raise KeyError(f"{cls.name} has no mode {name!r}")

    def command(self, cmd: Command, now: float) -> int | None:
        """Handle a command; MAV_RESULT, or None if unknown (-> UNSUPPORTED)."""
        raise NotImplementedError

    def message(self, msg: mavlink.MAVLink_message, now: float) -> None:
        """Handle a non-command message."""

    def update(self, s: FlownState, now: float) -> None:
        """Navigation step (10 Hz): write inner-loop targets from the mode and targets."""
        raise NotImplementedError

    def set_mode_message(self, msg: mavlink.MAVLink_message, now: float) -> int | None:
        """SET_MODE (11): the MAV_RESULT to acknowledge with COMMAND_ACK(11), None: no ACK."""
        return UNSUPPORTED

    def nav(self) -> NavReport | None:
        """The latest navigation report (None: NAV_CONTROLLER_OUTPUT and POSITION_TARGET_* are
        not sent in this mode)."""
        return self.nav_report

    def sys_status_sensors(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, health) sensor bits."""
        bits = (
            mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_PREARM_CHECK
        )
        return bits, bits, bits

    def autopilot_version(self) -> AutopilotVersion:
        """What AUTOPILOT_VERSION reports."""
        return AutopilotVersion(
            mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        )

    def pop_reached(self) -> list[int]:
        """Drain the mission items reached since the last call (MISSION_ITEM_REACHED)."""
        return []

    # --- mission store (when ``supports_mission``) -----------------------------------------
    def mission_count(self) -> int:
        """Items on the vehicle, home (item 0) included."""
        raise NotImplementedError

    def mission_item(self, seq: int) -> MissionItem:
        """Item ``seq`` (0 = home)."""
        raise NotImplementedError

    def mission_replace(self, items: list[MissionItem], now: float) -> None:
        """Store an uploaded mission (``items[0]`` is the GCS's idea of home)."""
        raise NotImplementedError

    def mission_clear(self, now: float) -> bool:
        """Delete the mission; False when it cannot be (it is being flown)."""
        raise NotImplementedError

    def mission_set_current(self, seq: int, now: float) -> bool:
        """Make ``seq`` the current item (jump to it when flying the mission)."""
        raise NotImplementedError

    def mission_status(self) -> MissionStatus:
        """What MISSION_CURRENT reports."""
        raise NotImplementedError

    def mission_guided_item(self, item: MissionItem, now: float) -> int:
        """A MISSION_ITEM outside an upload with current = 2 (go there in GUIDED) or 3 (change
        altitude); the MAV_MISSION_RESULT to acknowledge."""
        return mavlink.MAV_MISSION_UNSUPPORTED

    def reported_airspeed(self, s: FlownState) -> float:
        """The airspeed VFR_HUD carries, m/s (true airspeed unless the autopilot says else)."""
        return s.airspeed_mps

    def text(self, severity: int, msg: str) -> None:
        """Queue a STATUSTEXT."""
        self._texts.append((severity, msg[:50]))

    def pop_statustexts(self) -> list[tuple[int, str]]:
        """Drain queued STATUSTEXTs."""
        out, self._texts = self._texts, []
        return out

    # --- shared helpers ----------------------------------------------------------------------
    def _local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        n, e, _ = self.vehicle.origin.fast.to_local(lat_deg, lon_deg, self.vehicle.origin.alt_m)
        return n, e

    def _geodetic(self, north_m: float, east_m: float, alt_m: float) -> tuple[float, float]:
        lat, lon, _ = self.vehicle.origin.fast.to_geodetic(north_m, east_m, 0.0)
        return lat, lon

    def _cmd_alt_amsl(self, z: float, frame: int) -> float | None:
        """Altitude AMSL of a command's z in ``frame`` (None: frame not supported).

        Terrain frames use flat terrain at the home altitude (the mission origin).
        """
        if frame in _ABSOLUTE_FRAMES:
            return z
        if frame in _RELATIVE_FRAMES:
            return z + self.home[2]
        return None


# ==================================================================================== ArduPlane
# ArduPlane custom modes (ArduPlane/mode.h), numbered as pymavlink's mavutil.mode_mapping_apm
_APM = {name: number for number, name in mavutil.mode_mapping_apm.items()}
_PILOT_MODES = ("MANUAL", "CIRCLE", "STABILIZE", "TRAINING", "ACRO", "FBWA", "FBWB", "CRUISE")
MANUAL, CIRCLE, STABILIZE, TRAINING, ACRO, FBWA, FBWB, CRUISE = (_APM[n] for n in _PILOT_MODES)
AUTOTUNE, AUTO, RTL, LOITER, TAKEOFF, AVOID_ADSB, GUIDED = (
    _APM[n] for n in ("AUTOTUNE", "AUTO", "RTL", "LOITER", "TAKEOFF", "AVOID_ADSB", "GUIDED")
)
LOITER_ALT_QLAND, AUTOLAND = _APM["LOITERALTQLAND"], _APM["AUTOLAND"]
#: the modes the SITL's ArduPlane flies
_SITL_MODES = frozenset(
    {MANUAL, CIRCLE, STABILIZE, TRAINING, ACRO, FBWA, FBWB, CRUISE, AUTOTUNE, AUTO, RTL}
    | {LOITER, TAKEOFF, AVOID_ADSB, GUIDED, LOITER_ALT_QLAND, AUTOLAND}
)

#: ModeGuided::update: a SET_ATTITUDE_TARGET axis holds 3000 ms after its last message (a
#: hard-coded constant: ArduPlane has no GUIDED_TIMEOUT parameter)
OVERRIDE_S = 3.0
#: Q_RTL_ALT's default: LOITER_ALT_QLAND descends to it (the Q_ parameters are hidden while
#: Q_ENABLE = 0, so it is not in the table)
Q_RTL_ALT_M = 15.0
#: what HEARTBEAT.system_status calls a vehicle in the air (ArduPlane's is_flying())
_FLYING_MPS = 5.0
#: MAV_PROTOCOL_CAPABILITY bits we honour (the real ArduPlane adds FTP, TERRAIN,
#: COMPASS_CALIBRATION, MISSION_FENCE and MISSION_RALLY, which our SITL does not implement)
_ARDUPLANE_CAPS = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
#: SYS_STATUS bits of the real ArduPlane SITL flying armed (measured): gyro, accel, mag, baro,
#: airspeed, GPS, rate/attitude/yaw/altitude/position control, motors, RC, AHRS, terrain,
#: logging, battery, pre-arm (terrain data is "present" but not healthy, geofence "healthy")
_SENSORS_PRESENT = 0x1361FC3F
_SENSORS_HEALTH = 0x1331FC3F
_INT_RANGE = {
    mavlink.MAV_PARAM_TYPE_INT8: (-128, 127),
    mavlink.MAV_PARAM_TYPE_INT16: (-32768, 32767),
    mavlink.MAV_PARAM_TYPE_INT32: (-(2**31), 2**31 - 1),
}
#: mission commands AP_Mission stores with a location (their x/y are degE7 lat/lon)
LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 179, 189, 195, 201})
#: AP_Mission reports the non-INT frame numbers (it stores relative/terrain flags)
_STORED_FRAME = {
    mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
#: navigation commands the SITL flies in AUTO (others are skipped)
_NAV_FLOWN = frozenset({16, 17, 18, 19, 20, 22})
#: AP_Mission's short command names in "Mission: N <name>"
_CMD_NAMES = {
    16: "WP",
    17: "LoitUnlim",
    18: "LoitTurns",
    19: "LoitTime",
    20: "RTL",
    21: "Land",
    22: "Takeoff",
    177: "Jump",
    178: "ChangeSpeed",
    189: "LandStart",
}


class ArduPlane(Personality):
    """ArduPlane 4.7 semantics for a vehicle flying in the air (checked against the real SITL).

    Modes without pilot sticks (MANUAL, STABILIZE, TRAINING, FBWA, FBWB, CRUISE, AUTOTUNE) hold
    wings level at the altitude and AIRSPEED_CRUISE of mode entry; ACRO holds the bank angle of
    entry instead. CIRCLE holds the bank for WP_LOITER_RAD. LOITER, TAKEOFF above TKOFF_ALT,
    AVOID_ADSB (no traffic) and LOITER_ALT_QLAND circle the entry point (TAKEOFF below
    TKOFF_ALT climbs to it first; LOITER_ALT_QLAND descends to Q_RTL_ALT). RTL loiters about home
    at RTL_ALTITUDE; AUTOLAND flies home descending to AUTOLAND_WP_ALT and circles there (no
    touchdown). AUTO flies the uploaded mission (NAV_WAYPOINT, NAV_LOITER_UNLIM/TURNS/TIME,
    NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, DO_JUMP, DO_CHANGE_SPEED); without one it says "Mission
    complete, changing mode to RTL".

    GUIDED (ModeGuided, GCS_MAVLINK_Plane): a SET_ATTITUDE_TARGET roll younger than 3 s beats a
    GUIDED_CHANGE_HEADING target, which beats loitering about the guided point; airspeed from
    GUIDED_CHANGE_SPEED (slewed at p3), else DO_CHANGE_SPEED's, else AIRSPEED_CRUISE; altitude:
    once a GUIDED_CHANGE_ALTITUDE is accepted its target rules until the next mode change (so
    DO_REPOSITION's altitude is ignored), reached through an interim target clamped to the
    *current* altitude +- p3 * dt every update (dt = the autopilot's loop period; p3 = 0 reads
    as 1000 m/s), so with p3 > 0 the aircraft barely climbs, as the real one does. Every mode
    change clears the GUIDED targets. The vehicle starts armed in FBWA, straight and level.
    """

    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    name = "ArduPlane"
    supports_mission = True
    gps_fix_type = mavlink.GPS_FIX_TYPE_RTK_FIXED  # what ArduPilot's simulated GPS reports
    sends_ekf_status = True
    aspd_error_scale = 100.0  # GCS_MAVLINK_Plane: "incorrect units; see PR#7933"
    param_limits = ARDUPLANE_PARAM_LIMITS

    #: the modes the SITL flies, named as pymavlink spells them (mavutil.mode_mapping_apm)
    MODES: ClassVar[dict[int, str]] = {m: mavutil.mode_mapping_apm[m] for m in sorted(_SITL_MODES)}
    input_mode = "GUIDED"
    #: Mode::name() where it differs (ArduPilot's own STATUSTEXTs use it)
    AP_NAMES: ClassVar[dict[int, str]] = {
        FBWA: "FLY_BY_WIRE_A",
        FBWB: "FLY_BY_WIRE_B",
        LOITER_ALT_QLAND: "Loiter to QLAND",
    }
    GUIDED = GUIDED
    _LEVEL = frozenset({MANUAL, STABILIZE, TRAINING, FBWA, FBWB, CRUISE, AUTOTUNE})
    #: GCS_MAVLINK_Plane::base_mode(): modes that say MAV_MODE_FLAG_GUIDED_ENABLED
    _GUIDED_FLAG = frozenset(
        {AUTO, RTL, LOITER, AVOID_ADSB, GUIDED, CIRCLE, TAKEOFF, AUTOLAND, LOITER_ALT_QLAND}
    )
    #: Mode::does_auto_throttle(): TECS flies the airspeed (min-groundspeed undershoot applies)
    _AUTO_THROTTLE = frozenset(
        {CIRCLE, FBWB, CRUISE, AUTO, RTL, LOITER, TAKEOFF, AVOID_ADSB, GUIDED}
        | {LOITER_ALT_QLAND, AUTOLAND}
    )
    #: failsafe_long_on_event: modes whose FS_LONG_ACTN 0 ("continue") still means RTL
    _FS_MANUAL = frozenset(
        {MANUAL, STABILIZE, ACRO, FBWA, AUTOTUNE, FBWB, CRUISE, TRAINING, CIRCLE, LOITER, TAKEOFF}
    )

    def __init__(
        self,
        vehicle: JsbsimVehicle,
        sysid: int,
        envelope: Envelope,
        cruise_mps: float,
        home: tuple[float, float, float],
    ) -> None:
        super().__init__(vehicle, sysid, envelope, cruise_mps, home)
        table = load_table()
        self._names = [p.name for p in table]
        self._index = {n: i for i, n in enumerate(self._names)}
        self._types = {p.name: p.ptype for p in table}
        self.params = {p.name: p.value for p in table}
        self._int_params = {p.name for p in table if p.ptype in _INT_RANGE}
        bank_deg = math.degrees(envelope.bank_max_rad)
        # ArduPlane's default WP_LOITER_RAD (60 m, 80 in plane.parm) is tighter than a c172p
        # can fly; default to a circle the envelope allows.
        loiter = max(60.0, round(1.2 * envelope.r_min_m))
        # the mission's vehicle, not ArduPilot's small trainer: AIRSPEED_MIN/MAX are INT16 on
        # the real autopilot, so round outwards (an envelope speed must stay commandable); all
        # three are equivalent airspeeds, as on the real one (the envelope's true airspeeds at
        # the starting altitude, where EAS is the lower)
        alt0 = vehicle.state().alt_m
        self.params.update(
            {
                "MAV_SYSID": float(sysid),
                "AIRSPEED_MIN": float(math.floor(tas_to_eas(envelope.v_min_mps, alt0))),
                "AIRSPEED_MAX": float(math.ceil(tas_to_eas(envelope.v_max_mps, alt0))),
                "AIRSPEED_CRUISE": round(tas_to_eas(cruise_mps, alt0), 2),
                "ROLL_LIMIT_DEG": float(round(bank_deg, 3)),
                "PTCH_LIM_MAX_DEG": 15.0,
                "PTCH_LIM_MIN_DEG": -15.0,
                "WP_LOITER_RAD": float(loiter),
                "TECS_CLMB_MAX": float(envelope.climb_rate_max_mps),
                "TECS_SINK_MAX": float(envelope.climb_rate_max_mps),
            }
        )
        self.vehicle.bank_limit_rad = envelope.bank_max_rad
        self.mode = FBWA
        st = vehicle.state()
        self.last_state = st
        self._hold_alt = st.alt_m
        self._hold_roll = 0.0
        self._hold_course = st.course_rad
        self._center = (st.north_m, st.east_m)
        self._radius = float(loiter)
        self._ccw = False
        self._nav_alt = st.alt_m
        self._climbing = False
        self._guided_center = (st.north_m, st.east_m)
        self._guided_alt = st.alt_m
        self._guided_active_radius = 0.0
        #: the guided loiter's radius: DO_REPOSITION's p3, else WP_LOITER_RAD
        self._guided_radius = self._loiter_rad
        self._guided_ccw = False
        self._reset_guided_state()
        self._speed_c = self._eas(float(self.vehicle.targets["airspeed_mps"]))
        # GCS failsafe: the last HEARTBEAT from MAV_GCS_SYSID (boot counts as one: ArduPlane
        # 4.7 fails safe FS_LONG_TIMEOUT after boot when no GCS ever spoke)
        self._last_gcs_hb = 0.0
        self._last_radio_status: float | None = None
        self._gcs_failsafe = False
        # mission (AP_Mission): items 1..n; item 0 is home, made up on request
        self.mission_items: list[MissionItem] = []
        # home sits in mission storage as item 0 until a MISSION_CLEAR_ALL removes it (measured:
        # MISSION_COUNT is 0 after a clear in flight, 1 before; item 0 still reads as home)
        self._home_stored = True
        self._m_state = "stopped"  # stopped | running | complete
        self._m_nav: int | None = None
        self._m_current = 0
        self._m_jumps: dict[int, int] = {}
        self._m_prev = (st.north_m, st.east_m)
        self._m_target = (st.north_m, st.east_m, st.alt_m)
        self._m_loiter_t0: float | None = None
        self._m_swept = 0.0
        self._m_bearing: float | None = None
        self._auto_begin = False
        self._reached: list[int] = []

    # --- parameters ------------------------------------------------------------------------
    def param_names(self) -> list[str]:
        """The real autopilot's index order."""
        return self._names

    def param_type(self, name: str) -> int:
        """The type the real autopilot reports for ``name``."""
        return self._types.get(name, mavlink.MAV_PARAM_TYPE_REAL32)

    def param_reply_index(self, index: int, by_name: bool) -> int:
        """ArduPilot answers reads by name and PARAM_SETs with param_index 65535 (measured)."""
        return 65535 if by_name else index

    def param_from_wire(self, name: str, value: float, ptype: int) -> float:
        """Integer parameters take the float truncated toward zero, as AP_Param's cast does
        (a PARAM_SET of 85.7 to the INT16 WP_LOITER_RAD reads back 85), within the type."""
        rng = _INT_RANGE.get(self.param_type(name))
        if rng is None:
            return float(value)
        if not math.isfinite(value):
            return self.params[name]
        return float(max(rng[0], min(rng[1], math.trunc(value))))

    def set_param(self, name: str, value: float) -> bool:
        """Set a parameter; ROLL_LIMIT_DEG moves the inner loop's bank limit at once."""
        if not super().set_param(name, value):
            return False
        if name == "ROLL_LIMIT_DEG":
            self.vehicle.bank_limit_rad = math.radians(max(5.0, min(80.0, value)))
        elif name == "WP_LOITER_RAD" and self._guided_active_radius <= 1:
            self._guided_radius = self._loiter_rad
        return True

    @property
    def _roll_limit(self) -> float:
        return math.radians(max(5.0, min(80.0, self.params["ROLL_LIMIT_DEG"])))

    @property
    def _loiter_rad(self) -> float:
        r = abs(self.params["WP_LOITER_RAD"])
        return r if r > 1 else 60.0  # LOITER_RADIUS_DEFAULT

    # --- status ----------------------------------------------------------------------------
    def heartbeat(self) -> tuple[int, int, int]:
        """GCS_MAVLINK_Plane::base_mode(): stabilize everywhere (the training flags are clear
        outside TRAINING), guided for the navigating modes, manual input where stick mixing is
        on (STICK_MIXING 1 by default, so 217 in GUIDED and 209 in FBWA, as measured), armed;
        system_status CRITICAL during a failsafe, ACTIVE while flying."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in self._GUIDED_FLAG:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        mixing = int(self.params.get("STICK_MIXING", 1.0))
        if self.mode in (MANUAL, TRAINING, ACRO) or (
            mixing != 0 and (mixing != 3 or self.mode == AUTO)
        ):
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        s = self.last_state
        if self._gcs_failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        elif self.armed or (s is not None and s.airspeed_mps > _FLYING_MPS):
            status = mavlink.MAV_STATE_ACTIVE
        else:
            status = mavlink.MAV_STATE_STANDBY
        return base, self.mode, status

    def mode_name(self) -> str:
        """The mode's name as pymavlink prints it."""
        return self.MODES.get(self.mode, str(self.mode))

    @classmethod
    def mode_names(cls) -> frozenset[str]:
        """Every mode name the SITL's ArduPlane flies (pymavlink's spelling)."""
        return frozenset(cls.MODES.values())

    @classmethod
    def mode_params(cls, name: str) -> tuple[int, int, int]:
        """DO_SET_MODE p1..p3 for ArduPlane mode ``name``: (custom mode flag, number, 0)."""
        for number, n in cls.MODES.items():
            if n == name:
                return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number, 0
        raise KeyError(f"{cls.name} has no mode {name!r}")

    def _ap_name(self, mode: int) -> str:
        return self.AP_NAMES.get(mode, self.MODES.get(mode, str(mode)))

    def sys_status_sensors(self) -> tuple[int, int, int]:
        """The real ArduPlane SITL's bits in flight (present = enabled)."""
        return _SENSORS_PRESENT, _SENSORS_PRESENT, _SENSORS_HEALTH

    def autopilot_version(self) -> AutopilotVersion:
        """ArduPlane 4.7.0 (FIRMWARE_VERSION_TYPE_DEV, as the reference binary reports) with the
        capabilities our SITL honours; custom version = a made-up 8-digit hash, uid2 names us."""
        tag = f"{zlib.crc32(b'skyform-sitl'):08x}".encode()
        uid = f"skyform-sitl-{self.sysid}".encode()[:18]
        return AutopilotVersion(
            _ARDUPLANE_CAPS,
            (4 << 24) | (7 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV,
            tag,
            uid + bytes(18 - len(uid)),
        )

    def nav(self) -> NavReport | None:
        """No navigation report in MANUAL (GCS_MAVLINK_Plane::send_nav_controller_output)."""
        return None if self.mode == MANUAL else self.nav_report

    def pop_reached(self) -> list[int]:
        """Mission items reached since the last call."""
        out, self._reached = self._reached, []
        return out

    # --- modes -----------------------------------------------------------------------------
    def _reset_guided_state(self) -> None:
        # Mode::enter() clears the external guidance of every kind on any mode change
        self._target_speed: float | None = None
        self._speed_accel = 1000.0
        self._galt: tuple[float, float] | None = None  # GUIDED_CHANGE_ALTITUDE (AMSL, rate)
        self._heading_type: int | None = None
        self._target_heading = 0.0
        self._heading_accel = 0.0
        self._forced_roll: float | None = None
        self._forced_roll_t = -math.inf
        self._forced_pitch: float | None = None
        self._forced_pitch_t = -math.inf
        self._forced_thr: float | None = None
        self._forced_thr_t = -math.inf
        self._new_airspeed: float | None = None  # DO_CHANGE_SPEED (new_airspeed_cm)

    def set_mode(self, mode: int, now: float) -> bool:
        """Change flight mode like Plane::set_mode (False for modes this build refuses)."""
        if mode not in self.MODES:
            return False
        if mode == self.mode:
            return True  # ArduPlane does not re-enter the mode it is in
        st = self.vehicle.state()
        if self.mode == AUTO and self._m_state == "running":
            self._m_state = "stopped"  # left mid-mission: MISSION_CURRENT says paused
        if self.mode == AUTOTUNE:
            self.text(mavlink.MAV_SEVERITY_INFO, "Stopped autotune")
        self.mode = mode
        self._reset_guided_state()
        self._hold_alt = st.alt_m
        self._hold_roll = st.roll_rad
        self._hold_course = st.course_rad
        self._nav_alt = st.alt_m
        self._speed_c = self._eas(float(self.vehicle.targets["airspeed_mps"]))
        self._center = (st.north_m, st.east_m)
        self._radius = self._loiter_rad
        self._ccw = self.params["WP_LOITER_RAD"] < 0
        self._climbing = False
        if mode in (GUIDED, AVOID_ADSB):  # ModeGuided::_enter: loiter at the current location
            self._guided_center = (st.north_m, st.east_m)
            self._guided_alt = st.alt_m
            self._guided_active_radius = 0.0
            self._guided_radius = self._loiter_rad
            self._guided_ccw = self._ccw
        elif mode == TAKEOFF:
            want = self.home[2] + self.params["TKOFF_ALT"]
            if st.alt_m >= want:
                self.text(mavlink.MAV_SEVERITY_INFO, "Above TKOFF alt - loitering")
            else:
                self._climbing, self._nav_alt = True, want
                self.text(mavlink.MAV_SEVERITY_INFO, f"Takeoff to {want - self.home[2]:.0f}m")
        elif mode == LOITER_ALT_QLAND:
            self._nav_alt = self.home[2] + Q_RTL_ALT_M
        elif mode == AUTOLAND:
            self._center, self._nav_alt = (0.0, 0.0), self.home[2] + self.params["AUTOLAND_WP_ALT"]
        elif mode == RTL:
            self._center, self._nav_alt = (0.0, 0.0), self._rtl_alt(st)
            rr = self.params["RTL_RADIUS"]
            if abs(rr) > 1:
                self._radius, self._ccw = abs(rr), rr < 0
        elif mode == AUTO:
            self._auto_begin = True  # AP_Mission::start_or_resume on the next update
        elif mode == AUTOTUNE:
            self.text(mavlink.MAV_SEVERITY_INFO, "Started autotune")
            self.text(mavlink.MAV_SEVERITY_INFO, "Autotuning roll pitch yaw")
        return True

    def _rtl_alt(self, st: FlownState) -> float:
        rtl = self.params["RTL_ALTITUDE"]
        return st.alt_m if rtl < 0 else self.home[2] + rtl

    # --- commands --------------------------------------------------------------------------
    def command(self, cmd: Command, now: float) -> int | None:
        """GCS_MAVLINK_Plane::handle_command_int_packet and the common handlers it falls back
        on, with the results the real ArduPlane 4.7 SITL answered.

        Every parameter a command reads is checked first (finite, in range, an integer where
        one is meant): a command with a NaN, an infinity or a value out of its field's range
        is DENIED and changes nothing (the real SITL build aborts on NaN instead)."""
        c, p = cmd.command, cmd.params
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            base, mode = as_int(p[0], 0, 255), as_int(p[1], 0, 2**32 - 1)
            if base is None or mode is None:
                return DENIED
            if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return UNSUPPORTED
            return ACCEPTED if self.set_mode(mode, now) else FAILED
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            # arm = 1, disarm = 0 (GCS_MAVLINK::handle_command_component_arm_disarm compares
            # exactly); anything else, or a NaN force code, is refused: never a disarm
            if p[0] not in (0.0, 1.0) or not finite(p[1]):
                return DENIED
            return self._arm(p[0] == 1.0, p[1], now)
        if c == mavlink.MAV_CMD_GUIDED_CHANGE_SPEED:
            return self._change_speed(p)
        if c == mavlink.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            return self._change_alt(cmd)
        if c == mavlink.MAV_CMD_GUIDED_CHANGE_HEADING:
            return self._change_heading(p, now)
        if c == mavlink.MAV_CMD_DO_REPOSITION:
            # 4.7 takes commands that carry a location as COMMAND_INT only
            return self._reposition(cmd, now) if cmd.is_int else UNSUPPORTED
        if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            # only in GUIDED-like modes or AUTO: in failsafe and pilot modes a GCS or companion
            # must not change the speed (handle_command_DO_CHANGE_SPEED)
            if self.mode not in (GUIDED, AVOID_ADSB, AUTO):
                return FAILED
            if as_int(p[0], 0, 255) is None or not finite(p[1], p[2]):
                return DENIED
            return ACCEPTED if self._do_change_speed(p) else FAILED
        if c == mavlink.MAV_CMD_DO_CHANGE_ALTITUDE:
            frame = as_int(p[1], 0, 255)
            if frame is None or not finite(p[0]) or abs(p[0]) > 100_000:
                return DENIED
            alt = self._cmd_alt_amsl(p[0], frame)
            if alt is None:
                return DENIED
            self._change_wp_alt(alt)
            return ACCEPTED
        if c == mavlink.MAV_CMD_NAV_LOITER_UNLIM:
            return ACCEPTED if self.set_mode(LOITER, now) else FAILED
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ACCEPTED if self.set_mode(RTL, now) else FAILED
        if c == mavlink.MAV_CMD_MISSION_START:
            if p[0] or p[1]:  # first/last item not supported (NaN is true, so DENIED too)
                return DENIED
            return ACCEPTED if self.set_mode(AUTO, now) else FAILED
        if c == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = as_int(p[0], 0, 65535)
            if seq is None or not finite(p[1]):
                return DENIED
            if p[1] > 0.5:  # reset the mission: jump counters and the "complete" state
                self._m_jumps.clear()
                if self._m_state == "complete":
                    self._m_state = "stopped"
            return ACCEPTED if self.mission_set_current(seq, now) else FAILED
        if c == mavlink.MAV_CMD_DO_LAND_START:
            seq = next((it.seq for it in self.mission_items if it.command == c), None)
            if seq is None:
                return FAILED  # no landing sequence in the mission
            self._m_state, self._m_nav, self._m_current = "stopped", None, seq
            if self.mode == AUTO:
                self._auto_begin = True
            return ACCEPTED if self.set_mode(AUTO, now) else FAILED
        if c == mavlink.MAV_CMD_DO_FLIGHTTERMINATION:
            return FAILED  # no advanced failsafe / termination configured
        return None

    def _arm(self, arm: bool, p2: float, now: float) -> int:
        if arm:
            if not self.armed:
                self.armed = True
                self.vehicle.set_targets(
                    airspeed_mps=self._tas(self._speed_c), altitude_m=self._hold_alt
                )
                self.text(mavlink.MAV_SEVERITY_INFO, "Arming motors")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        # ArduPlane refuses a disarm while flying unless forced with the magic number
        if abs(p2 - FORCE_DISARM_MAGIC) > 0.5:
            self.text(mavlink.MAV_SEVERITY_WARNING, "Rejecting disarm: flying")
            return FAILED
        self.armed = False
        self.text(mavlink.MAV_SEVERITY_WARNING, "Disarming motors")
        return ACCEPTED

    def _change_speed(self, p: tuple[float, float, float, float]) -> int:
        if self.mode != GUIDED:
            return FAILED
        if p[0] != 0 or not finite(p[1], p[2]):  # only airspeed; a NaN speed or slew refused
            return DENIED
        # ModeGuided::handle_change_airspeed refuses speeds outside the tuning envelope and the
        # command then answers FAILED (ArduPlane 4.6+; 4.3-4.5 answered DENIED)
        if not self.params["AIRSPEED_MIN"] <= p[1] <= self.params["AIRSPEED_MAX"]:
            return FAILED
        self._target_speed = float(p[1])
        self._speed_accel = abs(p[2]) if p[2] != 0 else 1000.0
        return ACCEPTED

    def _do_change_speed(self, p: tuple[float, float, float, float]) -> bool:
        """Plane::do_change_speed: a temporary airspeed (AIRSPEED_CRUISE is not written), -2
        back to cruise; groundspeed writes MIN_GROUNDSPEED; else a throttle writes
        TRIM_THROTTLE; False when nothing applied."""
        kind, speed, thr = as_int(p[0], 0, 255), p[1], p[2]
        if kind is None or not finite(speed, thr):  # mission items reach here unchecked
            return False
        if kind == mavlink.SPEED_TYPE_AIRSPEED:
            if speed == -2.0:
                self._new_airspeed = None
                return True
            if self.params["AIRSPEED_MIN"] <= speed <= self.params["AIRSPEED_MAX"]:
                self._new_airspeed = float(speed)
                self.text(mavlink.MAV_SEVERITY_INFO, f"Set airspeed {int(speed)} m/s")
                return True
        elif kind == mavlink.SPEED_TYPE_GROUNDSPEED and 0 <= speed <= 100:
            self.text(mavlink.MAV_SEVERITY_INFO, f"Set groundspeed {int(speed)}")
            self.params["MIN_GROUNDSPEED"] = float(speed)
            return True
        if 0 < thr <= 100:
            self.text(mavlink.MAV_SEVERITY_INFO, f"Set throttle {int(thr)}")
            self.params["TRIM_THROTTLE"] = float(int(thr))
            return True
        return False

    def _change_alt(self, cmd: Command) -> int:
        if self.mode != GUIDED:
            return FAILED
        z = cmd.z
        if z in (-1.0, 0.0) or not finite(z, cmd.params[2]) or abs(z) > 100_000:
            return DENIED  # ArduPlane refuses -1 and 0; NaN, inf or absurd heights too
        alt = self._cmd_alt_amsl(z, cmd.alt_frame)
        if alt is None:
            return DENIED
        # guided_state.target_alt_time_ms becomes non-zero: from now on this target rules the
        # altitude until the next mode change (update_target_altitude)
        self._galt = (alt, abs(cmd.params[2]) if cmd.params[2] != 0 else 1000.0)
        return ACCEPTED

    def _change_heading(self, p: tuple[float, float, float, float], now: float) -> int:
        if self.mode != GUIDED:
            return FAILED
        if not 0.0 <= p[1] < 360.0 or not finite(p[2]):
            return DENIED
        htype = as_int(p[0], 0, 255)
        if htype == 2 and p[0] == 2:  # HEADING_TYPE_DEFAULT: cancel the heading target
            self._heading_type = None
            return ACCEPTED
        if htype not in (0, 1) or p[0] != htype:
            return DENIED
        self._heading_type = htype
        self._target_heading = math.radians(p[1])
        self._heading_accel = max(p[2], 0.05)
        return ACCEPTED

    def _reposition(self, cmd: Command, now: float) -> int:
        lat, lon = cmd.lat_lon_deg
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return DENIED
        frame = cmd.alt_frame
        flags = as_int(cmd.params[1], 0, 2**32 - 1)
        if flags is None or not finite(cmd.z) or abs(cmd.z) > 100_000:
            return DENIED  # p1 (speed), p3 (radius) and p4 (yaw) may be NaN: "unchanged"
        alt = self._cmd_alt_amsl(cmd.z, frame)
        if alt is None:
            return DENIED
        # Location::sanitize() "repairs" lat = lon = 0 and a relative altitude of 0 into the
        # current position; ArduPlane then refuses the command instead of loading it
        if (lat == 0 and lon == 0) or (cmd.z == 0 and frame not in _ABSOLUTE_FRAMES):
            return DENIED
        change_mode = flags & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if not (change_mode or self.mode == GUIDED):
            return FAILED
        self.set_mode(GUIDED, now)
        self._heading_type = None
        self._guided_center = self._local(lat, lon)
        self._guided_alt = alt  # ignored while a GUIDED_CHANGE_ALTITUDE target rules
        # a non-zero, non-NaN p4 (yaw) asks for a counter-clockwise loiter; p3 > 0 the radius
        ccw = math.isfinite(cmd.params[3]) and cmd.params[3] != 0
        if math.isfinite(cmd.params[2]) and cmd.params[2] > 0:
            self._guided_active_radius = float(min(cmd.params[2], 65535.0))
            self._guided_radius = self._guided_active_radius
            self._guided_ccw = ccw
        elif self._guided_active_radius <= 1:
            self._guided_ccw = ccw or self.params["WP_LOITER_RAD"] < 0
        return ACCEPTED

    def _change_wp_alt(self, alt: float) -> None:
        """handle_change_alt_request: the current navigation target's altitude."""
        if self.mode in (GUIDED, AVOID_ADSB):
            self._guided_alt = alt
        elif self.mode == AUTO:
            n, e, _ = self._m_target
            self._m_target = (n, e, alt)
        else:
            self._nav_alt = self._hold_alt = alt

    # --- messages --------------------------------------------------------------------------
    def message(self, msg: mavlink.MAVLink_message, now: float) -> None:
        """SET_ATTITUDE_TARGET, SET_POSITION_TARGET_GLOBAL_INT, the GCS's HEARTBEAT and
        RADIO_STATUS (both feed the GCS failsafe)."""
        t = msg.get_type()
        if t == "SET_ATTITUDE_TARGET":
            self._attitude_target(msg, now)
        elif t == "SET_POSITION_TARGET_GLOBAL_INT":
            # handle_set_position_target_global_int: GUIDED only, altitude only; its mask test
            # (type_mask & 0xFFFB) is true for any realistic mask, so the altitude is taken
            if self.mode == GUIDED and msg.type_mask & 0xFFFB:
                if not finite(msg.alt) or abs(msg.alt) > 100_000:
                    self.invalid += 1
                    return
                alt = self._cmd_alt_amsl(msg.alt, msg.coordinate_frame)
                if alt is None:
                    self.text(
                        mavlink.MAV_SEVERITY_WARNING,
                        "Invalid coord frame in SET_POSTION_TARGET_GLOBAL_INT",
                    )
                else:
                    self._change_wp_alt(alt)
        elif t == "HEARTBEAT":
            if msg.get_srcSystem() == int(self.params["MAV_GCS_SYSID"]):
                self._last_gcs_hb = now
        elif t == "RADIO_STATUS":
            self._last_radio_status = now

    def set_mode_message(self, msg: mavlink.MAVLink_message, now: float) -> int | None:
        """SET_MODE (11): the mode changes, but the real ArduPlane 4.7 sends no COMMAND_ACK."""
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.set_mode(int(msg.custom_mode), now)
        return None

    def _attitude_target(self, msg: mavlink.MAVLink_message, now: float) -> None:
        if self.mode != GUIDED:
            return  # only used in GUIDED
        q = valid_quaternion(tuple(msg.q))
        if q is None or not finite(msg.thrust) or not -1.0 <= msg.thrust <= 1.0:
            self.invalid += 1  # a NaN quaternion is no attitude: never a full bank
            return
        roll, pitch, _yaw = euler_from_quaternion(q)
        inv = msg.type_mask ^ 0xFF
        att = inv & 0b10000111
        if att & 0b10000001 or att == 0b10000000:
            self._forced_roll, self._forced_roll_t = roll, now
            lim = self._roll_limit
            self.vehicle.bank_limit_rad = lim
            self.vehicle.set_targets(roll_rad=max(-lim, min(lim, roll)))
        if att & 0b10000010 or att == 0b10000000:
            self._forced_pitch, self._forced_pitch_t = pitch, now
        if inv & 0b01000000:
            self._forced_thr, self._forced_thr_t = float(msg.thrust), now

    # --- navigation ------------------------------------------------------------------------
    # --- airspeed: ArduPlane speaks equivalent airspeed, the JSBSim inner loop true ------------
    def _alt_now(self) -> float:
        st = self.last_state
        return st.alt_m if st is not None else self.home[2]

    def _tas(self, eas_mps: float) -> float:
        """An EAS target (params, commands) as the true airspeed the inner loop holds, m/s."""
        return eas_to_tas(float(eas_mps), self._alt_now())

    def _eas(self, tas_mps: float) -> float:
        """A true airspeed as the EAS ArduPlane compares and reports, m/s."""
        return tas_to_eas(float(tas_mps), self._alt_now())

    def reported_airspeed(self, s: FlownState) -> float:
        """EAS, as ArduPlane's airspeed sensor reports it (VFR_HUD)."""
        return tas_to_eas(s.airspeed_mps, s.alt_m)

    def update(self, s: FlownState, now: float) -> None:
        """One navigation step of the current mode, then the navigation report."""
        self.last_state = s
        self._failsafe(now)
        v = self.vehicle
        lim = self._roll_limit
        nav = self.nav_report
        circle: tuple[tuple[float, float], float] | None = None  # (centre, radius) flown
        point: tuple[float, float] | None = None  # target point of a straight leg
        v.bank_limit_rad = lim
        speed = self._airspeed_target(s, now)
        if self.mode in self._LEVEL:
            v.set_targets(roll_rad=0.0, airspeed_mps=self._tas(self.params["AIRSPEED_CRUISE"]))
            v.set_targets(altitude_m=self._hold_alt)
        elif self.mode == ACRO:  # attitude locked at entry (ACRO_LOCKING), sticks centred
            v.set_targets(roll_rad=max(-lim, min(lim, self._hold_roll)))
            v.set_targets(
                airspeed_mps=self._tas(self.params["AIRSPEED_CRUISE"]), altitude_m=self._hold_alt
            )
        elif self.mode == CIRCLE:  # constant bank for WP_LOITER_RAD
            r = self.params["WP_LOITER_RAD"]
            phi = math.atan(s.airspeed_mps**2 / (G0_MPS2 * max(1.0, abs(r))))
            phi = -phi if r < 0 else phi
            v.set_targets(roll_rad=max(-lim, min(phi, lim)), airspeed_mps=self._tas(speed))
            v.set_targets(altitude_m=self._hold_alt)
        elif self.mode == AUTO:
            circle, point = self._auto(s, now, lim, speed)
        elif self.mode == GUIDED:
            circle = self._guided(s, now, lim, speed)
        elif self.mode == AVOID_ADSB:  # no traffic to avoid: ModeGuided's loiter
            circle = (self._guided_center, self._guided_radius)
            nav.target_bearing_rad = self.guidance.loiter(s, *circle, self._guided_ccw, lim)
            v.set_targets(airspeed_mps=self._tas(speed), altitude_m=self._guided_alt)
        elif self.mode == TAKEOFF and self._climbing:
            # wings nearly level on the entry course (LEVEL_ROLL_LIMIT), as the climb-out does
            lvl = math.radians(self.params["LEVEL_ROLL_LIMIT"])
            self.guidance.course(s, self._hold_course, lvl)
            v.set_targets(airspeed_mps=self._tas(speed), altitude_m=self._nav_alt)
            if s.alt_m >= self._nav_alt - 1.0:
                self._climbing, self._center = False, (s.north_m, s.east_m)
                self.text(
                    mavlink.MAV_SEVERITY_INFO,
                    f"Takeoff complete at {s.alt_m - self.home[2]:.2f}m",
                )
            point = (s.north_m, s.east_m)
        elif self.mode == AUTOLAND and math.hypot(s.north_m, s.east_m) > 2 * self._radius:
            point = (0.0, 0.0)  # fly home first, descending to AUTOLAND_WP_ALT
            nav.target_bearing_rad = math.atan2(-s.east_m, -s.north_m)
            self.guidance.course(s, nav.target_bearing_rad, lim)
            v.set_targets(airspeed_mps=self._tas(speed), altitude_m=self._nav_alt)
        else:  # LOITER, RTL, TAKEOFF at altitude, AUTOLAND at home, LOITER_ALT_QLAND
            circle = (self._center, self._radius)
            nav.target_bearing_rad = self.guidance.loiter(s, *circle, self._ccw, lim)
            v.set_targets(airspeed_mps=self._tas(speed), altitude_m=self._nav_alt)
        if not self.armed:  # forced disarm in the air: motor off, glide at the sink limit
            v.set_targets(throttle_norm=0.0, altitude_m=s.alt_m - 30.0)
        self._report(s, circle, point)

    def _report(
        self,
        s: FlownState,
        circle: tuple[tuple[float, float], float] | None,
        point: tuple[float, float] | None,
    ) -> None:
        nav = self.nav_report
        t = self.vehicle.targets
        nav.nav_roll_rad = self._bank_demand(s, t)
        nav.nav_pitch_rad = s.pitch_rad
        nav.nav_bearing_rad = s.course_rad
        nav.alt_error_m = float(t["altitude_m"]) - s.alt_m
        nav.aspd_error_mps = self._eas(float(t["airspeed_mps"])) - self._eas(s.airspeed_mps)
        nav.xtrack_error_m = 0.0
        target = point if circle is None else circle[0]
        if target is not None:
            d = math.hypot(s.north_m - target[0], s.east_m - target[1])
            nav.wp_dist_m = d
            nav.target_lat_deg, nav.target_lon_deg = self._geodetic(*target, 0.0)
            if circle is not None:
                nav.xtrack_error_m = d - circle[1]
        else:
            nav.wp_dist_m = 0.0
            nav.target_lat_deg, nav.target_lon_deg = s.lat_deg, s.lon_deg
        nav.target_alt_m = float(t["altitude_m"])

    def _bank_demand(self, s: FlownState, t: dict[str, float | str]) -> float:
        """The bank the inner loop is asked for (NAV_CONTROLLER_OUTPUT.nav_roll is ArduPlane's
        nav_roll_cd, a demand, not the attitude)."""
        lim = self.vehicle.bank_limit_rad
        if t["lateral"] == "roll":
            phi = float(t["roll_rad"])
        elif t["lateral"] == "turn_rate":
            phi = math.atan(max(s.airspeed_mps, 1.0) * float(t["turn_rate_rps"]) / G0_MPS2)
        else:
            err = float(wrap_pi(float(t["heading_rad"]) - s.heading_rad))
            omega = self.vehicle.gains.heading_k * err
            phi = math.atan(max(s.airspeed_mps, 1.0) * omega / G0_MPS2)
        return max(-lim, min(lim, phi))

    def _airspeed_target(self, s: FlownState, now: float) -> float:
        """Plane::calc_airspeed_errors: GUIDED_CHANGE_SPEED (slewed), else DO_CHANGE_SPEED in
        GUIDED/AUTO, else AIRSPEED_CRUISE; raised by the MIN_GROUNDSPEED undershoot in the
        auto-throttle modes (not CIRCLE); capped at AIRSPEED_MAX."""
        dt = 0.1
        if self.mode == GUIDED and self._target_speed is not None:
            step = self._speed_accel * dt
            self._speed_c += max(-step, min(step, self._target_speed - self._speed_c))
            want = self._speed_c
        elif self.mode in (GUIDED, AUTO) and self._new_airspeed is not None:
            want = self._new_airspeed
        else:
            want = self.params["AIRSPEED_CRUISE"]
        if self.mode != GUIDED or self._target_speed is None:
            self._speed_c = want
        min_gs = self.params["MIN_GROUNDSPEED"]
        if min_gs > 0 and self.mode in self._AUTO_THROTTLE and self.mode != CIRCLE:
            gs_fwd = s.groundspeed_mps * math.cos(s.course_rad - s.heading_rad)
            want = max(want, self._eas(s.airspeed_mps + (min_gs - gs_fwd)))
        return min(want, self.params["AIRSPEED_MAX"])

    def _guided(
        self, s: FlownState, now: float, lim: float, speed: float
    ) -> tuple[tuple[float, float], float] | None:
        v = self.vehicle
        circle = None
        # lateral: fresh roll override > heading target > loiter about the guided point
        if self._forced_roll is not None and now - self._forced_roll_t < OVERRIDE_S:
            v.set_targets(roll_rad=max(-lim, min(lim, self._forced_roll)))
        elif self._heading_type is not None:
            hl = min(lim, math.atan(self._heading_accel / G0_MPS2))
            if self._heading_type == 0:
                self.guidance.course(s, self._target_heading, hl)
            else:
                v.bank_limit_rad = hl
                v.set_targets(heading_rad=self._target_heading)
            self.nav_report.target_bearing_rad = self._target_heading
        else:
            circle = (self._guided_center, self._guided_radius)
            self.nav_report.target_bearing_rad = self.guidance.loiter(
                s, *circle, self._guided_ccw, lim
            )
        # throttle: a fresh forced throttle (only with a sane TRIM_THROTTLE), else TECS
        if (
            self._forced_thr is not None
            and now - self._forced_thr_t < OVERRIDE_S
            and self.params["TRIM_THROTTLE"] > 1
        ):
            v.set_targets(throttle_norm=max(0.0, min(1.0, self._forced_thr)))
        else:
            v.set_targets(airspeed_mps=self._tas(speed))
        # altitude (ModeGuided::update_target_altitude): a GUIDED_CHANGE_ALTITUDE target is
        # approached through an interim target clamped to the *current* altitude +- rate * dt,
        # dt the autopilot's own update period, not ours: with rate = p3 > 0 the interim
        # target stays next to the aircraft and it barely climbs (as measured on the real one)
        if self._galt is not None:
            target, rate = self._galt
            step = rate / max(1.0, self.params["SCHED_LOOP_RATE"])
            alt_c = max(s.alt_m - step, min(s.alt_m + step, target))
        else:
            alt_c = self._guided_alt
        if self._forced_pitch is not None and now - self._forced_pitch_t < OVERRIDE_S:
            lo, hi = self.params["PTCH_LIM_MIN_DEG"], self.params["PTCH_LIM_MAX_DEG"]
            v.set_targets(
                pitch_rad=max(math.radians(lo), min(math.radians(hi), self._forced_pitch))
            )
        else:
            v.set_targets(altitude_m=alt_c)
        return circle

    # --- GCS failsafe ----------------------------------------------------------------------
    def _failsafe(self, now: float) -> None:
        """Plane::check_long_failsafe for the GCS: FS_GCS_ENABL 1 heartbeat, 2 RADIO_STATUS,
        3 heartbeat in AUTO only; on: failsafe_long_on_event; off when heartbeats return."""
        enabled = int(self.params["FS_GCS_ENABL"])
        timeout = self.params["FS_LONG_TIMEOUT"]
        if not self._gcs_failsafe:
            if enabled == 1 or (enabled == 3 and self.mode == AUTO):
                lost = now - self._last_gcs_hb > timeout
            elif enabled == 2:
                lost = self._last_radio_status is not None and (
                    now - self._last_radio_status > timeout
                )
            else:
                lost = False
            if lost:
                self._failsafe_on(now)
        else:
            if int(self.params["FS_SHORT_ACTN"]) != 3:  # not disabled: the short timeout
                timeout = self.params["FS_SHORT_TIMEOUT"]
            if now - self._last_gcs_hb < timeout:
                self._gcs_failsafe = False
                self.text(mavlink.MAV_SEVERITY_WARNING, "GCS Failsafe Off")

    def _failsafe_on(self, now: float) -> None:
        act = int(self.params["FS_LONG_ACTN"])
        m = self.mode
        if m in self._FS_MANUAL:
            if m == TAKEOFF and self._climbing and act not in (2, 3):
                return  # long_failsafe_pending: acted on once the initial climb is done
            target: int | None = RTL
            if act in (2, 3):  # GLIDE and parachute: not emulated, see sim/README.md
                target = None
            elif act == 4:
                target = AUTO
            elif act == 5:
                target = AUTOLAND
        elif m in (AUTO, AVOID_ADSB, GUIDED):
            target = {1: RTL, 4: AUTO, 5: AUTOLAND}.get(act)  # 0 = continue
        elif m == RTL:
            target = {4: AUTO, 5: AUTOLAND}.get(act)
        else:  # AUTOLAND, LOITER_ALT_QLAND: carry on
            target = None
        self._gcs_failsafe = True
        if target is not None:
            self.set_mode(target, now)
        self.text(mavlink.MAV_SEVERITY_WARNING, f"GCS Failsafe On: {self._ap_name(self.mode)}")

    # --- mission ---------------------------------------------------------------------------
    def mission_count(self) -> int:
        """Items on the vehicle, home (item 0) included while it is stored."""
        n = len(self.mission_items)
        return n + 1 if (n or self._home_stored) else 0

    def mission_item(self, seq: int) -> MissionItem:
        """Item ``seq``; item 0 is always the current home (ArduPilot stores home there)."""
        if seq == 0:
            lat, lon, alt = self.home
            x, y = round(lat * 1e7), round(lon * 1e7)
            return MissionItem(0, 0, 16, 0, 1, (0.0, 0.0, 0.0, 0.0), x, y, float(alt))
        return self.mission_items[seq - 1]

    def mission_replace(self, items: list[MissionItem], now: float) -> None:
        """Store an upload; the GCS's item 0 is dropped (home stays ours). Frames come back
        as AP_Mission stores them: the non-INT global frames for items with a location, 0 for
        the others (measured: DO_JUMP and NAV_RETURN_TO_LAUNCH read back with frame 0)."""
        self.mission_items = []
        for i, it in enumerate(items[1:], start=1):
            if it.command in LOCATION_COMMANDS:
                frame = _STORED_FRAME.get(it.frame, it.frame)
                x, y, z = it.x, it.y, it.z
            else:
                frame, x, y, z = 0, 0, 0, 0.0
            self.mission_items.append(
                MissionItem(i, frame, it.command, 0, it.autocontinue, it.params, x, y, z)
            )
        self._home_stored = True
        self.text(mavlink.MAV_SEVERITY_INFO, "Flight plan received")
        n = len(self.mission_items)
        if self._m_nav is not None and self._m_nav > n:
            self._m_nav = None
        if self._m_current > n:
            self._m_current = 0
        if self._m_state == "running":  # being flown: carry on with the new items
            self._m_state = "stopped"
            self._auto_begin = True

    def mission_clear(self, now: float) -> bool:
        """AP_Mission::clear refuses while the mission runs."""
        if self._m_state == "running":
            return False
        self.mission_items = []
        self._home_stored = False
        self._m_state, self._m_nav, self._m_current = "stopped", None, 0
        self._m_jumps.clear()
        return True

    def mission_set_current(self, seq: int, now: float) -> bool:
        """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: jump there when running, else start
        there next time (the mission reads "not started")."""
        if not 0 <= seq <= len(self.mission_items):
            return False
        if self._m_state == "running" and self.mode == AUTO:
            self._advance_from(max(1, seq), now)
        else:
            self._m_state, self._m_nav, self._m_current = "stopped", None, seq
        return True

    def mission_status(self) -> MissionStatus:
        """GCS_MAVLINK::send_mission_current's state mapping."""
        total = len(self.mission_items)
        if total == 0:
            state = mavlink.MISSION_STATE_NO_MISSION
        elif self._m_state == "running":
            state = mavlink.MISSION_STATE_ACTIVE
        elif self._m_state == "complete":
            state = mavlink.MISSION_STATE_COMPLETE
        elif self._m_nav is None:
            state = mavlink.MISSION_STATE_NOT_STARTED
        else:
            state = mavlink.MISSION_STATE_PAUSED
        return MissionStatus(self._m_current, total, state, int(self.mode == AUTO))

    def mission_guided_item(self, item: MissionItem, now: float) -> int:
        """MISSION_ITEM with current = 2: fly there (GUIDED only); 3: change the altitude."""
        alt = self._cmd_alt_amsl(item.z, item.frame)
        if alt is None:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if item.current == 3:
            self._change_wp_alt(alt)
            return mavlink.MAV_MISSION_ACCEPTED
        if self.mode != GUIDED:
            return mavlink.MAV_MISSION_ERROR
        self._guided_center = self._local(item.x * 1e-7, item.y * 1e-7)
        self._guided_alt = alt
        return mavlink.MAV_MISSION_ACCEPTED

    def _item_target(self, it: MissionItem, s: FlownState) -> tuple[float, float, float]:
        """(north, east, alt AMSL) of a navigation item; lat = lon = 0 means here (and then
        altitude 0 means the current one), as Plane::set_next_WP does."""
        if it.x == 0 and it.y == 0:
            n, e = s.north_m, s.east_m
            if it.z == 0:
                return n, e, s.alt_m
        else:
            n, e = self._local(it.x * 1e-7, it.y * 1e-7)
        alt = self._cmd_alt_amsl(it.z, it.frame)
        return n, e, (s.alt_m if alt is None else alt)

    def _advance_from(self, seq: int, now: float) -> None:
        """AP_Mission: run DO commands and jumps from ``seq`` until a navigation command is
        started; none left: the mission is complete and ArduPlane switches to RTL."""
        s = self.last_state or self.vehicle.state()
        guard = 4 * (len(self.mission_items) + 2)
        while guard > 0:
            guard -= 1
            if seq > len(self.mission_items) or seq < 1:
                break
            it = self.mission_items[seq - 1]
            c = it.command
            if c == mavlink.MAV_CMD_DO_JUMP:
                runs, count = self._m_jumps.get(seq, 0), int(it.params[1])
                target = int(it.params[0])
                if (count < 0 or runs < count) and 1 <= target <= len(self.mission_items):
                    self._m_jumps[seq] = runs + 1
                    total = "unlimited" if count < 0 else str(count)
                    self.text(mavlink.MAV_SEVERITY_INFO, f"Mission: {seq} Jump {runs + 1}/{total}")
                    seq = target
                else:
                    seq += 1
                continue
            self.text(mavlink.MAV_SEVERITY_INFO, f"Mission: {seq} {_CMD_NAMES.get(c, str(c))}")
            if c == mavlink.MAV_CMD_DO_CHANGE_SPEED:
                self._do_change_speed(it.params[:3])  # type: ignore[arg-type]
            if c in _NAV_FLOWN:
                self._m_state, self._m_current = "running", seq
                # the leg starts at the last waypoint, or here when (re)starting
                here = (s.north_m, s.east_m)
                self._m_prev = self._m_target[:2] if self._m_nav is not None else here
                self._m_nav = seq
                self._m_target = self._item_target(it, s)
                self._m_loiter_t0, self._m_swept, self._m_bearing = None, 0.0, None
                self._hold_course = s.course_rad
                if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                    self.set_mode(RTL, now)  # measured: the mission's RTL item switches to RTL
                return
            seq += 1
        self._m_state, self._m_nav = "complete", None
        self.text(mavlink.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
        self.set_mode(RTL, now)

    def _auto(
        self, s: FlownState, now: float, lim: float, speed: float
    ) -> tuple[tuple[tuple[float, float], float] | None, tuple[float, float] | None]:
        if self._auto_begin:  # AP_Mission::start_or_resume
            self._auto_begin = False
            restart = self.params["MIS_RESTART"] >= 1 or self._m_state == "complete"
            if restart:
                self._m_jumps.clear()
                start = 1
            elif self._m_nav is not None:
                start = self._m_nav
            else:
                start = max(1, self._m_current)
            self._m_nav = None
            self._advance_from(start, now)
            if self.mode != AUTO:
                return None, None
        v = self.vehicle
        nav = self.nav_report
        it = self.mission_items[self._m_nav - 1]  # type: ignore[operator]
        n, e, alt = self._m_target
        v.set_targets(airspeed_mps=self._tas(speed), altitude_m=alt)
        dn, de = n - s.north_m, e - s.east_m
        d = math.hypot(dn, de)
        c = it.command
        seq = int(self._m_nav or 0)
        if c == mavlink.MAV_CMD_NAV_TAKEOFF:  # already airborne: climb on this course
            self.guidance.course(s, self._hold_course, lim)
            if s.alt_m >= alt - 1.0:
                self._reached.append(seq)
                self._advance_from(seq + 1, now)
            return None, (s.north_m, s.east_m)
        if c == mavlink.MAV_CMD_NAV_WAYPOINT:
            nav.target_bearing_rad = math.atan2(de, dn)
            self.guidance.course(s, nav.target_bearing_rad, lim)
            accept = it.params[1] if it.params[1] > 0 else self.params["WP_RADIUS"]
            pn, pe = self._m_prev
            # past the finish line: beyond the waypoint along the leg from the last one
            passed = (pn, pe) != (n, e) and (-dn) * (n - pn) + (-de) * (e - pe) > 0
            if d <= accept or passed:
                word = "Reached" if d <= accept else "Passed"
                self.text(mavlink.MAV_SEVERITY_INFO, f"{word} waypoint #{seq} dist {int(d)}m")
                self._reached.append(seq)
                self._advance_from(seq + 1, now)
            return None, (n, e)
        # loiters: param3 = radius (< 0 counter-clockwise; 0 = WP_LOITER_RAD)
        r = abs(it.params[2]) if abs(it.params[2]) > 1 else self._loiter_rad
        ccw = it.params[2] < 0 or (it.params[2] == 0 and self.params["WP_LOITER_RAD"] < 0)
        nav.target_bearing_rad = self.guidance.loiter(s, (n, e), r, ccw, lim)
        on_circle = d < 1.2 * r + 5.0
        if c == mavlink.MAV_CMD_NAV_LOITER_TURNS and on_circle:
            b = math.atan2(-de, -dn)
            if self._m_bearing is not None:
                self._m_swept += abs(float(wrap_pi(b - self._m_bearing)))
            self._m_bearing = b
            if self._m_swept >= 2 * math.pi * max(0.0, it.params[0]):
                self._reached.append(seq)
                self._advance_from(seq + 1, now)
        elif c == mavlink.MAV_CMD_NAV_LOITER_TIME and on_circle:
            if self._m_loiter_t0 is None:
                self._m_loiter_t0 = now
            elif now - self._m_loiter_t0 >= it.params[0]:
                self._reached.append(seq)
                self._advance_from(seq + 1, now)
        return ((n, e), r), None

    # --- status for tests and diagnostics --------------------------------------------------
    def guided_status(self, now: float) -> dict[str, object]:
        """Which GUIDED inputs are active (for tests and diagnostics)."""
        return {
            "mode": self.mode_name(),
            "roll_override": self._forced_roll is not None
            and now - self._forced_roll_t < OVERRIDE_S,
            "heading_target": self._heading_type,
            "target_speed_mps": self._target_speed,
            "target_alt_m": None if self._galt is None else self._galt[0],
            "guided_center_ne": self._guided_center,
            "guided_radius_m": self._guided_radius,
            "gcs_failsafe": self._gcs_failsafe,
        }


# ========================================================================================== PX4
def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 custom_mode: main mode in byte 2, sub mode in byte 3."""
    return (main << 16) | (sub << 24)


class Px4(Personality):
    """Fixed-wing PX4 (v1.14+) as far as offboard control needs it.

    Modes (main/sub): MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4 (sub LOITER 3, RTL 5), OFFBOARD 6,
    STABILIZED 7. Starts armed in POSCTL (straight and level). OFFBOARD is refused unless
    attitude setpoints (SET_ATTITUDE_TARGET) arrived within COM_OF_LOSS_T; in OFFBOARD the roll
    and pitch of the quaternion and the thrust are flown directly (body rates are not supported:
    a setpoint that ignores the attitude is dropped). When setpoints stop for COM_OF_LOSS_T
    (default 1.0 s) the vehicle fails safe into AUTO.LOITER about its position (PX4's
    COM_OBL_RC_ACT "Hold" for fixed wing). DO_REPOSITION loiters at the point (AUTO.LOITER).
    """

    autopilot = mavlink.MAV_AUTOPILOT_PX4
    name = "PX4"
    param_limits = PX4_PARAM_LIMITS
    #: main modes the SITL flies, named as pymavlink's PX4_CUSTOM_MAIN_MODE_* constants
    MAIN: ClassVar[dict[int, str]] = {
        getattr(mavutil, f"PX4_CUSTOM_MAIN_MODE_{n}"): n
        for n in ("MANUAL", "ALTCTL", "POSCTL", "AUTO", "ACRO", "OFFBOARD", "STABILIZED")
    }
    #: AUTO sub modes it flies (pymavlink's PX4_CUSTOM_SUB_MODE_AUTO_*)
    AUTO_SUB: ClassVar[dict[int, str]] = {
        getattr(mavutil, f"PX4_CUSTOM_SUB_MODE_AUTO_{n}"): n for n in ("LOITER", "RTL", "MISSION")
    }
    input_mode = "AUTO.LOITER"

    def __init__(
        self,
        vehicle: JsbsimVehicle,
        sysid: int,
        envelope: Envelope,
        cruise_mps: float,
        home: tuple[float, float, float],
    ) -> None:
        super().__init__(vehicle, sysid, envelope, cruise_mps, home)
        loiter = max(80.0, round(1.2 * envelope.r_min_m))
        self.params = {
            "MAV_SYS_ID": float(sysid),
            "COM_OF_LOSS_T": 1.0,
            "COM_OBL_RC_ACT": 5.0,  # hold (AUTO.LOITER)
            "FW_AIRSPD_MIN": float(envelope.v_min_mps),
            "FW_AIRSPD_MAX": float(envelope.v_max_mps),
            "FW_AIRSPD_TRIM": float(cruise_mps),
            "FW_R_LIM": float(round(math.degrees(envelope.bank_max_rad), 3)),
            "NAV_LOITER_RAD": float(loiter),
        }
        self._int_params = {"MAV_SYS_ID", "COM_OBL_RC_ACT"}
        self.main, self.sub = 3, 0
        st = vehicle.state()
        self.last_state = st
        self._hold_alt = st.alt_m
        self._center = (st.north_m, st.east_m)
        self._sp_t = -math.inf
        self._sp: tuple[float, float, float] | None = None

    def param_wire_value(self, name: str) -> float:
        # PX4 sends integer parameters bytewise in the float field
        if name in self._int_params:
            return struct.unpack("<f", struct.pack("<i", int(self.params[name])))[0]
        return float(self.params[name])

    def param_from_wire(self, name: str, value: float, ptype: int) -> float:
        if name in self._int_params:
            if ptype == mavlink.MAV_PARAM_TYPE_INT32:
                return float(struct.unpack("<i", struct.pack("<f", value))[0])
            return float(round(value))
        return float(value)

    def heartbeat(self) -> tuple[int, int, int]:
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.main in (4, 6):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        return base, px4_custom_mode(self.main, self.sub), status

    def mode_name(self) -> str:
        name = self.MAIN.get(self.main, str(self.main))
        if self.main == 4:
            name += "." + self.AUTO_SUB.get(self.sub, str(self.sub))
        return name

    @classmethod
    def mode_names(cls) -> frozenset[str]:
        """Every mode the SITL's PX4 flies: ``MAIN`` or ``AUTO.SUB``."""
        auto = cls.MAIN[mavutil.PX4_CUSTOM_MAIN_MODE_AUTO]
        return frozenset(n for n in cls.MAIN.values() if n != auto) | {
            f"{auto}.{n}" for n in cls.AUTO_SUB.values()
        }

    @classmethod
    def mode_params(cls, name: str) -> tuple[int, int, int]:
        """DO_SET_MODE p1..p3 for PX4 mode ``name`` (``MAIN`` or ``AUTO.SUB``):
        (custom mode flag, main mode, sub mode)."""
        main_name, _, sub_name = name.partition(".")
        main = next((k for k, v in cls.MAIN.items() if v == main_name), None)
        sub = next(
            (k for k, v in cls.AUTO_SUB.items() if v == sub_name), 0 if not sub_name else None
        )
        if name not in cls.mode_names() or main is None or sub is None:
            raise KeyError(f"{cls.name} has no mode {name!r}")
        return mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub

    def set_mode(self, main: int, sub: int, now: float) -> int:
        """Switch mode; MAV_RESULT (OFFBOARD needs a live setpoint stream)."""
        if main not in self.MAIN or (main == 4 and sub not in self.AUTO_SUB):
            return FAILED
        if main == 6 and now - self._sp_t > self.params["COM_OF_LOSS_T"]:
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Switching to Offboard rejected")
            return TEMP_REJECTED
        if (main, sub) == (self.main, self.sub):
            return ACCEPTED
        st = self.vehicle.state()
        self.main, self.sub = main, sub
        self._hold_alt = st.alt_m
        if main == 4:
            self._center = (st.north_m, st.east_m) if sub == 3 else (0.0, 0.0)
        self.vehicle.set_targets(airspeed_mps=self.params["FW_AIRSPD_TRIM"], altitude_m=st.alt_m)
        return ACCEPTED

    def command(self, cmd: Command, now: float) -> int | None:
        c, p = cmd.command, cmd.params
        if c == mavlink.MAV_CMD_DO_SET_MODE:
            base, main, sub = as_int(p[0], 0, 255), as_int(p[1], 0, 255), as_int(p[2], 0, 255)
            if base is None or main is None or sub is None:
                return DENIED
            if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return UNSUPPORTED
            return self.set_mode(main, sub, now)
        if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0) or not finite(p[1]):
                return DENIED  # a NaN must never disarm
            if p[0] == 1.0:
                self.armed = True
                return ACCEPTED
            if abs(p[1] - FORCE_DISARM_MAGIC) > 0.5:  # PX4 also needs force to disarm flying
                return DENIED
            self.armed = False
            return ACCEPTED
        if c == mavlink.MAV_CMD_DO_REPOSITION:
            lat, lon = cmd.lat_lon_deg
            if not (finite(lat, lon, cmd.z) and -90 <= lat <= 90 and -180 <= lon <= 180):
                return DENIED
            if abs(cmd.z) > 100_000:
                return DENIED
            r = self.set_mode(4, 3, now)
            if r != ACCEPTED:
                return r
            if not (lat == 0 and lon == 0):
                self._center = self._local(lat, lon)
            if cmd.z:
                alt = self._cmd_alt_amsl(cmd.z, cmd.alt_frame)
                if alt is not None:
                    self._hold_alt = alt
            return ACCEPTED
        if c == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.set_mode(4, 5, now)
        return None

    def set_mode_message(self, msg: mavlink.MAVLink_message, now: float) -> int:
        """SET_MODE (11)."""
        cm = int(msg.custom_mode)
        return self.set_mode((cm >> 16) & 0xFF, (cm >> 24) & 0xFF, now)

    def message(self, msg: mavlink.MAVLink_message, now: float) -> None:
        if msg.get_type() != "SET_ATTITUDE_TARGET":
            return
        if msg.type_mask & 0b10000000:  # attitude ignored: body-rate setpoints not supported
            return
        q = valid_quaternion(tuple(msg.q))
        use_thrust = not msg.type_mask & 0b01000000
        if q is None or (use_thrust and not (finite(msg.thrust) and 0 <= msg.thrust <= 1)):
            self.invalid += 1
            return
        roll, pitch, _ = euler_from_quaternion(q)
        thrust = float(msg.thrust) if use_thrust else math.nan
        self._sp, self._sp_t = (roll, pitch, thrust), now
        if self.main == 6:
            self._fly_setpoint()

    def _fly_setpoint(self) -> None:
        assert self._sp is not None
        roll, pitch, thrust = self._sp
        lim = math.radians(self.params["FW_R_LIM"])
        self.vehicle.bank_limit_rad = lim
        self.vehicle.set_targets(roll_rad=max(-lim, min(lim, roll)), pitch_rad=pitch)
        if math.isfinite(thrust):
            self.vehicle.set_targets(throttle_norm=thrust)

    def update(self, s: FlownState, now: float) -> None:
        self.last_state = s
        v = self.vehicle
        lim = math.radians(self.params["FW_R_LIM"])
        if self.main == 6:
            if now - self._sp_t > self.params["COM_OF_LOSS_T"]:
                self.text(mavlink.MAV_SEVERITY_CRITICAL, "Offboard lost: hold")
                self.set_mode(4, 3, now)
            else:
                self._fly_setpoint()
                return
        if self.main == 4:
            self.nav_report.target_bearing_rad = self.guidance.loiter(
                s, self._center, self.params["NAV_LOITER_RAD"], False, lim
            )
        else:
            v.bank_limit_rad = lim
            v.set_targets(roll_rad=0.0)
        v.set_targets(airspeed_mps=self.params["FW_AIRSPD_TRIM"], altitude_m=self._hold_alt)
        if not self.armed:
            v.set_targets(throttle_norm=0.0, altitude_m=s.alt_m - 30.0)
        t = v.targets
        nav = self.nav_report
        nav.alt_error_m = float(t["altitude_m"]) - s.alt_m
        nav.aspd_error_mps = float(t["airspeed_mps"]) - s.airspeed_mps
        nav.target_alt_m = float(t["altitude_m"])
        nav.target_lat_deg, nav.target_lon_deg = self._geodetic(*self._center, 0.0)


PERSONALITIES: dict[str, type[Personality]] = {"ardupilot": ArduPlane, "px4": Px4}


def personality_for(mav_autopilot: int) -> str:
    """The name in :data:`PERSONALITIES` of the personality whose HEARTBEAT.autopilot is
    ``mav_autopilot`` (MAV_AUTOPILOT_*; KeyError when none is)."""
    for name, cls in PERSONALITIES.items():
        if cls.autopilot == mav_autopilot:
            return name
    raise KeyError(f"no SITL personality speaks MAV_AUTOPILOT {mav_autopilot}")
