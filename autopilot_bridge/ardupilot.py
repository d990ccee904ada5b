"""ArduPlane in GUIDED: two profiles over pymavlink.

``ardupilot`` (default): the turn rate becomes a roll target, phi = atan(V_true omega / g), sent
as SET_ATTITUDE_TARGET with type_mask 198 (ArduPlane reads the rate-ignore bits as axis
selectors: roll only, pitch and throttle stay with TECS) and re-streamed at ``rate_hz``, because
each axis of that override expires 3 s after the last message.  Airspeed goes out as
MAV_CMD_GUIDED_CHANGE_SPEED and altitude as MAV_CMD_GUIDED_CHANGE_ALTITUDE, both COMMAND_INT
and both ACKed, so they are *not* streamed: a target is sent when it moved by more than a dead
band, at most one in flight per command (a newer target waits for the ACK of the previous one),
and refreshed at ``command_refresh_s``.  The speed command carries the envelope's acceleration
limit (p3) so ArduPlane slews between targets as the planner does.

The altitude command carries p3 = 0 and the bridge itself moves the target along the plan (the
tracker's altitude setpoint, which the planner already limits to the envelope's climb rate).
Why not p3 = the climb rate: real ArduPlane (4.5-4.7, ``ModeGuided::update_target_altitude``)
clamps its interim target to the *current* altitude +- p3 * dt on every update, so the target
never leads the aircraft and TECS barely climbs (measured on ArduPlane 4.7 SITL: +40 m asked
at p3 = 3 m/s gave +2 m in 20 s; p3 = 0, read as 1000 m/s, gave +39 m in 15 s).

``ardupilot-heading``: the portable route (ArduPlane and PX4's Guided Course accept it):
MAV_CMD_GUIDED_CHANGE_HEADING with the heading ``heading_lead_s`` ahead along the commanded turn
and a lateral-acceleration limit p3 = V |omega| plus a small margin, capped by the envelope's
bank and radius limits (g tan(bank_max) and V^2 / r_min), so the autopilot turns at about the
commanded rate and never harder than the envelope.  Rate-limited to ``heading_command_hz``.

Failsafe.  GUIDED_CHANGE targets never expire, so the bridge's failsafe calls
:meth:`ArduPlaneGuided.safe_loiter`: GUIDED_CHANGE_SPEED to an admissible loiter speed,
DO_REPOSITION (COMMAND_INT, p2 bit 0 = switch to GUIDED, p3 = radius, p4 = 0 clockwise, 1
counter-clockwise: the way the aircraft turns when the autopilot takes over) on a circle joined
on a tangent, and GUIDED_CHANGE_ALTITUDE to the loiter altitude (the last altitude
commanded): ArduPlane ignores DO_REPOSITION's altitude once a GUIDED_CHANGE_ALTITUDE has been
accepted, until the next mode change.  A link that dies both ways reaches none of that, so
while it streams the roll profile also keeps ArduPlane's own fallback ready: every
:data:`FALLBACK_PERIOD_S` a DO_REPOSITION without the mode flag moves the guided loiter point to
the admissible tangent circle the aircraft would join when the roll override lapses (3 s after
the last roll message, that roll held until then), circling the way that roll turns. In GUIDED
with the roll override fresh that point is not flown, and its altitude is ignored as above, so
it changes nothing until the override lapses; then ArduPlane loiters there, at its last speed
and altitude targets, instead of flying back to where it entered GUIDED (possibly across the
formation).
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future
from typing import Any

from autopilot_bridge.autopilot import ArduPilot
from autopilot_bridge.link import (
    MAV,
    CommandError,
    all_of,
    deg_e7,
)
from autopilot_bridge.profile import (
    AutopilotProfile,
    PrepareError,
    Setpoint,
    VehicleContext,
    local_up_to_amsl,
)
from autopilot_bridge.telemetry import MAV_MODE_FLAG_SAFETY_ARMED
from planner.core.atmosphere import tas_to_eas
from planner.core.frames import wrap_pi
from planner.core.loiter import loiter_direction_ccw, loiter_radius_at, tangent_loiter_centre

GUIDED = ArduPilot.mode_number("GUIDED")
TYPE_MASK_ROLL_ONLY = 198  # ignore pitch rate(2), yaw rate(4), throttle(64), attitude(128)
CMD_GUIDED_CHANGE_SPEED = 43000
CMD_GUIDED_CHANGE_ALTITUDE = 43001
CMD_GUIDED_CHANGE_HEADING = 43002
#: vehicle seconds to bank into a failsafe loiter: its tangent point is placed this far beyond
#: where the loiter takes over, so the entry turn builds up gently instead of chasing the circle
LOITER_ROLL_IN_S = 1.5
#: vehicle seconds between refreshes of ArduPlane's own fallback loiter point (module docstring).
#: The point is placed where the aircraft will be when the roll override lapses after *this*
#: refresh; a link that dies up to one period later makes it that stale.  At 2 s the real
#: ArduPlane (plane model, 18 m/s) joined its circle 13-30 m off and its L1 capture turned
#: inside r_min in 1 of 5 cut-link flights (-21 m); 0.5 s keeps the error under ~10 m.
FALLBACK_PERIOD_S = 0.5
#: vehicle seconds between the keep-alive's checks of the coalesced speed/altitude targets (the
#: planner's own batches flush them at once); every hub tick for every vehicle cost a 100-vehicle
#: bridge a third of a core and delayed planner batches behind it (issue 12, item 5)
TARGETS_CHECK_S = 0.05
#: golden-ratio phase step: spreads the vehicles' fallback refreshes over the period (engaged
#: together, 100 vehicles refreshed in the same tick: a 20-120 ms stall of the hub)
_PHASE_STEP = 0.6180339887498949
#: the smallest failsafe / fallback loiter radius over the smallest admissible one.  ArduPlane
#: flies those loiters with its own L1 loop, which banks past the circle's steady bank while it
#: takes over.  Against the real ArduPlane (plane model, 18 m/s) the worst turn-radius margin of
#: the cut-link flights that stayed compliant was +2..+19 m at 1.3 x and +35..+60 m at 2 x; the
#: violations (1 flight in 5, -21..-32 m, both factors) fell in the ~1 s hand-over from the
#: lapsed roll override, which the radius did not cure: a clockwise loiter joined from a left
#: bank (now the loiter turns the way the aircraft turns, :func:`loiter_direction_ccw`)
LOITER_FACTOR_FLOOR = 2.0


def roll_quaternion(phi_rad: float) -> list[float]:
    """Quaternion (w, x, y, z) of a pure roll ``phi_rad``."""
    return [math.cos(phi_rad / 2), math.sin(phi_rad / 2), 0.0, 0.0]


class _Coalesced:
    """One ACKed target command: at most one in flight, newest value wins, refreshed slowly."""

    def __init__(self, deadband: float, refresh_s: float) -> None:
        self.deadband = deadband
        self.refresh_s = refresh_s
        self.desired: tuple[float, ...] | None = None
        self.sent: tuple[float, ...] | None = None
        self.sent_s = -math.inf
        self.future: Future[int] | None = None

    def want(self, value: tuple[float, ...]) -> None:
        self.desired = value

    def due(self, now: float) -> bool:
        if self.desired is None:
            return False
        if self.future is not None and not self.future.done():
            return False
        if self.sent is None:
            return True
        moved = max(abs(a - b) for a, b in zip(self.desired, self.sent, strict=True))
        if moved > self.deadband:
            return True
        failed = self.future is not None and (
            self.future.exception() is not None or self.future.result() != 0
        )
        if failed and now - self.sent_s > 1.0:
            return True  # retry a refused/lost target, but not at the stream rate
        return self.refresh_s > 0 and now - self.sent_s >= self.refresh_s


class ArduPlaneGuided(AutopilotProfile):
    """ArduPlane GUIDED: roll target streamed, airspeed and altitude by coalesced commands."""

    name = "ardupilot"
    family = ArduPilot
    #: vehicle seconds the last roll override outranks a failsafe loiter (GUIDED_TIMEOUT)
    override_hold_s = 3.0
    loiter_factor_floor = LOITER_FACTOR_FLOOR

    def __init__(self, ctx: VehicleContext) -> None:
        super().__init__(ctx)
        #: (lat, lon, alt) of the failsafe loiter sent (retries resend it unchanged)
        self._loiter_point: tuple[float, float, float] | None = None
        self._loiter_basis: int | None = None  # time_boot_ms of the position it was drawn from
        #: the direction of the last loiter sent (counter-clockwise?), kept while flying straight
        self._loiter_ccw = False
        #: monotonic time the failsafe stopped the roll stream (its override lapses after that)
        self._stopped_s: float | None = None
        c = ctx.config
        self._speed = _Coalesced(c.speed_deadband_mps, c.command_refresh_s / c.time_scale)
        self._alt = _Coalesced(c.altitude_deadband_m, c.command_refresh_s / c.time_scale)
        self._next_stream = 0.0
        self.roll_sent = 0
        self._next_fallback = 0.0
        self._next_targets = 0.0
        self._loiter_radius = 0.0  # radius of the failsafe loiter sent (retries resend it)
        #: DO_REPOSITIONs sent to keep ArduPlane's fallback loiter point next to the aircraft
        self.fallback_sent = 0

    # --- preparation -----------------------------------------------------------------------
    def prepare(self, timeout_s: float | None = None) -> None:
        ctx = self.ctx
        link = ctx.link
        to = ctx.config.prepare_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + to
        hb = self._await_heartbeat(to)
        if hb.type != MAV.MAV_TYPE_FIXED_WING:
            raise PrepareError(f"vehicle {ctx.id!r}: HEARTBEAT type {hb.type} is not fixed wing")
        self.request_streams()
        try:
            if hb.custom_mode != GUIDED:
                link.command_wait(
                    link.command_long(
                        MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED
                    ),
                    MAV.MAV_CMD_DO_SET_MODE,
                    "DO_SET_MODE GUIDED",
                )
                self._on_guided_entry()
                self._wait(lambda h: h.custom_mode == GUIDED, deadline, "GUIDED mode")
            if not hb.base_mode & MAV_MODE_FLAG_SAFETY_ARMED and ctx.config.arm:
                link.command_wait(
                    link.command_long(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                    MAV.MAV_CMD_COMPONENT_ARM_DISARM,
                    "arm",
                )
                self._wait(
                    lambda h: bool(h.base_mode & MAV_MODE_FLAG_SAFETY_ARMED), deadline, "armed"
                )
        except CommandError as e:
            raise PrepareError(f"vehicle {ctx.id!r}: {e}") from None
        self._await_position(deadline, to)
        self._speed.sent = self._alt.sent = None
        now = time.monotonic()
        # first refresh within one period, at a phase of its own (:data:`_PHASE_STEP`)
        phase = (ctx.sysid * _PHASE_STEP) % 1.0
        self._next_fallback = now + phase * FALLBACK_PERIOD_S / ctx.config.time_scale
        self.active = True
        self._hold(now)

    def _on_guided_entry(self) -> None:
        """Right after GUIDED is acknowledged: level the wings at once.  Entering GUIDED starts
        a loiter about the current point; the override (it holds GUIDED_TIMEOUT, 3 s) stops
        that bank before the next HEARTBEAT confirms the mode up to a second later."""
        self.ctx.link.send_attitude_target(
            self.time_boot_ms(), TYPE_MASK_ROLL_ONLY, roll_quaternion(0.0)
        )

    def _hold(self, now: float) -> None:
        """Until the planner's first setpoint: wings level at the current speed and altitude
        (entering GUIDED would otherwise start a loiter turn about the guided point)."""
        st = self.ctx.tracker.state()
        env = self.ctx.envelope
        v = (
            st.airspeed_mps
            if st is not None and math.isfinite(st.airspeed_mps)
            else (env.v_min_mps + env.v_max_mps) / 2
        )
        hold = Setpoint(
            min(max(v, env.v_min_mps), env.v_max_mps), 0.0, st.up_m if st is not None else None
        )
        with self.lock:
            self.last_setpoint = hold  # last_setpoint_s stays None: the start grace applies
            self._lateral(hold, now)
            self._targets(hold, now)

    def _wait(self, cond: Any, deadline: float, what: str) -> None:
        link = self.ctx.link
        seen = link.last_heartbeat_s
        while time.monotonic() < deadline:
            if link.last_heartbeat_s != seen and cond(link.last_heartbeat):
                return
            time.sleep(0.01)
        raise PrepareError(
            f"vehicle {self.ctx.id!r}: HEARTBEAT did not confirm {what} before the timeout"
        )

    # --- streaming -------------------------------------------------------------------------
    def send_setpoint(self, sp: Setpoint, targets: bool = True) -> None:
        if not self.active:
            return
        now = time.monotonic()
        with self.lock:
            self.last_setpoint = sp
            self.last_setpoint_s = now
            self._lateral(sp, now)
            if targets:
                self._targets(sp, now)

    def flush_targets(self) -> None:
        if not self.active or self.last_setpoint is None:
            return
        with self.lock:
            self._targets(self.last_setpoint, time.monotonic())

    def _lateral(self, sp: Setpoint, now: float) -> None:
        self._send_roll(sp, now)

    def _send_roll(self, sp: Setpoint, now: float) -> None:
        self.ctx.link.send_attitude_target(
            self.time_boot_ms(), TYPE_MASK_ROLL_ONLY, roll_quaternion(self.bank_for(sp))
        )
        self.roll_sent += 1
        self._next_stream = now + self.stream_period_s

    def _targets(self, sp: Setpoint, now: float) -> None:
        ctx = self.ctx
        tr = ctx.tracker
        v = sp.airspeed_mps
        if ctx.config.airspeed_is_eas:
            v = tas_to_eas(v, tr.alt_amsl())
        self._speed.want((v,))
        if sp.altitude_m is not None:
            n, e = tr.local_ne()
            self._alt.want((local_up_to_amsl(ctx.frame, n, e, sp.altitude_m),))
        self._flush_targets(now)

    def _flush_targets(self, now: float) -> None:
        link = self.ctx.link
        env = self.ctx.envelope
        if self._speed.due(now):
            (v,) = self._speed.desired  # type: ignore[misc]
            f = link.command_int(
                CMD_GUIDED_CHANGE_SPEED,
                frame=MAV.MAV_FRAME_GLOBAL,
                p1=0.0,
                p2=v,
                p3=env.accel_max_mps2,
            )
            f.add_done_callback(self._note_result(CMD_GUIDED_CHANGE_SPEED))
            self._speed.future, self._speed.sent, self._speed.sent_s = f, (v,), now
        if self._alt.due(now):
            (z,) = self._alt.desired  # type: ignore[misc]
            # p3 = 0: the target moves along the plan; a rate would pin it to the aircraft
            f = link.command_int(
                CMD_GUIDED_CHANGE_ALTITUDE, frame=MAV.MAV_FRAME_GLOBAL, p3=0.0, z=z
            )
            f.add_done_callback(self._note_result(CMD_GUIDED_CHANGE_ALTITUDE))
            self._alt.future, self._alt.sent, self._alt.sent_s = f, (z,), now

    def keepalive(self, now: float) -> None:
        # called every hub tick for every vehicle: nothing due is the common case, and is
        # decided without the lock (each deadline only moves later once set)
        if (
            now < self._next_stream
            and now < self._next_targets
            and (not self.fallback_loiter or now < self._next_fallback)
        ):
            return
        if not self.active or self.last_setpoint is None:
            return
        with self.lock:
            if not self.active:
                return
            if now >= self._next_stream:
                self._keep_lateral(self.last_setpoint, now)
            if now >= self._next_targets:
                self._next_targets = now + TARGETS_CHECK_S / self.ctx.config.time_scale
                self._flush_targets(now)
            if self.fallback_loiter and now >= self._next_fallback:
                self._send_fallback(self.last_setpoint, now)

    #: keep ArduPlane's own fallback loiter next to the aircraft (module docstring); off where a
    #: DO_REPOSITION would cancel the guidance itself (a GUIDED_CHANGE_HEADING target)
    fallback_loiter = True

    def _ahead_s(self, st: Any, hold_s: float | None = None) -> float:
        """Vehicle seconds from the latest telemetry to where a loiter takes over: its age, what
        is left of the roll override's hold (``hold_s``; all of it by default), the roll-in."""
        g = self.ctx.tracker.gpi
        clock = self.vehicle_clock
        if clock is not None and g is not None:
            stale = clock() - g.time_boot_ms * 1e-3
        else:
            stale = (time.monotonic() - st.t_s) * self.ctx.config.time_scale
        hold = self.override_hold_s if hold_s is None else hold_s
        return stale + hold + LOITER_ROLL_IN_S

    def _tangent_loiter(
        self,
        st: Any,
        radius_m: float,
        turn_rate_rps: float | None = None,
        hold_s: float | None = None,
    ) -> tuple[float, float]:
        """(lat, lon) deg of the centre of the loiter of ``radius_m`` the aircraft joins on a
        tangent where the autopilot takes it over (:func:`tangent_loiter_centre`), circling the
        way it turns then (:func:`loiter_direction_ccw`; the direction is kept in
        ``_loiter_ccw`` for the DO_REPOSITION's p4).

        ``turn_rate_rps``: the turn flown until the take-over, rad/s; the last roll command's
        (its override holds that bank until it lapses), else the measured one.  ``hold_s``: what is
        left of the last roll override's hold, s (:meth:`_ahead_s`)."""
        w = st.turn_rate_rps if turn_rate_rps is None else turn_rate_rps
        self._loiter_ccw = loiter_direction_ccw(
            w, st.airspeed_mps, self.ctx.envelope.g_mps2, self._loiter_ccw
        )
        cn, ce = tangent_loiter_centre(
            st.north_m,
            st.east_m,
            st.course_rad,
            st.groundspeed_mps,
            w,
            radius_m,
            self._ahead_s(st, hold_s),
            self._loiter_ccw,
        )
        lat, lon, _ = self.ctx.frame.fast.to_geodetic(cn, ce, st.up_m)
        return lat, lon

    def _alt_target_amsl(self, st: Any) -> float:
        """The altitude last commanded (AMSL, m), else the current one."""
        sent = self._alt.sent
        return float(sent[0]) if sent is not None else float(st.alt_m)

    def _send_fallback(self, sp: Setpoint, now: float) -> None:
        # a fallback still unanswered is superseded, not waited for: with the downlink gone and
        # the uplink up the roll stream goes on, and only a fresh point matches where the
        # aircraft will be when the override lapses (a stale one is behind it: a hard capture)
        st = self.state()
        if st is None:
            return
        ctx = self.ctx
        self._next_fallback = now + FALLBACK_PERIOD_S / ctx.config.time_scale
        # flown at the last speed target, which nobody can change once the link is gone
        factor = max(ctx.config.loiter_radius_factor, self.loiter_factor_floor)
        r = loiter_radius_at(ctx.envelope, sp.airspeed_mps, factor)
        lat, lon = self._tangent_loiter(st, r, sp.turn_rate_rps)
        ctx.link.command_int(
            MAV.MAV_CMD_DO_REPOSITION,
            frame=MAV.MAV_FRAME_GLOBAL,
            p1=-1.0,
            p2=0.0,  # no mode change: a vehicle a pilot took out of GUIDED stays out
            p3=r,
            p4=1.0 if self._loiter_ccw else 0.0,  # ArduPlane: non-zero = counter-clockwise
            x=deg_e7(lat),
            y=deg_e7(lon),
            z=self._alt_target_amsl(st),
        )
        self.fallback_sent += 1

    def _keep_lateral(self, sp: Setpoint, now: float) -> None:
        self._send_roll(sp, now)

    # --- failsafe --------------------------------------------------------------------------
    def _rejoin(self, st: Any, radius_m: float) -> tuple[float, float, float]:
        """(lat, lon, radius m) of the loiter to command when the link comes back during a
        failsafe (the aircraft flew on by itself meanwhile): a circle joined on a tangent from
        where it is now, turning the way it turns now, after what is left of the roll
        override's hold.  Why not the whole hold: the stream stopped when the failsafe began,
        so dead-reckoning a hold that is over puts the tangent point seconds along a steep turn
        (our SITL then captured inside r_min); a point too far ahead is harmless, one behind
        the aircraft is a hard capture.  Flying its own loiter, the aircraft is already on the
        circle this draws."""
        stopped = self._stopped_s
        since = 0.0 if stopped is None else time.monotonic() - stopped
        left = max(self.override_hold_s - since * self.ctx.config.time_scale, 0.0)
        lat, lon = self._tangent_loiter(st, radius_m, hold_s=left)
        return lat, lon, radius_m

    def safe_loiter(self, reason: str) -> Future[int]:
        ctx = self.ctx
        link = ctx.link
        with self.lock:
            first = self.active  # a retry (streaming already stopped) resends the same loiter
            self.active = False  # stop streaming first: the roll override then expires
            if first:
                self._stopped_s = time.monotonic()
        st = ctx.tracker.state()
        lp = self._loiter_plan(st)
        radius = lp.radius_m
        alt_ref = st.alt_m if st is not None else ctx.frame.alt_m
        v_cmd = (
            tas_to_eas(lp.airspeed_mps, alt_ref)
            if ctx.config.airspeed_is_eas
            else (lp.airspeed_mps)
        )
        g = ctx.tracker.gpi
        basis = g.time_boot_ms if g is not None else None
        if st is not None and not first and self._loiter_point is not None:
            lat, lon, alt = self._loiter_point
            radius = self._loiter_radius  # a retry resends the same circle
            if basis != self._loiter_basis:
                # the link came back: the aircraft flew on, so a circle drawn from the old
                # position would now be a hard turn away (:meth:`_rejoin`)
                lat, lon, radius = self._rejoin(st, lp.radius_m)
                self._loiter_point = (lat, lon, alt)
        elif st is not None:
            # joined on a tangent (tangent_loiter_centre says why) where the autopilot starts
            # it: the last position dead-reckoned over its age, the override's hold (at the last
            # roll sent), a roll-in
            held = self.last_setpoint.turn_rate_rps if self.last_setpoint is not None else None
            lat, lon = self._tangent_loiter(st, lp.radius_m, held)
            alt = self._alt_target_amsl(st)  # the altitude it was told to fly, not wherever
            self._loiter_point = (lat, lon, alt)
        else:  # never heard a position: loiter at the origin's altitude above it
            lat, lon, alt = ctx.frame.lat_deg, ctx.frame.lon_deg, ctx.frame.alt_m + 100.0
        self._loiter_basis = basis
        self._loiter_radius = radius
        repo = link.command_int(
            MAV.MAV_CMD_DO_REPOSITION,
            frame=MAV.MAV_FRAME_GLOBAL,
            p1=-1.0,
            p2=float(MAV.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
            p3=radius,
            # the way the aircraft turns (non-zero = counter-clockwise; NaN would mean
            # clockwise, but nothing non-finite goes out)
            p4=1.0 if self._loiter_ccw else 0.0,
            x=deg_e7(lat),
            y=deg_e7(lon),
            z=alt,
        )
        # after any accepted GUIDED_CHANGE_ALTITUDE ArduPlane ignores DO_REPOSITION's altitude
        # until the next mode change: say it again the way it listens
        altc = link.command_int(CMD_GUIDED_CHANGE_ALTITUDE, frame=MAV.MAV_FRAME_GLOBAL, z=alt)
        # speed last: GUIDED_CHANGE_SPEED fails outside GUIDED, which DO_REPOSITION switches to
        speed = link.command_int(
            CMD_GUIDED_CHANGE_SPEED, p1=0.0, p2=v_cmd, p3=ctx.envelope.accel_max_mps2
        )
        return all_of([repo, altc, speed])

    # --- parameters ------------------------------------------------------------------------
    def check_envelope(self, timeout_s: float = 3.0) -> list[str]:
        """Compare AIRSPEED_MIN/MAX (or ARSPD_FBW_*) and the roll limit with the envelope."""
        from autopilot_bridge.params import read_params

        env = self.ctx.envelope
        # current names first; the pre-4.5 names only when those are not answered
        link = self.ctx.link
        p = read_params(link, ["AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG"], timeout_s)
        if len(p) < 3:
            p.update(
                read_params(link, ["ARSPD_FBW_MIN", "ARSPD_FBW_MAX", "LIM_ROLL_CD"], timeout_s)
            )
        out: list[str] = []
        vmin = p.get("AIRSPEED_MIN", p.get("ARSPD_FBW_MIN"))
        vmax = p.get("AIRSPEED_MAX", p.get("ARSPD_FBW_MAX"))
        # the EAS of the envelope's true airspeeds where the aircraft flies now (the origin's
        # altitude, where EAS is the highest of the mission's, if no position comes)
        end = time.monotonic() + min(timeout_s, 2.0)
        while not self.ctx.tracker.ready and time.monotonic() < end:
            time.sleep(0.02)
        alt = self.ctx.tracker.alt_amsl()
        is_eas = self.ctx.config.airspeed_is_eas

        def eas(v: float) -> float:
            return tas_to_eas(v, alt) if is_eas else v

        def said(name: str, v: float) -> str:
            extra = f" ({eas(v):.1f} m/s EAS at {alt:.0f} m)" if is_eas else ""
            return f"envelope {name} {v:g} m/s{extra}"

        if vmin is None or vmax is None:
            out.append("autopilot did not report AIRSPEED_MIN/AIRSPEED_MAX")
        else:
            if eas(env.v_min_mps) < vmin - 1e-6:
                out.append(
                    f"{said('v_min', env.v_min_mps)} is below the autopilot's "
                    f"AIRSPEED_MIN {vmin:g} m/s: slow setpoints would be refused"
                )
            if eas(env.v_max_mps) > vmax + 1e-6:
                out.append(
                    f"{said('v_max', env.v_max_mps)} is above the autopilot's "
                    f"AIRSPEED_MAX {vmax:g} m/s: fast setpoints would be refused"
                )
        roll = p.get("ROLL_LIMIT_DEG")
        if roll is None and "LIM_ROLL_CD" in p:
            roll = p["LIM_ROLL_CD"] / 100.0
        if roll is not None and math.degrees(env.bank_max_rad) > roll + 1e-6:
            out.append(
                f"envelope bank_max {math.degrees(env.bank_max_rad):g} deg exceeds the "
                f"autopilot's roll limit {roll:g} deg"
            )
        return out


class ArduPlaneGuidedHeading(ArduPlaneGuided):
    """ArduPlane GUIDED by GUIDED_CHANGE_HEADING with a lateral-acceleration limit."""

    name = "ardupilot-heading"

    def __init__(self, ctx: VehicleContext) -> None:
        super().__init__(ctx)
        self._next_heading = 0.0
        self._heading_sent: tuple[float, float] | None = None
        self._heading_future: Future[int] | None = None
        self._heading_sent_s = -math.inf
        self._psi_ref: float | None = None
        self._psi_t: float | None = None
        self.heading_sent = 0

    override_hold_s = 0.0  # no roll override: the loiter takes over at once
    fallback_loiter = False  # DO_REPOSITION cancels the GUIDED_CHANGE_HEADING target

    def _on_guided_entry(self) -> None:
        """No roll override here: it would outrank the heading target for 3 s."""

    def heading_command(self, sp: Setpoint, now: float | None = None) -> tuple[float, float]:
        """(heading deg in [0, 360), lateral-acceleration limit m/s^2) for ``sp``.

        The heading reference is the planner's (``sp.heading_rad``) when given; otherwise the
        profile integrates the commanded turn rate itself from the measured heading, so the
        steady turn rate does not depend on the autopilot's heading-loop gain.  The command is
        that reference ``heading_lead_s`` ahead along the turn.
        """
        env = self.ctx.envelope
        cfg = self.ctx.config
        st = self.state()
        # integrate on the vehicle's clock: right even when a SITL falls behind its speed-up
        t = self.vehicle_time_s()
        scale = 1.0
        if t is None:
            t = time.monotonic() if now is None else now
            scale = cfg.time_scale
        measured = None
        if st is not None:
            measured = st.course_rad if cfg.heading_type == 0 else st.heading_rad
            if not math.isfinite(measured):
                measured = st.heading_rad
        if sp.heading_rad is not None:
            base = sp.heading_rad
        else:
            ref = self._psi_ref
            if ref is not None and self._psi_t is not None:
                ref += sp.turn_rate_rps * (t - self._psi_t) * scale
            off = (
                float(wrap_pi(ref - measured))
                if (ref is not None and measured is not None)
                else math.inf
            )
            if abs(off) > math.radians(30):  # lost touch (start, override): restart from here
                ref = measured if measured is not None else 0.0
            base = ref
            self._psi_ref, self._psi_t = ref, t
        v = self.true_airspeed(sp)
        target = math.degrees(base + sp.turn_rate_rps * cfg.heading_lead_s) % 360.0
        a_cap = min(env.g_mps2 * math.tan(env.bank_max_rad), v * v / env.r_min_m)
        # margin so the autopilot can hold the commanded rate; floor so it can still converge
        a = min(max(v * abs(sp.turn_rate_rps) * 1.15, 0.05 * a_cap, 0.3), a_cap)
        return target, a

    def _lateral(self, sp: Setpoint, now: float) -> None:
        self._send_heading(sp, now, force=False)

    def _keep_lateral(self, sp: Setpoint, now: float) -> None:
        self._send_heading(sp, now, force=False)
        self._next_stream = now + self.stream_period_s

    def _send_heading(self, sp: Setpoint, now: float, force: bool) -> None:
        if now < self._next_heading and not force:
            return
        f = self._heading_future
        if f is not None and not f.done():
            return
        hdg, a = self.heading_command(sp, now)
        old = self._heading_sent
        refresh = self.ctx.config.command_refresh_s / self.ctx.config.time_scale
        if old is not None and not force:
            dh = abs((hdg - old[0] + 180.0) % 360.0 - 180.0)
            if dh < 0.5 and abs(a - old[1]) < 0.1 and now - self._heading_sent_s < refresh:
                return
        link = self.ctx.link
        f = link.command_int(
            CMD_GUIDED_CHANGE_HEADING,
            frame=MAV.MAV_FRAME_GLOBAL,
            p1=float(self.ctx.config.heading_type),
            p2=hdg,
            p3=a,
        )
        f.add_done_callback(self._note_result(CMD_GUIDED_CHANGE_HEADING))
        self._heading_future = f
        self._heading_sent = (hdg, a)
        self._heading_sent_s = now
        self.heading_sent += 1
        self._next_heading = now + 1.0 / (
            self.ctx.config.heading_command_hz * self.ctx.config.time_scale
        )
        self._next_stream = now + self.stream_period_s
