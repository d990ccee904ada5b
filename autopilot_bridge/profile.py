"""The autopilot-profile contract: one interface in front of ArduPlane's and PX4's differences.

A profile turns skyform setpoints (airspeed, turn rate, altitude) into one autopilot family's
guidance messages for one vehicle (in the spirit of skybrush-server's autopilot classes):

* :meth:`AutopilotProfile.prepare` waits for the vehicle's heartbeat, checks it is the expected
  autopilot, requests telemetry, switches to the guided mode (GUIDED / OFFBOARD) and arms when
  asked; it raises :class:`PrepareError` naming what is wrong.
* :meth:`AutopilotProfile.send_setpoint` sends one setpoint now, without blocking (commands that
  need an ACK are coalesced, see the profiles).
* :meth:`AutopilotProfile.keepalive` runs on the hub thread every tick and re-streams what the
  autopilot needs streamed (attitude overrides expire after 3 s on ArduPlane, 1 s on PX4).
* :meth:`AutopilotProfile.safe_loiter` stops the guidance and commands a loiter at the vehicle's
  current position that is itself inside the envelope (radius, speed), returning the command's
  future; after it the profile sends nothing until :meth:`prepare` is called again.

Each profile class names its :attr:`AutopilotProfile.family` (:mod:`autopilot_bridge.autopilot`:
mode names, EAS or TAS, guided and autonomous modes) and carries the rest of its autopilot's
quirks itself (stream requests, loiter margins, how it is commanded).  Profiles are looked up by
name in :data:`autopilot_bridge.profiles.PROFILES`.
"""

from __future__ import annotations

import math
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, ClassVar

from autopilot_bridge.autopilot import Autopilot
from autopilot_bridge.link import MAV, LinkError, MavLink
from autopilot_bridge.telemetry import TelemetryTracker, VehicleState
from planner.core.envelope import Envelope
from planner.core.frames import LocalFrame
from planner.core.loiter import LoiterPlan, safe_loiter_plan


class PrepareError(RuntimeError):
    """A vehicle could not be brought into guided flight (missing, wrong mode, refused)."""


@dataclass(frozen=True)
class Setpoint:
    """Guidance for one vehicle at one instant (SI, planner conventions).

    Attributes:
        airspeed_mps: true airspeed target, m/s.
        turn_rate_rps: heading rate target, rad/s, positive = right turn.
        altitude_m: local ``up`` altitude target, m (None keeps the current target).
        heading_rad: the reference heading at this instant, clockwise from north, rad (used by
            heading-based profiles; None lets them lead the measured heading).
        t_s: planner time of the sample, s (informational, recorded in reports).
    """

    airspeed_mps: float
    turn_rate_rps: float
    altitude_m: float | None = None
    heading_rad: float | None = None
    t_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("airspeed_mps", "turn_rate_rps"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite")
        if self.airspeed_mps <= 0:
            raise ValueError(f"airspeed_mps: must be > 0, got {self.airspeed_mps}")
        if self.altitude_m is not None and not math.isfinite(self.altitude_m):
            raise ValueError("altitude_m: must be finite or None")


@dataclass(frozen=True)
class ProfileConfig:
    """Tuning shared by the profiles.

    Attributes:
        rate_hz: setpoint stream rate (5-50 Hz); the attitude target is re-sent at this rate
            even when the planner is slower.
        telemetry_hz: rate requested for GLOBAL_POSITION_INT, ATTITUDE and VFR_HUD.
        arm: arm the vehicle in :meth:`AutopilotProfile.prepare` when it is disarmed.
        speed_deadband_mps: resend the airspeed command only when the target moved this much.
        altitude_deadband_m: same for the altitude command.
        command_refresh_s: resend an unchanged, acknowledged speed/altitude target this often
            (0: never); covers an autopilot that restarted.
        airspeed_is_eas: the autopilot's airspeed (VFR_HUD and GUIDED_CHANGE_SPEED) is
            equivalent airspeed; the bridge converts with the ISA density.  Applies to
            families that speak EAS (ArduPilot); a PX4 profile always uses true airspeed
            (:meth:`AutopilotProfile.speaks_eas`).
        heading_lead_s: heading profile: command the heading this far ahead along the turn.
        heading_type: heading profile: GUIDED_CHANGE_HEADING p1 (0 course over ground, 1 heading).
        heading_command_hz: heading profile: largest rate of GUIDED_CHANGE_HEADING commands.
        loiter_radius_factor: safe loiter radius = factor * the smallest feasible radius.
        time_scale: vehicle seconds per wall second (SITL faster than real time): stream rate,
            keep-alive and failsafe periods are in vehicle time.
        prepare_timeout_s: default wait for heartbeat, mode change and arming, s.
    """

    rate_hz: float = 10.0
    telemetry_hz: float = 10.0
    arm: bool = True
    speed_deadband_mps: float = 0.2
    altitude_deadband_m: float = 0.5
    command_refresh_s: float = 2.0
    airspeed_is_eas: bool = True
    heading_lead_s: float = 2.0
    heading_type: int = 1
    heading_command_hz: float = 4.0
    loiter_radius_factor: float = 1.3
    time_scale: float = 1.0
    prepare_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        if not 5.0 <= self.rate_hz <= 50.0:
            raise ValueError(f"rate_hz: must be within 5..50 Hz, got {self.rate_hz:g}")
        if self.time_scale <= 0:
            raise ValueError("time_scale: must be > 0")
        if self.loiter_radius_factor < 1.0:
            raise ValueError("loiter_radius_factor: must be >= 1")


#: mean Earth radius for the curvature drop of a local altitude, m
EARTH_RADIUS_M = 6_371_000.0


def local_up_to_amsl(frame: LocalFrame, north_m: float, east_m: float, up_m: float) -> float:
    """Altitude above mean sea level of local ``up_m`` at (north, east): origin altitude + up +
    the curvature drop d^2 / 2R.  Within 20 km this agrees with the ellipsoidal conversion of
    :meth:`LocalFrame.to_geodetic` to centimetres, at a hundredth of its cost (hot path)."""
    return frame.alt_m + up_m + (north_m * north_m + east_m * east_m) / (2 * EARTH_RADIUS_M)


class TrackingMonitor:
    """How well telemetry follows the guidance: exponentially weighted RMS of each error.

    Errors are measured minus commanded (roll in degrees against the commanded bank, true
    airspeed against the target); the average forgets with ``tau_s`` vehicle seconds, so it
    reads "how well is it following now", including the transients the planner asked for.

    Args:
        time_scale: vehicle seconds per wall second.
        tau_s: averaging time constant, vehicle seconds.
    """

    def __init__(self, time_scale: float = 1.0, tau_s: float = 5.0) -> None:
        self.scale = time_scale
        self.tau_s = tau_s
        self._ms: dict[str, float] = {}
        self._t: dict[str, float] = {}
        self.samples: dict[str, int] = {}

    def add(self, name: str, t: float, err: float) -> None:
        """Fold in one error sample taken at monotonic time ``t``."""
        if not math.isfinite(err):
            return
        last = self._t.get(name)
        a = 1.0 if last is None else 1.0 - math.exp(-(t - last) * self.scale / self.tau_s)
        self._ms[name] = (1 - a) * self._ms.get(name, err * err) + a * err * err
        self._t[name] = t
        self.samples[name] = self.samples.get(name, 0) + 1

    def rms(self, name: str) -> float:
        """Current weighted RMS error (nan before any sample)."""
        return math.sqrt(self._ms[name]) if name in self._ms else math.nan

    def summary(self) -> dict[str, float]:
        """{error name: weighted RMS}."""
        return {k: self.rms(k) for k in sorted(self._ms)}


@dataclass
class VehicleContext:
    """What a profile knows about its vehicle (built by the bridge).

    Attributes:
        id: mission vehicle id.
        sysid: MAVLink system id.
        envelope: the vehicle's limits.
        frame: the mission's local frame.
        link: the MAVLink link (owned by the bridge's hub).
        tracker: the vehicle's telemetry.
        config: profile tuning.
        t0_s: monotonic time the bridge started (time_boot_ms of our messages).
    """

    id: str
    sysid: int
    envelope: Envelope
    frame: LocalFrame
    link: MavLink
    tracker: TelemetryTracker
    config: ProfileConfig
    t0_s: float


class AutopilotProfile(ABC):
    """One vehicle's guidance for one autopilot family (see the module docstring)."""

    #: registry name
    name: ClassVar[str] = ""
    #: the autopilot family the vehicle's HEARTBEAT must name (mode names, EAS or TAS, ...)
    family: ClassVar[type[Autopilot]] = Autopilot
    #: messages requested at ``telemetry_hz`` (SET_MESSAGE_INTERVAL) by :meth:`request_streams`
    streamed: ClassVar[tuple[str, ...]] = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD")
    #: the failsafe loiter's radius is at least this x the smallest admissible one, whatever
    #: ``ProfileConfig.loiter_radius_factor`` says (room for the autopilot's own capture of it)
    loiter_factor_floor: ClassVar[float] = 1.0

    def __init__(self, ctx: VehicleContext) -> None:
        self.ctx = ctx
        self.active = False
        self.lock = threading.Lock()
        self.last_setpoint: Setpoint | None = None
        self.last_setpoint_s: float | None = None
        #: the bank angle last commanded (None for profiles that command no bank), rad
        self.commanded_bank: float | None = None
        #: ACK results other than ACCEPTED seen while streaming: (monotonic s, command, result)
        self.rejections: list[tuple[float, int, int]] = []
        self.tracking = TrackingMonitor(ctx.config.time_scale)
        #: the vehicles' clock (the bridge's ``vehicle_clock``), s; None: wall time x time_scale
        self.vehicle_clock: Callable[[], float] | None = None
        ctx.link.add_handler(self._on_telemetry)

    def _on_telemetry(self, msg: Any, t: float) -> None:
        """Confirm the effect of the guidance through telemetry (hub thread)."""
        if not self.active or msg.get_srcSystem() != self.ctx.sysid:
            return
        mt = msg.get_type()
        sp = self.last_setpoint
        if mt == "ATTITUDE" and self.commanded_bank is not None:
            self.tracking.add("roll_deg", t, math.degrees(msg.roll - self.commanded_bank))
        elif mt == "VFR_HUD" and sp is not None:
            self.tracking.add("airspeed_mps", t, self.ctx.tracker.airspeed_tas() - sp.airspeed_mps)

    @classmethod
    def speaks_eas(cls, config: ProfileConfig) -> bool:
        """True when the vehicle's airspeeds are equivalent airspeed: its family speaks EAS
        and ``config.airspeed_is_eas`` (a SITL may speak true airspeed) says so."""
        return cls.family.airspeed_is_eas and config.airspeed_is_eas

    def request_streams(self) -> None:
        """SET_MESSAGE_INTERVAL for :attr:`streamed` at ``telemetry_hz`` (vehicle clock).

        One at a time: ACKs name only the command id, so the next request waits for the previous
        ACK.  A vehicle that refuses (or does not answer) gets the legacy REQUEST_DATA_STREAM
        (no ACK).
        """
        link = self.ctx.link
        hz = self.ctx.config.telemetry_hz
        ok = True
        for name in self.streamed:
            mid = getattr(MAV, f"MAVLINK_MSG_ID_{name}")
            try:
                ok &= (
                    link.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz).result(
                        timeout=10
                    )
                    == MAV.MAV_RESULT_ACCEPTED
                )
            except (LinkError, TimeoutError):  # CommandError is a LinkError
                ok = False
        if not ok:
            link.send(
                link.mav.request_data_stream_encode(
                    link.target_system,
                    link.target_component,
                    MAV.MAV_DATA_STREAM_ALL,
                    max(1, round(hz)),
                    1,
                )
            )

    def request_preflight_streams(self) -> None:
        """Before :meth:`prepare` (``skyform fly``'s checks): ask for the streams the checks
        read when the autopilot does not send them by itself (default: :meth:`request_streams`;
        the real ArduPlane needs it)."""
        self.request_streams()

    def _await_heartbeat(self, timeout_s: float) -> Any:
        """The vehicle's HEARTBEAT (waiting up to ``timeout_s`` wall s), checked to come from
        :attr:`autopilot`; :class:`PrepareError` naming the vehicle otherwise."""
        ctx = self.ctx
        try:
            hb = ctx.link.wait_heartbeat(timeout_s)
        except LinkError as e:
            raise PrepareError(f"vehicle {ctx.id!r}: {e}") from None
        fam = self.family
        if hb.autopilot != fam.mav_autopilot:
            raise PrepareError(
                f"vehicle {ctx.id!r} (sysid {ctx.sysid}): HEARTBEAT autopilot {hb.autopilot}, "
                f"expected {fam.label} ({fam.mav_autopilot}) for profile {self.name!r}"
            )
        return hb

    def _await_position(self, deadline: float, timeout_s: float) -> None:
        """Wait until the tracker has a position (by monotonic ``deadline``); ``timeout_s`` is
        the wait the error names."""
        while not self.ctx.tracker.ready:
            if time.monotonic() > deadline:
                raise PrepareError(
                    f"vehicle {self.ctx.id!r}: no GLOBAL_POSITION_INT within {timeout_s:g} s"
                )
            time.sleep(0.01)

    def _loiter_plan(self, st: VehicleState | None) -> LoiterPlan:
        """The failsafe loiter for the vehicle at ``st``: near its airspeed (mid-band without
        telemetry), radius ``loiter_radius_factor`` x the smallest admissible one."""
        env = self.ctx.envelope
        v_now = (
            st.airspeed_mps
            if st is not None and math.isfinite(st.airspeed_mps)
            else (env.v_min_mps + env.v_max_mps) / 2
        )
        factor = max(self.ctx.config.loiter_radius_factor, self.loiter_factor_floor)
        return safe_loiter_plan(env, v_now, factor)

    @property
    def stream_period_s(self) -> float:
        """Wall seconds between keep-alive sends."""
        c = self.ctx.config
        return 1.0 / (c.rate_hz * c.time_scale)

    def state(self) -> VehicleState | None:
        """The vehicle's latest telemetry."""
        return self.ctx.tracker.state()

    def vehicle_time_s(self) -> float | None:
        """The vehicle's own clock at its latest ATTITUDE / GLOBAL_POSITION_INT, s (None before
        any): integrators run on it, so they stay right however fast a SITL actually runs."""
        tr = self.ctx.tracker
        best = None
        for m in (tr.att, tr.gpi):
            if m is not None and (best is None or m.time_boot_ms > best):
                best = m.time_boot_ms
        return best * 1e-3 if best is not None else None

    def time_boot_ms(self) -> int:
        """Our milliseconds since the bridge started (for messages that carry a time)."""
        return int((time.monotonic() - self.ctx.t0_s) * 1000) & 0xFFFFFFFF

    def true_airspeed(self, sp: Setpoint) -> float:
        """The airspeed that sets the bank for the commanded turn rate: measured when known."""
        v = self.ctx.tracker.airspeed_tas()
        return v if math.isfinite(v) and v > 1.0 else sp.airspeed_mps

    def bank_for(self, sp: Setpoint) -> float:
        """Coordinated bank phi = atan(V_true omega / g), clamped to the envelope's bank."""
        env = self.ctx.envelope
        phi = math.atan(self.true_airspeed(sp) * sp.turn_rate_rps / env.g_mps2)
        phi = max(-env.bank_max_rad, min(env.bank_max_rad, phi))
        self.commanded_bank = phi
        return phi

    def _note_result(self, command: int) -> Any:
        """A done-callback for command futures that records rejections."""

        def cb(fut: Future[int]) -> None:
            if fut.cancelled():
                return
            exc = fut.exception()
            res = -1 if exc is not None else fut.result()
            if res != 0 and not type(exc).__name__ == "CommandSupersededError":
                self.rejections.append((time.monotonic(), command, res))

        return cb

    @abstractmethod
    def prepare(self, timeout_s: float | None = None) -> None:
        """Heartbeat, telemetry, guided mode, arming; then :attr:`active` is True."""

    @abstractmethod
    def send_setpoint(self, sp: Setpoint, targets: bool = True) -> None:
        """Send ``sp`` now (non-blocking); ignored unless :attr:`active`.

        ``targets=False`` sends only the time-critical part (the attitude / lateral command);
        :meth:`flush_targets` then handles the slow, ACKed targets (speed, altitude), so a
        fleet batch gets every vehicle's lateral command out first.
        """

    def flush_targets(self) -> None:  # noqa: B027 (optional hook)
        """Process the slow targets of the last setpoint (see :meth:`send_setpoint`)."""

    @abstractmethod
    def keepalive(self, now: float) -> None:
        """Hub-thread tick: re-stream what must be streamed."""

    @abstractmethod
    def safe_loiter(self, reason: str) -> Future[int]:
        """Stop guidance and loiter at the current position; the future is the command's ACK."""

    def in_guided(self, heartbeat: Any) -> bool:
        """True while the HEARTBEAT shows the mode this profile guides in (its family's)."""
        return self.family.in_guided(heartbeat.custom_mode)

    def check_envelope(self, timeout_s: float = 3.0) -> list[str]:
        """Contradictions between the autopilot's parameters and the envelope (default none)."""
        return []

    def close(self) -> None:  # noqa: B027 (optional hook)
        """Release profile resources (the link is closed by the bridge)."""
