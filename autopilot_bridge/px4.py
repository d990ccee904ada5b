"""PX4 fixed-wing OFFBOARD by attitude setpoints, through mavsdk 4.x's native asyncio API.

PX4's fixed-wing offboard takes attitude (roll, pitch, yaw) plus thrust; velocity setpoints are
reported broken for fixed wing, so this profile closes the outer loops itself:

* roll from the turn rate: phi = atan(V_true omega / g), clamped to the envelope's bank;
* pitch from altitude: a climb-rate command k_h (h_c - h), clamped to the envelope's climb rate,
  becomes a flight-path angle asin(climb / V) plus a PI term on the climb-rate error;
* thrust from airspeed: trim thrust (the throttle PX4 reported at entry) plus a PI term on the
  airspeed error and a climb feed-forward.

PX4 semantics honoured: setpoints start streaming (mavsdk resends the last one at 20 Hz) for
``start_lead_s`` (1 s) before OFFBOARD is requested; loss of setpoints for COM_OF_LOSS_T (1 s
default) makes PX4 fail safe by itself, and the bridge's failsafe adds a DO_REPOSITION loiter.

Transport: mavsdk runs a ``raw://`` connection, one Mavsdk instance per vehicle.  The bridge's
:class:`~autopilot_bridge.link.MavLink` keeps the socket: frames from the vehicle go both to our
telemetry and into mavsdk (``pass_received_raw_bytes``); frames mavsdk wants to send are parsed
and re-sent through the link (our sequence numbers, our signing, our tlog).  So PX4 vehicles
share the hub, the failsafe and the log with ArduPlane ones.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from concurrent.futures import Future
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from autopilot_bridge.autopilot import PX4
from autopilot_bridge.link import MAV, CommandError, deg_e7
from autopilot_bridge.profile import (
    AutopilotProfile,
    PrepareError,
    Setpoint,
    VehicleContext,
)
from autopilot_bridge.telemetry import MAV_MODE_FLAG_SAFETY_ARMED

_mavsdk_log = logging.getLogger("autopilot_bridge.px4.mavsdk")


def _route_mavsdk_logs() -> None:
    """MAVSDK's C++ log lines go to Python logging instead of stderr (debug/info quiet)."""
    from mavsdk import LogLevel, log_subscribe

    levels = {
        LogLevel.DEBUG: logging.DEBUG,
        LogLevel.INFO: logging.DEBUG,
        LogLevel.WARN: logging.WARNING,
        LogLevel.ERROR: logging.ERROR,
    }

    def on_log(level: Any, message: str, file: str | None, line: int) -> bool:
        _mavsdk_log.log(levels.get(level, logging.INFO), "%s (%s:%d)", message, file, line)
        return True  # handled: no default print

    log_subscribe(on_log)


class _LoopThread:
    """One asyncio event loop in a daemon thread, shared by every PX4 profile."""

    _instance: _LoopThread | None = None
    _lock = threading.Lock()

    def __init__(self) -> None:
        _route_mavsdk_logs()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(
            target=self.loop.run_forever, name="skyform-mavsdk", daemon=True
        )
        self.thread.start()

    @classmethod
    def get(cls) -> _LoopThread:
        with cls._lock:
            if cls._instance is None:
                cls._instance = cls()
            return cls._instance

    def run(self, coro: Any) -> Future[Any]:
        return asyncio.run_coroutine_threadsafe(coro, self.loop)


class _Loops:
    """Altitude -> pitch and airspeed -> thrust PI loops (state of one vehicle)."""

    def __init__(self, thrust_trim: float) -> None:
        self.thrust_trim = thrust_trim
        self.i_climb = 0.0
        self.i_speed = 0.0
        self.t_last: float | None = None

    def step(self, ctx: VehicleContext, sp: Setpoint, now: float) -> tuple[float, float]:
        """(pitch rad, thrust 0..1) for ``sp`` from the latest telemetry."""
        env = ctx.envelope
        st = ctx.tracker.state()
        # integrators on the vehicle's clock (wall time x time_scale before any telemetry)
        g = ctx.tracker.gpi
        tv = g.time_boot_ms * 1e-3 if g is not None else now * ctx.config.time_scale
        dt = 0.0 if self.t_last is None else min(max(tv - self.t_last, 0.0), 0.5)
        self.t_last = tv
        if st is None:
            return 0.0, self.thrust_trim
        v = st.airspeed_mps if math.isfinite(st.airspeed_mps) else sp.airspeed_mps
        v = max(v, 1.0)
        h_c = st.up_m if sp.altitude_m is None else sp.altitude_m
        climb_c = max(-env.climb_rate_max_mps, min(env.climb_rate_max_mps, 0.25 * (h_c - st.up_m)))
        e_climb = climb_c - st.climb_mps
        self.i_climb = max(-0.15, min(0.15, self.i_climb + 0.02 * e_climb * dt))
        pitch = math.asin(max(-0.5, min(0.5, climb_c / v))) + 0.04 * e_climb + self.i_climb
        pitch = max(math.radians(-15), min(math.radians(20), pitch))
        e_v = sp.airspeed_mps - v
        self.i_speed = max(-0.4, min(0.4, self.i_speed + 0.01 * e_v * dt))
        thrust = self.thrust_trim + 0.05 * e_v + self.i_speed + 0.15 * climb_c / v
        return pitch, max(0.0, min(1.0, thrust))


class Px4Offboard(AutopilotProfile):
    """PX4 fixed-wing OFFBOARD by attitude + thrust setpoints through mavsdk."""

    name = "px4"
    family = PX4
    #: setpoints stream this long before OFFBOARD is requested (PX4 wants about 1 s)
    start_lead_s = 1.0

    def __init__(self, ctx: VehicleContext) -> None:
        super().__init__(ctx)
        self._rt = _LoopThread.get()
        self._mavsdk: Any = None
        self._offboard: Any = None
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._loops = _Loops(0.5)
        self._next_stream = 0.0
        self._lost = False
        self.setpoints_sent = 0
        ctx.link.add_handler(self._to_mavsdk)

    # --- plumbing between our link and mavsdk ----------------------------------------------
    def _to_mavsdk(self, msg: Any, _t: float) -> None:
        m = self._mavsdk
        if m is not None:
            m._mavsdk.pass_received_raw_bytes(bytes(msg.get_msgbuf()))

    def _from_mavsdk(self, data: bytes) -> None:
        try:
            msgs = self._parser.parse_buffer(data) or []
        except mavlink.MAVError:
            return
        link = self.ctx.link
        for msg in msgs:
            mid = msg.get_msgId()
            if mid < 0 or mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                continue  # bad data; our link sends the heartbeats
            if mid == mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET and self._lost:
                continue  # after a failsafe nothing may keep the vehicle in OFFBOARD
            link.send(msg)  # re-packed with our sequence, signing, and recorded

    async def _open(self, timeout_s: float) -> None:
        from mavsdk.asyncio import Configuration, Mavsdk
        from mavsdk.asyncio.plugins.offboard import OffboardAsync

        lc = self.ctx.link.config
        cfg = Configuration.create_manual(lc.source_system, lc.source_component, False)
        m = Mavsdk(cfg)
        await m.add_any_connection("raw://")
        m._mavsdk.subscribe_raw_bytes_to_be_sent(self._from_mavsdk)
        self._mavsdk = m
        system = await m.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise PrepareError(
                f"vehicle {self.ctx.id!r}: mavsdk found no autopilot within {timeout_s:g} s"
            )
        self._offboard = OffboardAsync(system)

    async def _attitude(self, roll: float, pitch: float, thrust: float) -> None:
        from mavsdk.asyncio.plugins.offboard import Attitude

        await self._offboard.set_attitude(
            Attitude(math.degrees(roll), math.degrees(pitch), 0.0, float(thrust))
        )

    # --- profile contract ------------------------------------------------------------------
    def prepare(self, timeout_s: float | None = None) -> None:
        ctx = self.ctx
        link = ctx.link
        to = ctx.config.prepare_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + to
        hb = self._await_heartbeat(to)
        self.request_streams()
        self._await_position(deadline, to)
        try:
            self._rt.run(self._open(max(0.5, deadline - time.monotonic()))).result(to + 5)
            st = ctx.tracker.state()
            thr = st.throttle if st is not None and math.isfinite(st.throttle) else 0.5
            self._loops = _Loops(thr)
            self._lost = False
            hold = Setpoint(
                airspeed_mps=st.airspeed_mps
                if st is not None and math.isfinite(st.airspeed_mps)
                else ctx.envelope.v_min_mps * 1.2,
                turn_rate_rps=0.0,
                altitude_m=st.up_m if st is not None else None,
            )
            self.last_setpoint = hold
            t_start = time.monotonic()
            # stream before switching: PX4 refuses OFFBOARD without a live setpoint stream
            while time.monotonic() - t_start < self.start_lead_s / ctx.config.time_scale:
                self._stream(hold, time.monotonic(), wait=True)
                time.sleep(self.stream_period_s)
            if not hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED and ctx.config.arm:
                link.command_wait(
                    link.command_long(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                    MAV.MAV_CMD_COMPONENT_ARM_DISARM,
                    "arm",
                )
            self._rt.run(self._offboard.start()).result(max(1.0, deadline - time.monotonic()))
        except PrepareError:
            raise
        except CommandError as e:
            raise PrepareError(f"vehicle {ctx.id!r}: {e}") from None
        except Exception as e:  # mavsdk's OffboardError, timeouts
            raise PrepareError(f"vehicle {ctx.id!r}: starting OFFBOARD failed: {e}") from None
        while time.monotonic() < deadline:
            h = link.last_heartbeat
            if h is not None and self.in_guided(h):
                break
            self._stream(hold, time.monotonic(), wait=False)
            time.sleep(0.02)
        else:
            raise PrepareError(f"vehicle {ctx.id!r}: HEARTBEAT did not confirm OFFBOARD")
        self.active = True

    def request_preflight_streams(self) -> None:
        """Nothing: PX4 streams position, attitude and VFR_HUD by itself."""

    def _stream(self, sp: Setpoint, now: float, wait: bool) -> None:
        pitch, thrust = self._loops.step(self.ctx, sp, now)
        fut = self._rt.run(self._attitude(self.bank_for(sp), pitch, thrust))
        self.setpoints_sent += 1
        self._next_stream = now + self.stream_period_s
        if wait:
            fut.result(5.0)

    def send_setpoint(self, sp: Setpoint, targets: bool = True) -> None:
        if not self.active:
            return
        now = time.monotonic()
        with self.lock:
            self.last_setpoint = sp
            self.last_setpoint_s = now
            self._stream(sp, now, wait=False)

    def keepalive(self, now: float) -> None:
        if not self.active or self.last_setpoint is None or now < self._next_stream:
            return
        with self.lock:
            if self.active:  # the outer loops need fresh telemetry at the stream rate
                self._stream(self.last_setpoint, now, wait=False)

    def safe_loiter(self, reason: str) -> Future[int]:
        ctx = self.ctx
        with self.lock:
            self.active = False
            self._lost = True
        st = ctx.tracker.state()
        lp = self._loiter_plan(st)
        if st is not None:
            lat, lon, alt = st.lat_deg, st.lon_deg, st.alt_m
        else:
            lat, lon, alt = ctx.frame.lat_deg, ctx.frame.lon_deg, ctx.frame.alt_m + 100.0
        # DO_REPOSITION puts PX4 in AUTO.LOITER at the point (leaves OFFBOARD by itself)
        return ctx.link.command_int(
            MAV.MAV_CMD_DO_REPOSITION,
            frame=MAV.MAV_FRAME_GLOBAL,
            p1=-1.0,
            p2=float(MAV.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
            p3=lp.radius_m,
            p4=math.nan,
            x=deg_e7(lat),
            y=deg_e7(lon),
            z=alt,
        )

    def close(self) -> None:
        m, self._mavsdk = self._mavsdk, None
        if m is not None:
            with contextlib.suppress(Exception):
                m.destroy()
