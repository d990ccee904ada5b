"""Measure the flight envelope of ArduPilot SITL's built-in ``plane`` by flying the real autopilot.

``python -m sim.measure_arduplane [--out FILE] [--speedup X] [--stall-repeats N]`` starts one real
ArduPlane SITL (:class:`sim.arduplane.ArduPlaneSitl`, the ``plane`` physics with ArduPilot's own
``plane.parm``), takes off to about 300 m above home, switches to GUIDED and flies a fixed
programme, measuring everything from the autopilot's own telemetry on the harness's control
channel (ATTITUDE 25 Hz; VFR_HUD, GLOBAL_POSITION_INT, AOA_SSA, SERVO_OUTPUT_RAW,
NAV_CONTROLLER_OUTPUT 10 Hz; times are the autopilot's ``time_boot_ms``, i.e. simulation time).
It writes the figures to :data:`DEFAULT_OUT` (``sim/data/arduplane_plane.json``) atomically
(temporary file beside it, then rename).  Airspeeds are as the autopilot reports them: VFR_HUD
airspeed is the airspeed sensor's reading, an equivalent airspeed (EAS); where a true airspeed is
given it is ISA ``EAS * sqrt(rho0 / rho(h))`` at the measured altitude
(:func:`planner.core.atmosphere.eas_to_tas`, the conversion the bridge itself uses).

Programme and methods
---------------------

1. **1-g stall speed** (repeated ``--stall-repeats`` times, default 5).  From level flight at
   12 m/s EAS (TECS, wings level), the throttle is cut to idle and the pitch attitude is forced
   in GUIDED by SET_ATTITUDE_TARGET (type_mask 132: roll 0, pitch, thrust 0), raised from the
   trimmed pitch at :data:`STALL_PITCH_RATE_DPS` until the aircraft can no longer follow it.
   The autopilot's pitch loop then drives the elevator to its stop (SERVO2 at SERVO2_MAX), the
   aircraft decelerates at 0.4-1 m/s^2 (the 1-2 kt/s of a certification stall test), the
   flight path is shallow (gamma ~ -8 deg: load factor cos(gamma) within 1.5 % of 1 g), and at
   the minimum speed the nose drops although the autopilot still asks for more pitch: the
   stall break.
   The **stall speed** of a run is the lowest 1 s mean EAS before the nose drops (the "minimum
   speed obtained" of FAR/CS 23.2150-style stall tests); recorded with it are the EAS at which
   the elevator reached its stop, the alpha (AOA_SSA) and sink rate there, and the mean EAS of the
   elevator-saturated glide that follows (the minimum steady flight speed, averaged over whole
   phugoid cycles).
   *Why this is the aircraft and not a controller limit*: the pitch *target* keeps rising (to
   PTCH_LIM_MAX_DEG, 25 deg) while the attitude falls behind it, so the autopilot's pitch limit is
   never what stops the aircraft; TECS and its AIRSPEED_MIN are out of the loop (pitch and
   throttle are forced); the speed is where the airframe itself cannot make 1 g of lift any
   more with the control power it has.  In this model that is **not a wing stall**: its lift
   curve (SIM_Plane, CL0 0.56, CLalpha 6.9/rad, sigmoid stall blend about alpha 27 deg) peaks at
   CLmax 3.25 at 23.5 deg, but with full up elevator the pitching moment (the CG offset puts
   the lift 0.15 m aft of the CG) trims at only alpha ~6 deg, CL ~1.2.  The airframe is
   elevator-limited, like many real aircraft whose "stall speed" is their minimum steady flight
   speed at the elevator stop; the module records both the alpha reached and the elevator
   position so the distinction is in the data.  Idle throttle keeps thrust from carrying part
   of the weight.
2. **Level turns** at :data:`TURN_SPEEDS_EAS` x :data:`TURN_BANKS_DEG`: GUIDED_CHANGE_SPEED
   (p3 = 0) and GUIDED_CHANGE_ALTITUDE to the reference altitude, wings level for a settle
   time (SET_ATTITUDE_TARGET type_mask 198, roll 0), then the bank forced by type_mask 198
   while TECS holds speed and altitude.  After the roll-in the ground track over at least one
   full turn (no wind in SITL: ground track = air track) is fitted with a circle (algebraic
   least squares); also recorded: mean bank, course rate, altitude and airspeed deviations,
   throttle, elevator saturation, and ``bank_equivalent_deg`` = atan(V_true omega / g), the
   bank of the coordinated turn with the measured turn rate (what a planner's bank limit
   means).  This airframe slips in turns (SIM_Plane's yaw damping Cn_r = -1 acts on unit
   inertia): the measured radius is ~1.44x V^2 / (g tan(bank)), at 45 deg it turns like a
   coordinated 36 deg.  A turn counts as *held* when altitude stays within :data:`ALT_TOL_M`,
   airspeed within :data:`SPEED_TOL_MPS`, bank within :data:`BANK_TOL_DEG` and the elevator
   off its stop.
3. **Speed range**: GUIDED_CHANGE_SPEED steps (p3 = 0) 22 -> 30 -> 12 -> 22 -> 10 (AIRSPEED_MIN)
   m/s EAS: the acceleration actually achieved (1 s smoothed dV/dt: maximum and mean between
   10 % and 90 % of the step), whether TECS reached and held the speed (level), throttle.
   **Top level speed at full throttle**: TECS cannot be asked above AIRSPEED_MAX, so this script
   holds the altitude itself with a slow loop on the forced pitch (type_mask 132, thrust 1,
   pitch = trim + 0.3 deg/m altitude error - 1 deg per m/s climb rate + integral) and records the
   steady EAS.  (type_mask 7 is not used: it also forces the yaw, which ArduPlane flies with the
   rudder; the sideslip cost 3 m/s of top speed in a trial and turned the aircraft 37 deg.)
4. **Climb**: GUIDED_CHANGE_ALTITUDE +50 m and back (p3 = 0; a rate > 0 pins the target next
   to the aircraft, /work/shared/ardupilot/README.md) at cruise: 1 s smoothed climb rate,
   maximum and mean over 10-90 % of the change.
5. **Roll rate**: roll target steps 0 -> 45 -> -45 deg (type_mask 198) at cruise and at 28 m/s:
   largest roll rate (ATTITUDE rollspeed), 10-90 % rise time, and the largest rate of change of
   the turn rate (d omega/dt, omega the 0.4 s smoothed heading rate) while rolling in.

Everything is flown about :data:`TEST_HEIGHT_M` above the 510 m home.  The programme needs
about 30 min of simulated flight (3 min of wall time at 10x).  Never a non-finite number goes to
the autopilot (this SITL build aborts on a NaN parameter).

:func:`jsbsim_stall` and :func:`jsbsim_turn` fly items 1 and 2 on our JSBSim model of the same
physics (sim/aircraft/ardupilot_plane) with :mod:`sim.vehicle`'s inner loop and the same
analysis, so the model can be compared with the real aircraft
(tests/planner/test_airframe_ardupilot_plane.py).
"""

from __future__ import annotations

import argparse
import datetime as dt
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.core.atmosphere import eas_to_tas
from planner.core.envelope import G0_MPS2
from planner.core.frames import LocalFrame
from sim.arduplane import MAV, ArduPlaneSitl, Home, find_arduplane, takeoff_to_guided
from sim.atomic import write_text

#: Where the measured figures go.
DEFAULT_OUT = Path(__file__).resolve().parent / "data" / "arduplane_plane.json"
FORMAT = "skyform.arduplane_measurement/1"
#: Home of the test flights (the project's example origin, ground level 510 m AMSL).
HOME = Home(46.9125, 7.4990, 510.0, 0.0)
#: Height above home of the test programme, m (room for the stall's height loss).
TEST_HEIGHT_M = 300.0

#: Pitch ramp of the stall entry, deg/s (with idle throttle: ~0.5 m/s^2 deceleration near stall).
STALL_PITCH_RATE_DPS = 0.5
#: EAS of the level flight a stall starts from, m/s.
STALL_ENTRY_EAS = 12.0
TURN_SPEEDS_EAS = (12.0, 16.0, 22.0, 28.0)
TURN_BANKS_DEG = (30.0, 45.0, 55.0, 60.0)
ALT_TOL_M = 10.0
SPEED_TOL_MPS = 2.0
BANK_TOL_DEG = 3.0
#: Parameters read back and stored with the results.
PARAMS = (
    "AIRSPEED_MIN",
    "AIRSPEED_CRUISE",
    "AIRSPEED_MAX",
    "ROLL_LIMIT_DEG",
    "PTCH_LIM_MAX_DEG",
    "PTCH_LIM_MIN_DEG",
    "WP_LOITER_RAD",
    "TRIM_THROTTLE",
    "THR_MAX",
    "STALL_PREVENTION",
    "TECS_CLMB_MAX",
    "TECS_SINK_MAX",
    "TECS_SPDWEIGHT",
    "RLL_RATE_MAX",
    "PTCH_RATE_MAX",
    "SERVO1_MIN",
    "SERVO1_MAX",
    "SERVO2_MIN",
    "SERVO2_MAX",
    "SERVO3_MIN",
    "SERVO3_MAX",
    "ARSPD_USE",
    "ARSPD_RATIO",
    "SIM_WIND_SPD",
    "TKOFF_ALT",
)

#: type_masks of SET_ATTITUDE_TARGET as ArduPlane reads them (/work/shared/ardupilot/README.md:
#: an axis is forced when its rate bit or the attitude bit is clear)
MASK_ROLL = 198  # roll only
MASK_ALL = 132  # roll, pitch and thrust; yaw rate ignored (7 would force the yaw, by rudder)


@dataclass(frozen=True)
class Sample:
    """One telemetry instant (built on each ATTITUDE message with the latest other messages).

    Attributes:
        t_s: autopilot time since boot (simulation time), s.
        eas_mps: VFR_HUD airspeed (airspeed sensor, equivalent airspeed), m/s.
        groundspeed_mps: horizontal ground speed from GLOBAL_POSITION_INT, m/s.
        climb_mps: VFR_HUD climb rate, m/s (positive up).
        alt_m: GLOBAL_POSITION_INT altitude AMSL, m.
        north_m, east_m: position about home, m.
        course_deg: course over ground from GLOBAL_POSITION_INT velocity, deg.
        roll_deg, pitch_deg, yaw_deg: ATTITUDE, deg.
        roll_rate_dps: ATTITUDE rollspeed, deg/s.
        aoa_deg: AOA_SSA angle of attack (the AHRS's estimate), deg (nan when not sent).
        elevator_pwm: SERVO_OUTPUT_RAW servo2, us.
        throttle_pwm: SERVO_OUTPUT_RAW servo3, us.
        throttle_pct: VFR_HUD throttle, %.
        nav_roll_deg, nav_pitch_deg: NAV_CONTROLLER_OUTPUT attitude targets, deg.
    """

    t_s: float
    eas_mps: float
    groundspeed_mps: float
    climb_mps: float
    alt_m: float
    north_m: float
    east_m: float
    course_deg: float
    roll_deg: float
    pitch_deg: float
    yaw_deg: float
    roll_rate_dps: float
    aoa_deg: float
    elevator_pwm: float
    throttle_pwm: float
    throttle_pct: float
    nav_roll_deg: float
    nav_pitch_deg: float


def _finite(*xs: float) -> None:
    if not all(math.isfinite(float(x)) for x in xs):
        raise ValueError("a non-finite value would abort ArduPilot SITL; not sent")


def _quat(roll: float, pitch: float, yaw: float) -> list[float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


#: a function of simulation time called while pumping (sends targets), or None
Sender = Callable[[float], None] | None


class Flight:
    """Telemetry recorder and command sender on one :class:`ArduPlaneSitl`'s control channel.

    Args:
        sitl: a started, airborne vehicle (GUIDED).
        speedup: its SIM_SPEEDUP (bounds the wall-clock waits).
    """

    def __init__(self, sitl: ArduPlaneSitl, speedup: float) -> None:
        self.sitl = sitl
        self.speedup = speedup
        self.frame = LocalFrame(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
        self.now_s = 0.0
        self._last: dict[str, Any] = {}
        self.acks: dict[int, int] = {}
        self.texts: list[str] = []

    # --- receiving ---------------------------------------------------------------------------
    def latest(self, msg_type: str) -> Any:
        """The last message of ``msg_type`` received (None before the first)."""
        return self._last.get(msg_type)

    def prime(self, timeout_s: float = 10.0) -> None:
        """Wait for the first ATTITUDE so the simulation clock is known."""
        end = time.monotonic() + timeout_s
        while self.now_s == 0.0:
            if time.monotonic() > end:
                raise RuntimeError("no ATTITUDE from the autopilot")
            m = self.sitl.control.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_srcSystem() == self.sitl.sysid:
                self._handle(m)

    def _handle(self, m: Any) -> Sample | None:
        ty = m.get_type()
        if ty == "COMMAND_ACK":
            self.acks[int(m.command)] = int(m.result)
        elif ty == "STATUSTEXT":
            self.texts.append(str(m.text))
        elif ty in (
            "VFR_HUD",
            "GLOBAL_POSITION_INT",
            "AOA_SSA",
            "SERVO_OUTPUT_RAW",
            "NAV_CONTROLLER_OUTPUT",
        ):
            self._last[ty] = m
        elif ty == "ATTITUDE":
            self.now_s = m.time_boot_ms / 1000.0
            return self._sample(m)
        return None

    def _sample(self, att: Any) -> Sample | None:
        hud = self._last.get("VFR_HUD")
        gp = self._last.get("GLOBAL_POSITION_INT")
        if hud is None or gp is None:
            return None
        aoa = self._last.get("AOA_SSA")
        srv = self._last.get("SERVO_OUTPUT_RAW")
        nav = self._last.get("NAV_CONTROLLER_OUTPUT")
        north, east, _ = self.frame.to_local(gp.lat * 1e-7, gp.lon * 1e-7, gp.alt * 1e-3)
        vn, ve = gp.vx / 100.0, gp.vy / 100.0
        nan = math.nan
        return Sample(
            t_s=att.time_boot_ms / 1000.0,
            eas_mps=float(hud.airspeed),
            groundspeed_mps=math.hypot(vn, ve),
            climb_mps=float(hud.climb),
            alt_m=gp.alt * 1e-3,
            north_m=north,
            east_m=east,
            course_deg=math.degrees(math.atan2(ve, vn)) % 360.0,
            roll_deg=math.degrees(att.roll),
            pitch_deg=math.degrees(att.pitch),
            yaw_deg=math.degrees(att.yaw) % 360.0,
            roll_rate_dps=math.degrees(att.rollspeed),
            aoa_deg=float(aoa.AOA) if aoa is not None else nan,
            elevator_pwm=float(srv.servo2_raw) if srv is not None else nan,
            throttle_pwm=float(srv.servo3_raw) if srv is not None else nan,
            throttle_pct=float(hud.throttle),
            nav_roll_deg=float(nav.nav_roll) if nav is not None else nan,
            nav_pitch_deg=float(nav.nav_pitch) if nav is not None else nan,
        )

    def fly(
        self, duration_s: float, send: Sender = None, send_period_s: float = 0.2
    ) -> list[Sample]:
        """Record for ``duration_s`` of simulation time, calling ``send(t)`` every
        ``send_period_s`` of simulation time (SET_ATTITUDE_TARGET streams: the autopilot drops a
        forced attitude 3 s after the last one)."""
        out: list[Sample] = []
        ctl = self.sitl.control
        start = self.now_s
        next_send = -math.inf
        wall_end = time.monotonic() + duration_s / self.speedup * 4.0 + 15.0
        while self.now_s < start + duration_s:
            if time.monotonic() > wall_end:
                raise RuntimeError("the autopilot's telemetry stopped (SITL stalled or died)")
            if send is not None and self.now_s >= next_send:
                send(self.now_s)
                next_send = self.now_s + send_period_s
            m = ctl.recv_match(blocking=True, timeout=0.05)
            if m is None or m.get_srcSystem() != self.sitl.sysid:
                continue
            s = self._handle(m)
            if s is not None:
                out.append(s)
        return out

    def last(self) -> Sample:
        """The most recent sample (flies 0.5 s to get one)."""
        got = self.fly(0.5)
        if not got:
            raise RuntimeError("no telemetry")
        return got[-1]

    # --- sending -----------------------------------------------------------------------------
    def attitude(
        self,
        roll_deg: float,
        pitch_deg: float = 0.0,
        thrust: float = 0.0,
        mask: int = MASK_ROLL,
        yaw_deg: float = 0.0,
    ) -> None:
        """One SET_ATTITUDE_TARGET (angles in deg, thrust 0..1)."""
        _finite(roll_deg, pitch_deg, thrust, yaw_deg)
        q = _quat(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
        self.sitl.control.mav.set_attitude_target_send(
            0, self.sitl.sysid, 1, mask, q, 0.0, 0.0, 0.0, float(thrust)
        )

    def command_int(
        self,
        cmd: int,
        *,
        frame: int = MAV.MAV_FRAME_GLOBAL,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        z: float = 0.0,
        send: Sender = None,
    ) -> int | None:
        """COMMAND_INT; records telemetry while waiting (up to 3 s simulated) for its ACK."""
        _finite(p1, p2, p3, z)
        self.acks.pop(cmd, None)
        self.sitl.control.mav.command_int_send(
            self.sitl.sysid, 1, frame, cmd, 0, 0, p1, p2, p3, 0.0, 0, 0, float(z)
        )
        t0 = self.now_s
        while cmd not in self.acks and self.now_s < t0 + 3.0:
            self.fly(0.1, send)
        return self.acks.get(cmd)

    def change_speed(self, eas_mps: float, send: Sender = None) -> int | None:
        """GUIDED_CHANGE_SPEED (airspeed, p3 = 0: no slew)."""
        return self.command_int(43000, p1=0.0, p2=eas_mps, p3=0.0, send=send)

    def change_altitude(self, alt_amsl_m: float, send: Sender = None) -> int | None:
        """GUIDED_CHANGE_ALTITUDE to an AMSL altitude (p3 = 0: no slew)."""
        return self.command_int(43001, p3=0.0, z=alt_amsl_m, send=send)

    def level(self, t: float) -> None:
        """Sender: wings level (roll forced to 0, TECS keeps speed and altitude)."""
        self.attitude(0.0)


# --- analysis (pure functions of the samples) --------------------------------------------------


def _arr(samples: Sequence[Sample], name: str) -> np.ndarray:
    return np.array([getattr(s, name) for s in samples], dtype=float)


def smooth(t_s: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average over ``window_s`` (samples need not be evenly spaced)."""
    out = np.empty_like(x)
    # both ends included, with a tolerance: evenly spaced times would otherwise gain or lose a
    # boundary sample on one side only through rounding, biasing the mean
    half = 0.5 * window_s + 1e-9
    lo = np.searchsorted(t_s, t_s - half, "left")
    hi = np.searchsorted(t_s, t_s + half, "right")
    c = np.concatenate([[0.0], np.cumsum(x)])
    out[:] = (c[hi] - c[lo]) / np.maximum(hi - lo, 1)
    return out


def derivative(t_s: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """dx/dt by a centred difference across ``window_s`` (of a signal already smoothed)."""
    half = 0.5 * window_s + 1e-9
    lo = np.clip(np.searchsorted(t_s, t_s - half, "left"), 0, len(t_s) - 1)
    hi = np.clip(np.searchsorted(t_s, t_s + half, "right") - 1, 0, len(t_s) - 1)
    dt_ = np.maximum(t_s[hi] - t_s[lo], 1e-6)
    return (x[hi] - x[lo]) / dt_


def fit_circle(north_m: np.ndarray, east_m: np.ndarray) -> tuple[float, float, float, float]:
    """Least-squares circle (algebraic fit) through a ground track: (centre n, e, radius, rms
    residual), m."""
    a = np.column_stack([north_m, east_m, np.ones_like(north_m)])
    b = -(north_m**2 + east_m**2)
    (d, e, f), *_ = np.linalg.lstsq(a, b, rcond=None)
    cn, ce = -d / 2, -e / 2
    r = math.sqrt(max(cn * cn + ce * ce - f, 0.0))
    resid = np.hypot(north_m - cn, east_m - ce) - r
    return float(cn), float(ce), r, float(np.sqrt(np.mean(resid**2)))


def analyse_stall(samples: Sequence[Sample], elevator_max_pwm: float) -> dict[str, float]:
    """Stall figures of one slow-down (samples from the throttle cut on).

    The nose drop is the first instant after the elevator reached its stop (within 5 us of
    ``elevator_max_pwm``) where the pitch is 2 deg below its running maximum since then while
    the pitch target is above the pitch; the stall speed is the lowest 1 s mean EAS up to it.
    """
    t = _arr(samples, "t_s")
    v = smooth(t, _arr(samples, "eas_mps"), 1.0)
    pitch = _arr(samples, "pitch_deg")
    target = _arr(samples, "nav_pitch_deg")
    elev = _arr(samples, "elevator_pwm")
    climb = smooth(t, _arr(samples, "climb_mps"), 1.0)
    aoa = _arr(samples, "aoa_deg")
    sat = np.nonzero(elev >= elevator_max_pwm - 5.0)[0]
    if sat.size == 0:
        raise ValueError("the elevator never reached its stop: no stall")
    i_sat = int(sat[0])
    run_max = np.maximum.accumulate(np.where(np.arange(len(t)) >= i_sat, pitch, -np.inf))
    drop = np.nonzero((np.arange(len(t)) > i_sat) & (pitch < run_max - 2.0) & (target > pitch))[0]
    i_drop = int(drop[0]) if drop.size else len(t) - 1
    i_min = int(np.argmin(v[: i_drop + 1]))
    # deceleration over the 4 s before the minimum (the entry rate of a stall test)
    j = int(np.searchsorted(t, t[i_min] - 4.0))
    decel = (v[j] - v[i_min]) / max(t[i_min] - t[j], 1e-6)
    gamma = math.asin(max(-1.0, min(1.0, climb[i_min] / max(v[i_min], 1e-6))))
    # the elevator-saturated glide after the break: whole phugoid cycles of the airspeed
    tail = slice(i_drop, len(t))
    vt, tt = v[tail], t[tail]
    mush = math.nan
    if vt.size > 10:
        up = np.nonzero((vt[:-1] < vt.mean()) & (vt[1:] >= vt.mean()))[0]
        if up.size >= 2:
            mush = float(np.mean(vt[up[0] : up[-1] + 1]))
    return {
        "v_stall_eas_mps": float(v[i_min]),
        "v_at_elevator_stop_eas_mps": float(v[i_sat]),
        "v_mush_mean_eas_mps": mush,
        "alpha_at_stall_deg": float(aoa[i_min]),
        "alpha_max_deg": float(np.nanmax(aoa)),
        "pitch_at_stall_deg": float(pitch[i_min]),
        "pitch_target_at_stall_deg": float(target[i_min]),
        "climb_at_stall_mps": float(climb[i_min]),
        "flight_path_at_stall_deg": math.degrees(gamma),
        "load_factor_at_stall": math.cos(gamma),
        "decel_before_stall_mps2": float(decel),
        "t_elevator_stop_s": float(t[i_sat] - t[0]),
        "t_stall_s": float(t[i_min] - t[0]),
        "t_nose_drop_s": float(t[i_drop] - t[0]),
        "alt_at_stall_m": float(samples[i_min].alt_m),
        "mush_window_s": float(tt[-1] - tt[0]) if tt.size else 0.0,
    }


def analyse_turn(
    samples: Sequence[Sample],
    eas_cmd: float,
    bank_cmd_deg: float,
    alt_ref_m: float,
    elevator_max_pwm: float,
) -> dict[str, Any]:
    """Steady-turn figures from the measuring window of one turn."""
    t = _arr(samples, "t_s")
    n, e = _arr(samples, "north_m"), _arr(samples, "east_m")
    _, _, r, rms = fit_circle(n, e)
    course = np.unwrap(np.radians(_arr(samples, "course_deg")))
    rate = float(np.polyfit(t, course, 1)[0])
    eas = _arr(samples, "eas_mps")
    alt = _arr(samples, "alt_m")
    gs = _arr(samples, "groundspeed_mps")
    roll = _arr(samples, "roll_deg")
    tas = np.array([eas_to_tas(a, h) for a, h in zip(eas, alt, strict=True)])
    elev = _arr(samples, "elevator_pwm")
    bank = float(np.mean(np.abs(roll)))
    out: dict[str, Any] = {
        "airspeed_cmd_eas_mps": eas_cmd,
        "bank_cmd_deg": bank_cmd_deg,
        "bank_mean_deg": bank,
        "eas_mean_mps": float(eas.mean()),
        "tas_mean_mps": float(tas.mean()),
        "groundspeed_mean_mps": float(gs.mean()),
        "radius_m": r,
        "radius_fit_rms_m": rms,
        "radius_from_rate_m": float(gs.mean() / abs(rate)) if rate else math.inf,
        "turn_rate_dps": math.degrees(abs(rate)),
        # the bank of a coordinated turn at this speed and turn rate (what the planner's bank
        # limit means): the real one is larger when the aircraft slips
        "bank_equivalent_deg": math.degrees(math.atan(float(tas.mean()) * abs(rate) / G0_MPS2)),
        "radius_coordinated_m": float(tas.mean() ** 2 / (G0_MPS2 * math.tan(math.radians(bank)))),
        "turned_deg": math.degrees(abs(course[-1] - course[0])),
        "alt_dev_max_m": float(np.max(np.abs(alt - alt_ref_m))),
        "alt_drift_m": float(alt[-1] - alt[0]),
        "speed_dev_max_mps": float(np.max(np.abs(eas - eas_cmd))),
        "bank_dev_max_deg": float(np.max(np.abs(np.abs(roll) - bank_cmd_deg))),
        "throttle_max_pct": float(_arr(samples, "throttle_pct").max()),
        "elevator_saturated_frac": float(np.mean(elev >= elevator_max_pwm - 5.0)),
        "aoa_mean_deg": float(np.nanmean(_arr(samples, "aoa_deg"))),
        "nav_roll_mean_deg": float(np.nanmean(np.abs(_arr(samples, "nav_roll_deg")))),
        "window_s": float(t[-1] - t[0]),
    }
    why = []
    if out["alt_dev_max_m"] > ALT_TOL_M:
        why.append(f"altitude off by {out['alt_dev_max_m']:.1f} m")
    if out["speed_dev_max_mps"] > SPEED_TOL_MPS:
        why.append(f"airspeed off by {out['speed_dev_max_mps']:.1f} m/s")
    if abs(bank - bank_cmd_deg) > BANK_TOL_DEG:
        why.append(f"bank {bank:.1f} deg instead of {bank_cmd_deg:g}")
    if out["elevator_saturated_frac"] > 0.05:
        why.append("elevator at its stop")
    out["held"] = not why
    out["why"] = "; ".join(why)
    return out


def analyse_speed_step(
    samples: Sequence[Sample], v_from: float, v_to: float, alt_ref_m: float
) -> dict[str, Any]:
    """Acceleration achieved in one GUIDED_CHANGE_SPEED step (samples from the command on)."""
    t = _arr(samples, "t_s")
    v = smooth(t, _arr(samples, "eas_mps"), 1.0)
    a = derivative(t, v, 1.0)
    v0 = float(v[0])
    sign = 1.0 if v_to > v0 else -1.0
    prog = (v - v0) / (v_to - v0) if v_to != v0 else np.ones_like(v)
    i10 = int(np.argmax(prog >= 0.1))
    i90 = int(np.argmax(prog >= 0.9)) if np.any(prog >= 0.9) else len(t) - 1
    last = t >= t[-1] - 5.0
    mean_acc = (v[i90] - v[i10]) / max(t[i90] - t[i10], 1e-6)
    alt = _arr(samples, "alt_m")
    return {
        "from_eas_mps": v_from,
        "to_eas_mps": v_to,
        "start_eas_mps": v0,
        "accel_max_mps2": float(np.max(sign * a)) * sign,
        "accel_mean_10_90_mps2": float(mean_acc),
        "time_10_90_s": float(t[i90] - t[i10]),
        "final_eas_mps": float(np.mean(v[last])),
        "reached": bool(abs(np.mean(v[last]) - v_to) <= 1.0),
        "alt_dev_max_m": float(np.max(np.abs(alt - alt_ref_m))),
        "throttle_max_pct": float(_arr(samples, "throttle_pct").max()),
        "throttle_final_pct": float(np.mean(_arr(samples, "throttle_pct")[last])),
    }


def analyse_climb(samples: Sequence[Sample], h_from: float, h_to: float) -> dict[str, float]:
    """Climb (or sink) rate achieved for one GUIDED_CHANGE_ALTITUDE (samples from the command)."""
    t = _arr(samples, "t_s")
    h = _arr(samples, "alt_m")
    c = smooth(t, _arr(samples, "climb_mps"), 1.0)
    sign = 1.0 if h_to > h_from else -1.0
    prog = (h - h[0]) / (h_to - h[0])
    i10 = int(np.argmax(prog >= 0.1))
    i90 = int(np.argmax(prog >= 0.9)) if np.any(prog >= 0.9) else len(t) - 1
    return {
        "from_m": h_from,
        "to_m": h_to,
        "rate_max_mps": float(np.max(sign * c)),
        "rate_mean_10_90_mps": float(abs(h[i90] - h[i10]) / max(t[i90] - t[i10], 1e-6)),
        "time_10_90_s": float(t[i90] - t[i10]),
        "eas_min_mps": float(_arr(samples, "eas_mps").min()),
        "eas_max_mps": float(_arr(samples, "eas_mps").max()),
        "reached": bool(abs(h[-1] - h_to) < 3.0),
    }


def analyse_roll_step(
    samples: Sequence[Sample], roll_from: float, roll_to: float
) -> dict[str, float]:
    """Roll rate and turn-rate change of one roll-target step (samples from the step on)."""
    t = _arr(samples, "t_s")
    roll = _arr(samples, "roll_deg")
    p = _arr(samples, "roll_rate_dps")
    sign = 1.0 if roll_to > roll_from else -1.0
    prog = (roll - roll_from) / (roll_to - roll_from)
    i10 = int(np.argmax(prog >= 0.1))
    i90 = int(np.argmax(prog >= 0.9)) if np.any(prog >= 0.9) else len(t) - 1
    yaw = np.unwrap(np.radians(_arr(samples, "yaw_deg")))
    omega = derivative(t, smooth(t, yaw, 0.4), 0.4)
    domega = derivative(t, smooth(t, omega, 0.4), 0.4)
    return {
        "from_deg": roll_from,
        "to_deg": roll_to,
        "eas_mps": float(np.mean(_arr(samples, "eas_mps"))),
        "roll_rate_max_dps": float(np.max(sign * p)),
        "roll_rate_mean_10_90_dps": float(abs(roll[i90] - roll[i10]) / max(t[i90] - t[i10], 1e-6)),
        "rise_time_10_90_s": float(t[i90] - t[i10]),
        "overshoot_deg": float(np.max(sign * (roll - roll_to))),
        "turn_accel_max_rps2": float(np.max(np.abs(domega))),
    }


def spread(values: Sequence[float]) -> dict[str, float]:
    """Mean, standard deviation, min, max and max - min of repeated measurements."""
    x = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"n": 0}
    return {
        "n": int(x.size),
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "min": float(x.min()),
        "max": float(x.max()),
        "spread": float(x.max() - x.min()),
    }


# --- the same procedures flown by our JSBSim model ----------------------------------------------

#: Our JSBSim reproduction of the ``plane`` physics (sim/aircraft/ardupilot_plane).
JSBSIM_MODEL = "ardupilot_plane"
#: SIM_Plane's elevator travel in servo units (SERVO2_MIN/MAX 1100/1900 of plane.parm).
_ELEVATOR_TRAVEL = 0.8


def _jsbsim_vehicle(alt_amsl_m: float, tas_mps: float) -> Any:
    from dataclasses import replace

    from planner.core.spec import InitialState
    from sim.fleet import model_root
    from sim.vehicle import MODEL_GAINS, Gains, JsbsimVehicle

    origin = LocalFrame(HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    init = InitialState(0.0, 0.0, alt_amsl_m - HOME.alt_m, 0.0, tas_mps)
    # the autopilot's pitch limit (PTCH_LIM_MAX_DEG 25), so that only the airframe stops the
    # pitch-up, as in the real flights
    gains = replace(MODEL_GAINS.get(JSBSIM_MODEL, Gains()), pitch_max_rad=math.radians(25.0))
    return JsbsimVehicle(JSBSIM_MODEL, init, origin, root_dir=model_root(JSBSIM_MODEL), gains=gains)


def _jsbsim_sample(st: Any, pitch_target_deg: float, frame: LocalFrame) -> Sample:
    # the servo PWM SIM_Plane would see for this elevator (JSBSim -1 = full nose up = 1900 us)
    pwm = 1500.0 - 500.0 * _ELEVATOR_TRAVEL * st.elevator_norm
    return Sample(
        t_s=st.t_s,
        eas_mps=st.cas_mps,  # calibrated = equivalent airspeed at these Mach numbers
        groundspeed_mps=st.groundspeed_mps,
        climb_mps=st.climb_rate_mps,
        alt_m=st.alt_m,
        north_m=st.north_m,
        east_m=st.east_m,
        course_deg=math.degrees(st.course_rad),
        roll_deg=math.degrees(st.roll_rad),
        pitch_deg=math.degrees(st.pitch_rad),
        yaw_deg=math.degrees(st.heading_rad),
        roll_rate_dps=math.nan,
        aoa_deg=math.degrees(st.alpha_rad),
        elevator_pwm=round(pwm, 3),
        throttle_pwm=1000.0 + 1000.0 * st.throttle_norm,
        throttle_pct=100.0 * st.throttle_norm,
        nav_roll_deg=0.0,
        nav_pitch_deg=pitch_target_deg,
    )


def jsbsim_stall(alt_amsl_m: float = HOME.alt_m + TEST_HEIGHT_M) -> dict[str, float]:
    """The stall procedure of item 1 flown by our JSBSim model with :mod:`sim.vehicle`'s inner
    loop (level at :data:`STALL_ENTRY_EAS`, idle, pitch target raised at
    :data:`STALL_PITCH_RATE_DPS`), analysed by :func:`analyse_stall`; EAS is JSBSim's
    calibrated airspeed."""
    v = _jsbsim_vehicle(alt_amsl_m, eas_to_tas(STALL_ENTRY_EAS, alt_amsl_m))
    per_s = round(1.0 / v.dt_s)
    v.step(10 * per_s)
    p0 = math.degrees(v.state().pitch_rad)
    out: list[Sample] = []
    sub = per_s // 25  # 25 Hz, the real flights' ATTITUDE rate
    t0 = v.time_s
    while v.time_s < t0 + 60.0:
        target = min(p0 + STALL_PITCH_RATE_DPS * (v.time_s - t0), 25.0)
        v.set_targets(pitch_rad=math.radians(target), throttle_norm=0.0, roll_rad=0.0)
        v.step(sub)
        out.append(_jsbsim_sample(v.state(), target, v.origin))
    return analyse_stall(out, 1500.0 + 500.0 * _ELEVATOR_TRAVEL)


def jsbsim_turn(
    eas_mps: float,
    bank_deg: float,
    alt_amsl_m: float = HOME.alt_m + TEST_HEIGHT_M,
    settle_s: float = 20.0,
) -> dict[str, Any]:
    """A level turn of item 2 flown by our JSBSim model (inner-loop bank, altitude and speed
    hold), analysed by :func:`analyse_turn` over one full turn."""
    tas = eas_to_tas(eas_mps, alt_amsl_m)
    v = _jsbsim_vehicle(alt_amsl_m, tas)
    v.bank_limit_rad = math.radians(bank_deg + 5.0)
    v.set_targets(roll_rad=math.radians(bank_deg), airspeed_mps=tas, altitude_m=alt_amsl_m)
    per_s = round(1.0 / v.dt_s)
    v.step(int(settle_s * per_s))
    period = 2 * math.pi * tas / (G0_MPS2 * math.tan(math.radians(bank_deg)))
    out: list[Sample] = []
    t0 = v.time_s
    while v.time_s < t0 + min(max(1.15 * period, 15.0), 45.0):
        v.step(per_s // 25)
        out.append(_jsbsim_sample(v.state(), 0.0, v.origin))
    return analyse_turn(out, eas_mps, bank_deg, alt_amsl_m, 1e9)


# --- the programme ------------------------------------------------------------------------------


class Programme:
    """The measurement flights on one airborne vehicle (see the module docstring)."""

    def __init__(self, flight: Flight, alt_ref_m: float, elevator_max_pwm: float) -> None:
        self.f = flight
        self.alt_ref = alt_ref_m
        self.elev_max = elevator_max_pwm
        self.log: list[str] = []

    def _say(self, msg: str) -> None:
        self.log.append(msg)
        print(msg, flush=True)

    def trim(self, eas: float, settle_s: float = 15.0) -> Sample:
        """Wings level at ``eas`` and the reference altitude; returns the last sample."""
        f = self.f
        f.change_speed(eas, f.level)
        f.change_altitude(self.alt_ref, f.level)
        got = f.fly(settle_s, f.level)
        # climb back if still far off (after a stall)
        for _ in range(12):
            if abs(got[-1].alt_m - self.alt_ref) < 3.0 and abs(got[-1].eas_mps - eas) < 1.0:
                break
            got = f.fly(5.0, f.level)
        return got[-1]

    def stall(self) -> dict[str, Any]:
        """One slow-down to the stall (module docstring, item 1)."""
        f = self.f
        s0 = self.trim(STALL_ENTRY_EAS, 20.0)
        p0, yaw = s0.pitch_deg, s0.yaw_deg
        t0 = f.now_s

        def send(t: float) -> None:
            pitch = min(p0 + STALL_PITCH_RATE_DPS * (t - t0), 25.0)
            f.attitude(0.0, pitch, 0.0, MASK_ALL, yaw)

        got = f.fly(70.0, send)
        res = analyse_stall(got, self.elev_max)
        res["entry_eas_mps"] = s0.eas_mps
        res["entry_pitch_deg"] = p0
        res["height_lost_m"] = float(s0.alt_m - min(s.alt_m for s in got))
        self._say(
            f"stall: {res['v_stall_eas_mps']:.2f} m/s EAS (elevator stop at "
            f"{res['v_at_elevator_stop_eas_mps']:.2f}, mush mean "
            f"{res['v_mush_mean_eas_mps']:.2f}), alpha {res['alpha_at_stall_deg']:.1f} deg, "
            f"decel {res['decel_before_stall_mps2']:.2f} m/s^2"
        )
        return res

    def turn(self, eas: float, bank: float) -> dict[str, Any]:
        """One level turn (module docstring, item 2)."""
        f = self.f
        self.trim(eas, 12.0)
        tas = eas_to_tas(eas, self.alt_ref)
        period = 2 * math.pi * tas / (G0_MPS2 * math.tan(math.radians(bank)))
        f.fly(8.0, lambda t: f.attitude(bank))
        got = f.fly(min(max(1.15 * period, 15.0), 45.0), lambda t: f.attitude(bank))
        res = analyse_turn(got, eas, bank, self.alt_ref, self.elev_max)
        self._say(
            f"turn {eas:g} m/s {bank:g} deg: r {res['radius_m']:.1f} m (coordinated "
            f"{res['radius_coordinated_m']:.1f}), bank {res['bank_mean_deg']:.1f}, alt dev "
            f"{res['alt_dev_max_m']:.1f} m, speed dev {res['speed_dev_max_mps']:.1f} m/s "
            f"{'held' if res['held'] else 'NOT held: ' + res['why']}"
        )
        return res

    def speed_steps(self, steps: Sequence[float] = (22.0, 30.0, 12.0, 22.0, 10.0)) -> list[dict]:
        """GUIDED_CHANGE_SPEED steps (module docstring, item 3)."""
        f = self.f
        self.trim(steps[0], 15.0)
        out = []
        for a, b in itertools.pairwise(steps):
            t0 = f.now_s
            f.change_speed(b, f.level)
            got = [s for s in f.fly(40.0, f.level) if s.t_s >= t0]
            res = analyse_speed_step(got, a, b, self.alt_ref)
            self._say(
                f"speed step {a:g} -> {b:g}: accel max {res['accel_max_mps2']:.2f}, mean "
                f"{res['accel_mean_10_90_mps2']:.2f} m/s^2, final {res['final_eas_mps']:.2f} m/s, "
                f"throttle {res['throttle_final_pct']:.0f} %, alt dev {res['alt_dev_max_m']:.1f} m"
            )
            out.append(res)
        return out

    def top_speed(self) -> dict[str, Any]:
        """Level flight at full throttle, altitude held by this script's loop on forced pitch."""
        f = self.f
        s0 = self.trim(28.0, 15.0)
        state = {"p_int": s0.pitch_deg}
        last = {"t": f.now_s}

        def send(t: float) -> None:
            hud, gp = f.latest("VFR_HUD"), f.latest("GLOBAL_POSITION_INT")
            if hud is None or gp is None:
                return
            # a slow altitude hold on the forced pitch (PI on altitude, climb-rate damping)
            err = self.alt_ref - gp.alt * 1e-3
            dt_ = max(t - last["t"], 0.0)
            last["t"] = t
            state["p_int"] = min(max(state["p_int"] + 0.02 * err * dt_, -10.0), 15.0)
            pitch = state["p_int"] + 0.3 * err - 1.0 * float(hud.climb)
            f.attitude(0.0, min(max(pitch, -10.0), 15.0), 1.0, MASK_ALL, s0.yaw_deg)

        got = f.fly(60.0, send, send_period_s=0.1)
        tail = [s for s in got if s.t_s >= got[-1].t_s - 20.0]
        eas = np.array([s.eas_mps for s in tail])
        alt = np.array([s.alt_m for s in tail])
        res = {
            "eas_mps": float(eas.mean()),
            "eas_std_mps": float(eas.std()),
            "tas_mps": float(eas_to_tas(float(eas.mean()), float(alt.mean()))),
            "alt_dev_max_m": float(np.max(np.abs(alt - self.alt_ref))),
            "climb_mean_mps": float(np.mean([s.climb_mps for s in tail])),
            "throttle_mean_pct": float(np.mean([s.throttle_pct for s in tail])),
            "pitch_mean_deg": float(np.mean([s.pitch_deg for s in tail])),
            "aoa_mean_deg": float(np.nanmean([s.aoa_deg for s in tail])),
            "window_s": float(tail[-1].t_s - tail[0].t_s),
        }
        self._say(
            f"top speed (full throttle, level): {res['eas_mps']:.2f} m/s EAS, throttle "
            f"{res['throttle_mean_pct']:.0f} %, alt dev {res['alt_dev_max_m']:.1f} m"
        )
        return res

    def climbs(self, dh: float = 50.0) -> list[dict[str, float]]:
        """GUIDED_CHANGE_ALTITUDE +dh and back at cruise (module docstring, item 4)."""
        f = self.f
        self.trim(22.0, 15.0)
        out = []
        for a, b in ((self.alt_ref, self.alt_ref + dh), (self.alt_ref + dh, self.alt_ref)):
            t0 = f.now_s
            f.change_altitude(b, f.level)
            got = [s for s in f.fly(40.0, f.level) if s.t_s >= t0]
            res = analyse_climb(got, a, b)
            self._say(
                f"altitude {a:.0f} -> {b:.0f} m: rate max {res['rate_max_mps']:.2f}, mean "
                f"{res['rate_mean_10_90_mps']:.2f} m/s, EAS {res['eas_min_mps']:.1f}.."
                f"{res['eas_max_mps']:.1f}"
            )
            out.append(res)
        return out

    def roll_steps(self, eas: float) -> list[dict[str, float]]:
        """Roll target steps 0 -> 45 -> -45 -> 0 deg at ``eas`` (module docstring, item 5)."""
        f = self.f
        self.trim(eas, 12.0)
        out = []
        seq = (0.0, 45.0, -45.0, 0.0)
        for a, b in itertools.pairwise(seq):
            got = f.fly(6.0, lambda t, b=b: f.attitude(b), send_period_s=0.1)
            res = analyse_roll_step(got, a, b)
            res["airspeed_cmd_eas_mps"] = eas
            self._say(
                f"roll {a:g} -> {b:g} at {eas:g} m/s: max rate {res['roll_rate_max_dps']:.0f} "
                f"deg/s, rise {res['rise_time_10_90_s']:.2f} s, d omega/dt max "
                f"{res['turn_accel_max_rps2']:.2f} rad/s^2"
            )
            out.append(res)
        return out


def _read_params(sitl: ArduPlaneSitl, names: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for n in names:
        sitl.control.mav.param_request_read_send(sitl.sysid, 1, n.encode(), -1)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            m = sitl.control.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None and m.param_id == n:
                out[n] = float(m.param_value)
                break
    return out


def _version(sitl: ArduPlaneSitl) -> dict[str, str]:
    """The autopilot's own version (AUTOPILOT_VERSION and its banner)."""
    out: dict[str, str] = {}
    sitl.control.mav.command_long_send(
        sitl.sysid,
        1,
        MAV.MAV_CMD_REQUEST_MESSAGE,
        0,
        MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        0,
        0,
        0,
        0,
        0,
        0,
    )
    sitl.control.mav.command_long_send(
        sitl.sysid, 1, MAV.MAV_CMD_DO_SEND_BANNER, 0, 0, 0, 0, 0, 0, 0, 0
    )
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        m = sitl.control.recv_match(
            type=["AUTOPILOT_VERSION", "STATUSTEXT"], blocking=True, timeout=0.2
        )
        if m is None:
            continue
        if m.get_type() == "AUTOPILOT_VERSION":
            v = int(m.flight_sw_version)
            out["flight_sw_version"] = f"{v >> 24 & 255}.{v >> 16 & 255}.{v >> 8 & 255}"
            out["flight_sw_type"] = str(v & 255)
            out["git_hash"] = bytes(m.flight_custom_version).hex()[:16]
        elif "ArduPlane" in m.text and "banner" not in out:
            out["banner"] = str(m.text)
    return out


def write_json(doc: dict[str, Any], path: Path) -> Path:
    """Write ``doc`` as JSON atomically (temporary file beside ``path``, then rename)."""
    return write_text(path, json.dumps(_clean(doc), indent=2) + "\n")


def _clean(x: Any) -> Any:
    # JSON has no inf/nan: write them as strings (as sim/envelope_derive.py does)
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else str(float(x))
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def measure(
    speedup: float = 10.0,
    stall_repeats: int = 5,
    turn_speeds: Sequence[float] = TURN_SPEEDS_EAS,
    turn_banks: Sequence[float] = TURN_BANKS_DEG,
) -> dict[str, Any]:
    """Fly the whole programme on a fresh SITL and return the results document."""
    binary = find_arduplane()
    if binary is None:
        raise FileNotFoundError("real ArduPlane SITL not found (set SKYFORM_ARDUPLANE)")
    started = dt.datetime.now(dt.UTC)
    wall0 = time.monotonic()
    sitl = ArduPlaneSitl(1, HOME, speedup=speedup, params={"TKOFF_ALT": TEST_HEIGHT_M})
    sitl.start()
    try:
        takeoff_to_guided(
            [sitl], climb_m=TEST_HEIGHT_M - 10.0, flight_speedup=speedup, timeout_s=300.0
        )
        for name, hz in (
            ("ATTITUDE", 25.0),
            ("VFR_HUD", 10.0),
            ("GLOBAL_POSITION_INT", 10.0),
            ("AOA_SSA", 10.0),
            ("SERVO_OUTPUT_RAW", 10.0),
            ("NAV_CONTROLLER_OUTPUT", 10.0),
        ):
            sitl.request(name, hz)
        params = _read_params(sitl, PARAMS)
        version = _version(sitl)
        flight = Flight(sitl, speedup)
        flight.prime()
        alt_ref = HOME.alt_m + TEST_HEIGHT_M
        prog = Programme(flight, alt_ref, params.get("SERVO2_MAX", 1900.0))
        stalls = [prog.stall() for _ in range(stall_repeats)]
        turns = [prog.turn(v, b) for v in turn_speeds for b in turn_banks]
        steps = prog.speed_steps()
        top = prog.top_speed()
        climbs = prog.climbs()
        rolls = prog.roll_steps(22.0) + prog.roll_steps(28.0)
        tecs_min = steps[-1]
    finally:
        sitl.stop()
    vs = [s["v_stall_eas_mps"] for s in stalls]
    return {
        "format": FORMAT,
        "date_utc": started.isoformat(timespec="seconds"),
        "ardupilot": {
            "binary": str(binary),
            "model": "plane",
            "defaults": "plane.parm (ArduPilot Tools/autotest/models/plane.parm) + TKOFF_ALT",
            **version,
        },
        "home": asdict(HOME),
        "test_alt_amsl_m": alt_ref,
        "eas_to_tas_at_test_alt": eas_to_tas(1.0, alt_ref),
        "speedup": speedup,
        "wall_time_s": round(time.monotonic() - wall0, 1),
        "params": params,
        "method": {
            "stall": (
                "GUIDED, SET_ATTITUDE_TARGET type_mask 7: roll 0, thrust 0, pitch raised "
                f"{STALL_PITCH_RATE_DPS} deg/s from level flight at {STALL_ENTRY_EAS} m/s EAS; "
                "stall speed = lowest 1 s mean EAS before the nose drops while the pitch target "
                "is still above the pitch (elevator at SERVO2_MAX); sim/measure_arduplane.py"
            ),
            "turns": "GUIDED, type_mask 198 roll, TECS speed and altitude; circle fit to the "
            "ground track (no wind)",
            "speed": "GUIDED_CHANGE_SPEED steps with p3 = 0; top speed: thrust 1, altitude held "
            "by forced pitch",
            "climb": "GUIDED_CHANGE_ALTITUDE +-50 m, p3 = 0",
            "roll": "type_mask 198 roll target steps",
            "tolerances": {
                "alt_m": ALT_TOL_M,
                "speed_mps": SPEED_TOL_MPS,
                "bank_deg": BANK_TOL_DEG,
            },
        },
        "stall": {
            "repeats": stall_repeats,
            "v_stall_eas_mps": spread(vs),
            "v_at_elevator_stop_eas_mps": spread([s["v_at_elevator_stop_eas_mps"] for s in stalls]),
            "v_mush_mean_eas_mps": spread([s["v_mush_mean_eas_mps"] for s in stalls]),
            "alpha_at_stall_deg": spread([s["alpha_at_stall_deg"] for s in stalls]),
            "runs": stalls,
        },
        "turns": turns,
        "speed": {
            "steps": steps,
            "tecs_min": tecs_min,
            "top_speed_full_throttle": top,
        },
        "climb": climbs,
        "roll": rolls,
        "log": prog.log,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sim.measure_arduplane``: fly the programme and write the JSON (exit 0), or
    exit 2 when the SITL binary is missing."""
    p = argparse.ArgumentParser(
        prog="python -m sim.measure_arduplane", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output JSON ({DEFAULT_OUT})")
    p.add_argument("--speedup", type=float, default=10.0, help="SIM_SPEEDUP (default 10)")
    p.add_argument("--stall-repeats", type=int, default=5, help="stall repeats (default 5)")
    args = p.parse_args(argv)
    if not 1.0 <= args.speedup <= 30.0:
        p.error("--speedup must be in [1, 30]")
    try:
        doc = measure(args.speedup, max(1, args.stall_repeats))
    except FileNotFoundError as e:
        print(f"measure_arduplane: {e}", file=sys.stderr)
        return 2
    path = write_json(doc, args.out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
